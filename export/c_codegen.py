"""C99 code generation: ``<prefix>.h`` and ``<prefix>.c``, a standalone controller.

The double variant computes bit for bit what ``icct.ir.evaluate`` computes: float64
comparisons against the stored thresholds (hexadecimal literals), linear leaves summed as
``((bias + c0*x0) + c1*x1) + ...``, the transforms in the reference's operation order with
the C library's ``tanh``, and no contraction into fused multiply-adds (a pragma for GCC and
clang; ISO modes such as ``-std=c99`` never contract). A compile-time check refuses targets
whose double arithmetic carries excess precision (x87).

The float variant takes ``float`` inputs and takes the IR's branch for every float input:
each threshold is replaced by the float ``F`` with ``f <= F`` iff ``(double)f op t`` (see
``export.floats``), domain bounds likewise. Its leaf arithmetic and transforms are float
(``tanhf``); the outputs differ from the reference by rounding only: for a leaf
``u = b + sum c_k x_k`` and ``S = |b| + sum |c_k x_k|``, ``|y_float - y| <= 2^-20 (1 + S)``
for identity and clip, times ``max(1, high - low)`` plus ``2^-20 (|low| + |high|)`` for
tanh_affine (as long as nothing overflows float at run time). A policy with a leaf or
tanh_affine constant (or span) beyond the float range is refused for the float variant.

Contraction: GCC obeys the pragma even under ``-ffp-contract=fast`` (checked); clang's
``-ffp-contract=fast`` disregards every pragma by design, so do not use it (nor
``-ffast-math``) for the double variant.

No allocation, no recursion, no mutable globals; only ``<math.h>``. The same policy and
options always give the same bytes, and the files name the IR's sha256.
"""

from __future__ import annotations

import math

from icct.ir import CategoricalLeaf, LinearLeaf, Policy, Split, Transform, digest

from .errors import ExportError
from .floats import (
    DOUBLE_MAX,
    FLOAT_MAX,
    c_double,
    c_float,
    double_le_threshold,
    float_at_least,
    float_at_most,
    float_le_threshold,
    nearest_float32,
)
from .names import c_comment, c_string, check_prefix, macro_names
from .plan import argmax, choose_mode, deployed, leaf_terms, node_note, preorder

DTYPES = ("double", "float")
NESTED_LIMIT = 100  # C99 promises 127 nested blocks; keep a margin

_NO_CONTRACT = """\
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#elif defined(__GNUC__)
#pragma GCC optimize ("fp-contract=off")
#endif
"""


class _Real:
    """Literals and functions of one C floating type."""

    def __init__(self, dtype: str) -> None:
        self.name = dtype
        self.is_float = dtype == "float"
        self.suffix = "f" if self.is_float else ""
        self.tanh = "tanhf" if self.is_float else "tanh"

    def lit(self, x: float, clip: bool = False) -> str:
        """A leaf or transform constant (nearest float in the float variant; ExportError
        when a finite constant other than a ``clip`` bound is beyond the float range,
        where the controller would compute with an infinity instead)."""
        if not self.is_float:
            return c_double(x)
        f = nearest_float32(x)
        if math.isinf(f) and math.isfinite(x) and not clip:
            raise ExportError(f"the constant {x!r} is beyond the range of float (largest "
                              f"{FLOAT_MAX!r}): the float variant cannot compute this "
                              "policy; use dtype 'double'")
        return c_float(f)

    def exact(self, x: float) -> str:
        """A value that is already of this type (a rounded threshold or bound)."""
        return c_float(x) if self.is_float else c_double(x)

    def split(self, node: Split, table: bool) -> tuple[str, str]:
        """(operator, literal) deciding ``x op t`` exactly like the IR for this type."""
        if self.is_float:
            return "<=", c_float(float_le_threshold(node.op, node.threshold))
        if table:
            return "<=", c_double(double_le_threshold(node.op, node.threshold))
        return node.op, c_double(node.threshold)

    def bounds(self, low: float | None, high: float | None) -> tuple[str, str]:
        """Literals L, H with ``L <= x && x <= H`` iff x is finite and in [low, high]."""
        if self.is_float:
            lo = -FLOAT_MAX if low is None else float_at_least(low)
            hi = FLOAT_MAX if high is None else float_at_most(high)
        else:
            lo = -DOUBLE_MAX if low is None else low
            hi = DOUBLE_MAX if high is None else high
        return self.exact(lo), self.exact(hi)


