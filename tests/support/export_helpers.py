"""Helpers for the export tests: compile generated C with gcc, import generated Python,
build probe inputs (float64 and float32), and the float variant's stated tolerance."""

from __future__ import annotations

import importlib.util
import math
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from hypothesis import strategies as st

from export import generate_c, generate_python
from icct.ir import CategoricalLeaf, ConstantLeaf, Input, LinearLeaf, Policy, Split, leaf_index
from icct.ir.floats import float32_at_least, float32_at_most
from tests.support.strategies import domain_samples, policies, threshold_probes

CFLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
GCC = shutil.which("gcc")
needs_gcc = pytest.mark.skipif(GCC is None, reason="gcc is not installed")


@st.composite
def export_policies(draw: st.DrawFn, discrete: bool | None = None) -> Policy:
    """``policies()`` whose domain bounds are sometimes arbitrary doubles (not float32
    values), so the float variant's rounded bounds are exercised too."""
    policy = draw(policies(discrete=discrete))
    if not draw(st.booleans()):
        return policy
    bound = st.none() | st.floats(-3, 3, allow_nan=False)
    inputs = []
    for inp in policy.inputs:
        lo, hi = draw(bound), draw(bound)
        if lo is not None and hi is not None and lo > hi:
            lo, hi = hi, lo
        inputs.append(Input(inp.name, inp.unit, lo, hi, inp.role))
    return policy.replace(inputs=inputs)


@dataclass(frozen=True)
class Unit:
    """One generated C controller inside a test program."""

    policy: Policy
    dtype: str
    mode: str
    prefix: str
    domain_check: bool = True


def expected_status(policy: Policy, X: np.ndarray, domain_check: bool = True) -> np.ndarray:
    """The generated code's status: 1 where an input the tree reads (a split or a linear
    term) is NaN, infinite or outside its declared domain; always 0 without the check."""
    if not domain_check:
        return np.zeros(len(X), dtype=bool)
    read = np.zeros(len(policy.inputs), dtype=bool)
    for node in policy.nodes:
        if isinstance(node, Split):
            read[node.feature] = True
        elif isinstance(node, LinearLeaf):
            for out in node.outputs:
                for t in out.terms:
                    read[t.feature] = True
    X = np.asarray(X, dtype=np.float64)
    bad = ~np.isfinite(X)
    for i, inp in enumerate(policy.inputs):
        if inp.low is not None:
            bad[:, i] |= X[:, i] < inp.low
        if inp.high is not None:
            bad[:, i] |= X[:, i] > inp.high
    return (bad & read).any(axis=1)


def compile_units(units: list[Unit], workdir: Path, cflags: list[str] | None = None) -> Path:
    """Generate every unit, a driver that runs unit i on ``in{i}.bin`` into ``out{i}.bin``,
    and compile them all into one program (one gcc call)."""
    sources = []
    driver = ["#include <stdio.h>", "#include <stdlib.h>", "#include <string.h>"]
    runners = []
    for i, u in enumerate(units):
        files = generate_c(
            u.policy, prefix=u.prefix, dtype=u.dtype, mode=u.mode, domain_check=u.domain_check
        )
        for name, text in files.items():
            (workdir / name).write_text(text)
        sources.append(str(workdir / f"{u.prefix}.c"))
        driver.append(f'#include "{u.prefix}.h"')
        n_in = max(1, len(u.policy.inputs))
        t = u.dtype
        pre = u.prefix
        if u.policy.is_discrete:
            k = len(u.policy.actions or ())
            call = (
                f"int y[1]; {t} pr[{k}]; int s = {pre}_eval(x, &y[0]); int sp = {pre}_proba(x, pr);"
            )
            extra = f"fwrite(&sp, sizeof(int), 1, fo); fwrite(pr, sizeof({t}), {k}, fo);"
            width = "sizeof(int)"
            n_out = 1
            rtype = "int"
        else:
            n_out = len(u.policy.outputs)
            call = f"{t} y[{n_out}]; int s = {pre}_eval(x, y);"
            extra = ""
            width = f"sizeof({t})"
            rtype = t
        runners.append(f"""
static void run{i}(void)
{{
    FILE *fi = fopen("in{i}.bin", "rb");
    FILE *fo = fopen("out{i}.bin", "wb");
    FILE *fb = fopen("batch{i}.bin", "wb");
    {t} x[{n_in}], *all = 0;
    {rtype} *res;
    unsigned char *st;
    size_t rows = 0, bad;
    if (!fi || !fo || !fb) exit(3);
    while (fread(x, sizeof({t}), {n_in}, fi) == {n_in}) {{
        {call}
        int leaf = {pre}_leaf(x);
        fwrite(&s, sizeof(int), 1, fo);
        fwrite(&leaf, sizeof(int), 1, fo);
        fwrite(y, {width}, {n_out}, fo);
        {extra}
        all = realloc(all, sizeof({t}) * {n_in} * (rows + 1));
        if (!all) exit(3);
        memcpy(all + {n_in} * rows, x, sizeof({t}) * {n_in});
        ++rows;
    }}
    res = malloc(sizeof({rtype}) * {n_out} * (rows + 1));
    st = malloc(rows + 1);
    if (!res || !st) exit(3);
    bad = {pre}_eval_batch(rows, all, res, st);
    fwrite(&bad, sizeof(size_t), 1, fb);
    fwrite(st, 1, rows, fb);
    fwrite(res, sizeof({rtype}), {n_out} * rows, fb);
    if ({pre}_eval_batch(rows, all, res, 0) != bad) exit(4);
    free(all);
    free(res);
    free(st);
    fclose(fi);
    fclose(fo);
    fclose(fb);
}}""")
    main = ["int main(void)", "{"] + [f"    run{i}();" for i in range(len(units))]
    main += ["    return 0;", "}"]
    (workdir / "driver.c").write_text("\n".join(driver + runners + [""] + main) + "\n")
    exe = workdir / "driver"
    cmd = [
        GCC or "gcc",
        *(cflags or CFLAGS),
        "-o",
        str(exe),
        str(workdir / "driver.c"),
        *sources,
        "-lm",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=workdir)
    assert proc.returncode == 0, f"gcc failed:\n{proc.stderr[:4000]}"
    return exe