def generate_c(policy: Policy, *, prefix: str = "policy", dtype: str = "double",
               mode: str = "auto") -> dict[str, str]:
    """``{"<prefix>.h": ..., "<prefix>.c": ...}`` for ``policy``.

    Functions: ``int <prefix>_eval(const T in[], T out[])`` (discrete:
    ``int <prefix>_eval(const T in[], int *action)`` and
    ``const char *<prefix>_action_name(int action)``, NULL when out of range) returning 0
    when every input is finite and inside the declared domain, 1 otherwise (the outputs
    are computed either way); ``int <prefix>_leaf(const T in[])``, the IR node id of the
    leaf reached. T is ``double`` or ``float`` (``dtype``). ``mode``: ``"nested"`` if/else,
    ``"table"`` (static const tables and a loop), or ``"auto"`` (nested up to depth 32).
    """
    check_prefix(prefix, "c")
    if dtype not in DTYPES:
        raise ExportError(f"dtype must be 'double' or 'float', got {dtype!r}")
    chosen = choose_mode(policy, mode, NESTED_LIMIT, "C")
    writer = _Writer(policy, prefix, _Real(dtype), chosen)
    return {f"{prefix}.h": writer.header(), f"{prefix}.c": writer.source()}


class _Writer:
    def __init__(self, policy: Policy, prefix: str, real: _Real, mode: str) -> None:
        self.p = policy
        self.prefix = prefix
        self.macro = prefix.upper()
        self.real = real
        self.mode = mode
        self.sha = digest(policy)
        self.in_type = f"const {real.name} in[]"
        self.out_param = "int *action" if policy.is_discrete else f"{real.name} out[]"

    # ---------------------------------------------------------------- header
    def banner(self, filename: str) -> str:
        return (f"/* {filename}: policy \"{c_comment(self.p.name)}\", generated by icct "
                f"(export.generate_c, {self.real.name}, {self.mode} mode).\n"
                f" * IR sha256 {self.sha}. Do not edit: regenerate from the policy file. */\n")

    def header(self) -> str:
        p, m, pre = self.p, self.macro, self.prefix
        guard = f"{m}_H_{self.sha[:12].upper()}"
        lines = [self.banner(f"{pre}.h"), f"#ifndef {guard}", f"#define {guard}", "",
                 "#ifdef __cplusplus", 'extern "C" {', "#endif", "",
                 f'#define {m}_IR_SHA256 "{self.sha}"', f"#define {m}_N_IN {len(p.inputs)}"]
        if p.is_discrete:
            assert p.actions is not None
            lines.append(f"#define {m}_N_ACTIONS {len(p.actions)}")
        else:
            lines.append(f"#define {m}_N_OUT {len(p.outputs)}")
        lines += ["", "/* Inputs: index in in[], name [unit], declared domain (closed). */"]
        for ident, i in zip(macro_names(p.input_names, "IN"), range(len(p.inputs)),
                            strict=True):
            inp = p.inputs[i]
            lo = "-inf" if inp.low is None else repr(inp.low)
            hi = "inf" if inp.high is None else repr(inp.high)
            lines.append(f"#define {m}_IN_{ident} {i} /* {c_comment(inp.name)} "
                         f"[{c_comment(inp.unit)}] {lo} .. {hi} */")
        if p.is_discrete:
            assert p.actions is not None
            lines += ["", "/* Actions: the value *action takes. */"]
            for ident, k in zip(macro_names(p.actions, "ACTION"), range(len(p.actions)),
                                strict=True):
                lines.append(f"#define {m}_ACTION_{ident} {k} /* {c_comment(p.actions[k])} */")
        else:
            lines += ["", "/* Outputs: index in out[], name [unit], deployed transform. */"]
            for ident, j in zip(macro_names(p.output_names, "OUT"), range(len(p.outputs)),
                                strict=True):
                out = p.outputs[j]
                lines.append(f"#define {m}_OUT_{ident} {j} /* {c_comment(out.name)} "
                             f"[{c_comment(out.unit)}] {_transform_note(out.transform)} */")
        what = "the action index" if p.is_discrete else "the deployed outputs"
        lines += [
            "",
            f"/* Writes {what}; returns 0 when every input is finite and inside its declared",
            "   domain, 1 otherwise (the result is computed by the IR semantics either way). */",
            f"int {pre}_eval({self.in_type}, {self.out_param});",
            "",
            "/* The IR node id of the leaf the input reaches. */",
            f"int {pre}_leaf({self.in_type});",
        ]
        if p.is_discrete:
            lines += ["", "/* The name of an action as a UTF-8 string; NULL (0) when out of "
                      "range. */", f"const char *{pre}_action_name(int action);"]
        lines += ["", "#ifdef __cplusplus", "}", "#endif", "", f"#endif /* {guard} */", ""]
        return "\n".join(lines)

    # ---------------------------------------------------------------- source
    def source(self) -> str:
        parts = [self.banner(f"{self.prefix}.c"), "#include <math.h>",
                 f'#include "{self.prefix}.h"', "", _NO_CONTRACT]
        if not self.real.is_float:
            parts += ["/* Bit-exact results need double arithmetic without excess precision. */",
                      f"typedef char {self.prefix}_needs_plain_double"
                      "[sizeof(double_t) == sizeof(double) ? 1 : -1];", ""]
        if self.mode == "table":
            parts.append(self.tables())
            parts.append(self.table_functions())
        else:
            parts.append(self.nested_functions())
        if self.p.is_discrete:
            parts.append(self.action_names())
        return "\n".join(parts)

    def status(self) -> list[str]:
        """The domain check, short-circuit: in the usual in-domain case every branch goes
        the same way and is predicted (measured faster than a branch-free ``&`` chain)."""
        if not self.p.inputs:
            return ["    const int status = 0;", "    (void)in;"]
        terms = []
        for i, inp in enumerate(self.p.inputs):
            lo, hi = self.real.bounds(inp.low, inp.high)
            terms.append(f"in[{i}] >= {lo} && in[{i}] <= {hi}")
        body = " &&\n        ".join(terms)
        return [f"    const int status = !(\n        {body});"]

    def leaf_values(self, i: int, indent: str) -> list[str]:
        """Assignments of the deployed outputs y0.. (or the action) at leaf ``i``."""
        node = self.p.nodes[i]
        if isinstance(node, CategoricalLeaf):
            return [f"{indent}a = {argmax(node.probs)};"]
        lines = []
        for j, (bias, terms) in enumerate(leaf_terms(self.p, node)):
            if not terms:
                lines.append(f"{indent}y{j} = {self.real.lit(deployed(self.p, j, bias))};")
                continue
            expr = " + ".join([self.real.lit(bias)] +
                              [f"{self.real.lit(c)} * in[{f}]" for f, c in terms])
            lines.append(f"{indent}u = {expr};")
            lines.append(f"{indent}y{j} = {self.transform(self.p.outputs[j].transform, 'u')};")
        return lines

    def finish(self) -> list[str]:
        if self.p.is_discrete:
            return ["    *action = a;", "    return status;"]
        outs = [f"    out[{j}] = y{j};" for j in range(len(self.p.outputs))]
        return [*outs, "    return status;"]

    def transform(self, t: Transform, u: str) -> str:
        r = self.real
        if t.kind == "identity":
            return u
        assert t.low is not None and t.high is not None
        if t.kind == "clip":
            # a clip bound beyond the float range may round to an infinity: it never binds
            # a finite float, as the IR's bound never binds a value float can hold
            lo, hi = r.lit(t.low, clip=True), r.lit(t.high, clip=True)
            return f"{u} < {lo} ? {lo} : ({u} > {hi} ? {hi} : {u})"
        lo = r.lit(t.low)
        span = (r.lit(nearest_float32(t.high) - nearest_float32(t.low)) if r.is_float
                else c_double(t.high - t.low))
        return f"{lo} + (0.5{r.suffix} * ({r.tanh}({u}) + 1.0{r.suffix})) * {span}"

    def locals(self) -> list[str]:
        if self.p.is_discrete:
            return ["    int a = 0;"]
        zero = f"0.0{self.real.suffix}"
        names = [f"y{j} = {zero}" for j in range(len(self.p.outputs))]
        if _has_terms(self.p):
            names.insert(0, f"u = {zero}")
        return [f"    {self.real.name} {', '.join(names)};"]

    def nested_functions(self) -> str:
        pre = self.prefix
        eval_lines = [f"int {pre}_eval({self.in_type}, {self.out_param})", "{",
                      *self.status(), *self.locals()]
        eval_lines += self.nested_body(leaf_id=False)
        eval_lines += [*self.finish(), "}", ""]
        leaf_lines = [f"int {pre}_leaf({self.in_type})", "{"]
        if not any(isinstance(n, Split) for n in self.p.nodes):
            leaf_lines.append("    (void)in;")
        leaf_lines += [*self.nested_body(leaf_id=True), "}", ""]
        return "\n".join(eval_lines + leaf_lines)

    def nested_body(self, leaf_id: bool) -> list[str]:
        lines = []
        for event, i, level in preorder(self.p):
            pad = "    " * (level + 1)
            node = self.p.nodes[i]
            if event == "split":
                assert isinstance(node, Split)
                op, lit = self.real.split(node, table=False)
                lines.append(f"{pad}if (in[{node.feature}] {op} {lit}) {{ "
                             f"/* {c_comment(node_note(self.p, i))} */")
            elif event == "else":
                lines.append(f"{pad}}} else {{")
            elif event == "end":
                lines.append(f"{pad}}}")
            elif leaf_id:
                lines.append(f"{pad}return {i}; /* {c_comment(node_note(self.p, i))} */")
            else:
                lines.append(f"{pad}/* {c_comment(node_note(self.p, i))} */")
                lines += self.leaf_values(i, pad)
        return lines

    # ---------------------------------------------------------------- table mode
    def tables(self) -> str:
        p, r = self.p, self.real
        n = len(p.nodes)
        rows = []
        leaf_number: dict[int, int] = {}
        for i, node in enumerate(p.nodes):
            if isinstance(node, Split):
                _, lit = r.split(node, table=True)
                rows.append(f"    {{{node.feature}, {lit}, {{{node.false}, {node.true}}}}}, "
                            f"/* {c_comment(node_note(p, i))} */")
            else:
                leaf_number[i] = len(leaf_number)
                rows.append(f"    {{-1, 0, {{{leaf_number[i]}, {leaf_number[i]}}}}}, "
                            f"/* {c_comment(node_note(p, i))} */")
        lines = [
            "/* One row per IR node: feature (-1: a leaf), threshold, children {false, true}.",
            "   A split sends x to child[in[feature] <= threshold]; for a leaf, child holds",
            "   its leaf number. */",
            f"struct {self.prefix}_node {{ int feature; {r.name} threshold; int child[2]; }};",
            f"static const struct {self.prefix}_node k_nodes[{n}] = {{", *rows, "};", "",
        ]
        if p.is_discrete:
            actions = [str(argmax(p.nodes[i].probs)) for i in leaf_number]  # type: ignore[union-attr]
            lines += ["/* The deployed action (argmax, lowest index on ties) of each leaf. */",
                      f"static const int k_action[{len(actions)}] = {{{', '.join(actions)}}};",
                      ""]
            return "\n".join(lines)
        m = len(p.outputs)
        bias, start, feature, coef = [], [0], [], []
        for i in leaf_number:
            for j, (b, terms) in enumerate(leaf_terms(p, p.nodes[i])):  # type: ignore[arg-type]
                bias.append(r.lit(b if terms else deployed(p, j, b)))
                feature += [str(f) for f, _ in terms]
                coef += [r.lit(c) for _, c in terms]
                start.append(len(feature))
        lines += [
            f"/* Leaf values: output j of leaf l is k_bias[s] (s = l*{m} + j) plus the terms",
            "   k_coef[k] * in[k_feature[k]] for k from k_start[s] to k_start[s + 1] - 1,",
            "   added in this order, then transformed; without terms k_bias holds the deployed",
            "   output itself. */",
            _array(f"static const {r.name} k_bias[{len(bias)}]", bias),
            _array(f"static const int k_start[{len(start)}]", [str(s) for s in start]),
            _array(f"static const int k_feature[{max(1, len(feature))}]", feature or ["0"]),
            _array(f"static const {r.name} k_coef[{max(1, len(coef))}]", coef or ["0"]),
            "",
        ]
        return "\n".join(lines)

    def table_functions(self) -> str:
        pre, r, p = self.prefix, self.real, self.p
        route = [
            f"static int {pre}_route({self.in_type})",
            "{",
            "    int n = 0;",
            "    while (k_nodes[n].feature >= 0)",
            "        n = k_nodes[n].child[in[k_nodes[n].feature] <= k_nodes[n].threshold];",
            "    return n;",
            "}",
            "",
            f"int {pre}_leaf({self.in_type})",
            "{",
            f"    return {pre}_route(in);",
            "}",
            "",
            f"int {pre}_eval({self.in_type}, {self.out_param})",
            "{",
            *self.status(),
            f"    const int leaf = k_nodes[{pre}_route(in)].child[0];",
        ]
        if p.is_discrete:
            route += ["    *action = k_action[leaf];", "    return status;", "}", ""]
            return "\n".join(route)
        m = len(p.outputs)
        route += [
            f"    {r.name} u[{m}];",
            "    int j;",
            f"    for (j = 0; j < {m}; ++j) {{",
            f"        const int s = leaf * {m} + j;",
            f"        {r.name} v = k_bias[s];",
            "        int k;",
            "        for (k = k_start[s]; k < k_start[s + 1]; ++k)",
            "            v += k_coef[k] * in[k_feature[k]];",
            "        u[j] = v;",
            "    }",
            *[f"    out[{j}] = u[{j}];" if o.transform.kind == "identity" else
              f"    out[{j}] = k_start[leaf * {m} + {j}] == k_start[leaf * {m} + {j + 1}] ? u[{j}] "
              f": {self.transform(o.transform, f'u[{j}]')};"
              for j, o in enumerate(p.outputs)],
            "    return status;",
            "}",
            "",
        ]
        return "\n".join(route)

    def action_names(self) -> str:
        assert self.p.actions is not None
        names = [f"    {c_string(a)}, /* {c_comment(a)} */" for a in self.p.actions]
        k = len(self.p.actions)
        return "\n".join([
            f"static const char *const k_action_names[{k}] = {{", *names, "};", "",
            f"const char *{self.prefix}_action_name(int action)",
            "{",
            f"    return action >= 0 && action < {k} ? k_action_names[action] : 0;",
            "}",
            "",
        ])


def _has_terms(policy: Policy) -> bool:
    return any(isinstance(n, LinearLeaf) and any(o.terms for o in n.outputs)
               for n in policy.nodes)


def _array(decl: str, values: list[str], per_line: int = 6) -> str:
    rows = [", ".join(values[i:i + per_line]) for i in range(0, len(values), per_line)]
    return f"{decl} = {{\n    " + ",\n    ".join(rows) + "\n};"


def _transform_note(t: Transform) -> str:
    if t.kind == "identity":
        return "identity"
    return f"{t.kind} [{t.low!r}, {t.high!r}]"