def run_units(
    exe: Path, units: list[Unit], inputs: list[np.ndarray]
) -> list[dict[str, np.ndarray]]:
    """Run the program on one input array per unit; per unit: status, leaf, values."""
    workdir = exe.parent
    for i, (u, X) in enumerate(zip(units, inputs, strict=True)):
        X = np.ascontiguousarray(X, dtype=np.float32 if u.dtype == "float" else np.float64)
        (workdir / f"in{i}.bin").write_bytes(X.tobytes())
    subprocess.run([str(exe)], check=True, cwd=workdir, timeout=120)
    results = []
    for i, u in enumerate(units):
        real = np.float32 if u.dtype == "float" else np.float64
        fields = [("status", np.int32), ("leaf", np.int32)]
        if u.policy.is_discrete:
            k = len(u.policy.actions or ())
            fields += [
                ("values", np.int32, (1,)),
                ("proba_status", np.int32),
                ("proba", real, (k,)),
            ]
        else:
            fields.append(("values", real, (len(u.policy.outputs),)))
        data = np.frombuffer((workdir / f"out{i}.bin").read_bytes(), dtype=np.dtype(fields))
        rows = len(inputs[i])
        assert len(data) == rows
        values = data["values"][:, 0] if u.policy.is_discrete else data["values"]
        got = {"status": data["status"], "leaf": data["leaf"], "values": values}
        if u.policy.is_discrete:
            got["proba_status"], got["proba"] = data["proba_status"], data["proba"]
        batch = (workdir / f"batch{i}.bin").read_bytes()
        size = np.dtype(np.uintp).itemsize
        got["batch_bad"] = int(np.frombuffer(batch[:size], dtype=np.uintp)[0])
        got["batch_status"] = np.frombuffer(batch[size : size + rows], dtype=np.uint8)
        rest = np.frombuffer(batch[size + rows :], dtype=np.int32 if u.policy.is_discrete else real)
        got["batch_values"] = rest if u.policy.is_discrete else rest.reshape(rows, -1)
        results.append(got)
    return results


def import_module(
    policy: Policy, workdir: Path, prefix: str, mode: str, domain_check: bool = True
) -> ModuleType:
    """Generate ``<prefix>.py`` in ``workdir`` and import it under a unique name."""
    ((name, text),) = generate_python(
        policy, prefix=prefix, mode=mode, domain_check=domain_check
    ).items()
    path = workdir / name
    path.write_text(text)
    unique = f"_icct_generated_{prefix}_{abs(hash(str(workdir)))}"
    spec = importlib.util.spec_from_file_location(unique, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[unique] = module
    spec.loader.exec_module(module)
    return module


def _outside(policy: Policy) -> np.ndarray:
    """Rows just outside each declared bound (one ulp), plus NaN and infinities."""
    base = domain_samples(policy, np.random.default_rng(7), 1)[0]
    rows = []
    for i, inp in enumerate(policy.inputs):
        specials = [math.nan, math.inf, -math.inf]
        if inp.low is not None:
            specials += [math.nextafter(inp.low, -math.inf), inp.low]
        if inp.high is not None:
            specials += [math.nextafter(inp.high, math.inf), inp.high]
        for v in specials:
            row = base.copy()
            row[i] = v
            rows.append(row)
    return np.array(rows).reshape(-1, len(policy.inputs))


def double_probes(policy: Policy, seed: int, count: int = 150) -> np.ndarray:
    """Random domain inputs, every threshold and its float64 neighbours (in and out of the
    domain), NaN, infinities, and values one ulp outside each bound."""
    rng = np.random.default_rng(seed)
    wide = rng.uniform(-6, 6, (count // 3, len(policy.inputs)))
    return np.concatenate(
        [
            domain_samples(policy, rng, count),
            threshold_probes(policy, rng, inside=False),
            wide,
            _outside(policy),
        ]
    )


def _f32_neighbours(v: float) -> list[float]:
    f = np.float32(v)
    with np.errstate(over="ignore"):
        return [
            float(np.nextafter(f, np.float32(-np.inf))),
            float(f),
            float(np.nextafter(f, np.float32(np.inf))),
        ]


def float_probes(policy: Policy, seed: int, count: int = 150) -> np.ndarray:
    """float32 inputs: random in and around the domain, for every threshold and bound the
    float32 values at and next to its directed roundings, specials (NaN, +-inf, +-max,
    subnormals, signed zeros)."""
    rng = np.random.default_rng(seed)
    n = len(policy.inputs)
    with np.errstate(over="ignore"):
        huge = (
            rng.standard_normal((count // 3, n)) * 10.0 ** rng.integers(-40, 39, (count // 3, n))
        ).astype(np.float32)
    X = [
        domain_samples(policy, rng, count).astype(np.float32),
        rng.uniform(-6, 6, (count // 3, n)).astype(np.float32),
        huge,
    ]
    landmarks: list[tuple[int, float]] = []
    for node in policy.nodes:
        if isinstance(node, Split):
            landmarks.append((node.feature, node.threshold))
    for i, inp in enumerate(policy.inputs):
        landmarks += [(i, b) for b in (inp.low, inp.high) if b is not None]
    specials = [
        math.nan,
        math.inf,
        -math.inf,
        3.4028234663852886e38,
        -3.4028234663852886e38,
        1e-45,
        -1e-45,
        0.0,
        -0.0,
    ]
    for i in range(n):
        landmarks += [(i, s) for s in specials]
    for feature, v in landmarks:
        vals = (
            {v}
            if math.isnan(v)
            else set(_f32_neighbours(float32_at_most(v)) + _f32_neighbours(float32_at_least(v)))
        )
        for val in vals:
            rows = domain_samples(policy, rng, 2).astype(np.float32)
            rows[:, feature] = np.float32(val)
            X.append(rows)
    return np.concatenate(X).astype(np.float32)


def float_tolerance(policy: Policy, X: np.ndarray) -> np.ndarray:
    """The float variant's stated bound on |y_float - y_IR| per row and output (see
    ``export.c_codegen``): 2^-20 (1 + S) [times max(1, high - low)] plus 2^-20 (|low| +
    |high|) for clip and tanh_affine, S = |bias| + sum |coef x|."""
    leaves = leaf_index(policy, X.astype(np.float64))
    tol = np.empty((len(X), len(policy.outputs)))
    eps = 2.0**-20
    for r, leaf in enumerate(leaves):
        node = policy.nodes[int(leaf)]
        assert not isinstance(node, CategoricalLeaf)
        parts = (
            [(v, ()) for v in node.values]
            if isinstance(node, ConstantLeaf)
            else [(o.bias, tuple((t.feature, t.coef) for t in o.terms)) for o in node.outputs]
        )
        for j, (bias, terms) in enumerate(parts):
            s = abs(bias) + sum(abs(c * float(X[r, f])) for f, c in terms)
            t = policy.outputs[j].transform
            if t.kind == "identity":
                tol[r, j] = eps * (1 + s)
            else:
                assert t.low is not None and t.high is not None
                scale = max(1.0, t.high - t.low) if t.kind == "tanh_affine" else 1.0
                tol[r, j] = eps * ((1 + s) * scale + abs(t.low) + abs(t.high))
    return tol


def same_doubles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Bit-identical, or both NaN (a NaN's sign and payload are not part of the semantics)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return (a.view(np.uint64) == b.view(np.uint64)) | (np.isnan(a) & np.isnan(b))
