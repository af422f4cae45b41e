"""Names from an IR file cannot inject code: generated C and Python compile, run, compute
the reference results, give the names back exactly, and hold none of the injected text
outside comments (where it is escaped) and string literals (where it is escaped)."""

from __future__ import annotations

import io
import re
import subprocess
import tokenize
from pathlib import Path

import numpy as np
import pytest

from export import generate_c, generate_python
from icct.ir import (
    CategoricalLeaf,
    Input,
    LinearLeaf,
    LinearOutput,
    Output,
    Policy,
    Split,
    Term,
    Transform,
)
from tests.export.test_export_codegen import check_c_results
from tests.support.export_helpers import (
    GCC,
    Unit,
    compile_units,
    double_probes,
    float_probes,
    import_module,
    needs_gcc,
    run_units,
    same_doubles,
)

INPUT_NAMES = [
    "a\"b'c\\d",
    "x */ int EVIL_A = 1; /* y",
    "line\n#include <stdio.h>\nEVIL_B();",
    "tri ??/\nEVIL_C = 1; ??= ??( ??)",
    "return",
    "int",
    "class",
    "θ ünïcödé \u2028 EVIL_D \U0001f600",
    "back\\\nslash EVIL_L",
]
OUTPUT_NAMES = ["y */ EVIL_E(); /*", '"""EVIL_F"""', "def"]
ACTIONS = ['"); EVIL_I("', "\\\\??/", "a\nEVIL_J", "??=define EVIL_K 1", "é\x00\x7f"]
POLICY_NAME = "p\r\n# -*- coding: rot13 -*-\nEVIL_G = 1 */ #include <stdlib.h>"
UNIT = "m*/EVIL_H/*\\"
MARKERS = re.compile(r"EVIL_[A-Z]|#include <std(io|lib)>|coding: rot13")


def nasty(discrete: bool) -> Policy:
    n = len(INPUT_NAMES)
    inputs = [
        Input(name, UNIT, -2.0 if i % 2 else None, 2.0, description="*/ EVIL_X")
        for i, name in enumerate(INPUT_NAMES)
    ]
    split = Split(1, "<=", 0.25, 1, 2)
    if discrete:
        leaves = [
            CategoricalLeaf((0.1, 0.2, 0.3, 0.4, 0.0)),
            CategoricalLeaf((0.5, 0.0, 0.0, 0.0, 0.5)),
        ]
        return Policy(POLICY_NAME, inputs, [], [split, *leaves], actions=ACTIONS)
    outputs = [
        Output(name, UNIT, Transform("tanh_affine", -1.0, 1.0) if j == 0 else Transform())
        for j, name in enumerate(OUTPUT_NAMES)
    ]
    leaf = LinearLeaf(
        tuple(
            LinearOutput(0.5 * j, (Term(j % n, 1.5), Term(n - 1, -0.25)))
            for j in range(len(outputs))
        )
    )
    other = LinearLeaf(tuple(LinearOutput(-1.0, (Term(3, 2.0),)) for _ in outputs))
    return Policy(
        POLICY_NAME,
        inputs,
        outputs,
        [split, leaf, other],
        description="*/ EVIL_Y \n#include <stdio.h>",
    )


def c_code_only(text: str) -> str:
    """C text without comments and string literals (after checking both are well formed)."""
    out, i = [], 0
    while i < len(text):
        if text.startswith("/*", i):
            end = text.index("*/", i + 2)
            comment = text[i + 2 : end]
            assert "/*" not in comment and "??" not in comment
            i = end + 2
        elif text[i] == '"':
            m = re.compile(r'"(?:\\[0-7]{3}|[A-Za-z0-9 _\-.,:;=+])*"').match(text, i)
            assert m, text[i : i + 80]
            i = m.end()
        else:
            out.append(text[i])
            i += 1
    return "".join(out)


def python_code_only(text: str) -> str:
    tokens = tokenize.generate_tokens(io.StringIO(text).readline)
    return " ".join(t.string for t in tokens if t.type not in (tokenize.COMMENT, tokenize.STRING))


@pytest.mark.parametrize("discrete", [False, True])
def test_generated_text_holds_no_injected_code(discrete: bool) -> None:
    policy = nasty(discrete)
    for dtype in ("double", "float"):
        for mode in ("nested", "table"):
            for name, text in generate_c(policy, prefix="nasty", dtype=dtype, mode=mode).items():
                assert text.isascii(), name
                # Names become identifiers only as sanitized macro names.
                code = re.sub(r"\bNASTY_(IN|OUT|ACTION)_[A-Z0-9_]+\b", "", c_code_only(text))
                assert not MARKERS.search(code), (name, MARKERS.search(code))
                assert "??" not in text
    for mode in ("nested", "table"):
        ((_, text),) = generate_python(policy, prefix="nasty", mode=mode).items()
        assert text.isascii()
        head = text.splitlines()[:2]
        assert not any("coding" in line for line in head)
        code = python_code_only(text)
        assert not MARKERS.search(code), MARKERS.search(code)
        for line in text.splitlines():
            if "#" in line:  # a comment never holds a raw line break: it is one line
                assert "\r" not in line and "\x0c" not in line


@needs_gcc
@pytest.mark.parametrize("discrete", [False, True])
def test_nasty_names_compile_run_and_come_back_exactly(discrete: bool, tmp_path: Path) -> None:
    policy = nasty(discrete)
    units = [
        Unit(policy, d, m, f"nasty_{d}_{m}")
        for d in ("double", "float")
        for m in ("nested", "table")
    ]
    inputs = [
        double_probes(policy, 5) if u.dtype == "double" else float_probes(policy, 5) for u in units
    ]
    for u, X, got in zip(
        units, inputs, run_units(compile_units(units, tmp_path), units, inputs), strict=True
    ):
        check_c_results(u, X, got)
    for mode in ("nested", "table"):
        mod = import_module(policy, tmp_path, f"nasty_py_{mode}", mode)
        assert tuple(INPUT_NAMES) == mod.INPUTS
        if discrete:
            assert tuple(ACTIONS) == mod.ACTIONS
            assert [mod.action_name(k) for k in range(len(ACTIONS))] == ACTIONS
        else:
            assert tuple(OUTPUT_NAMES) == mod.OUTPUTS
            x = np.linspace(-1, 1, len(INPUT_NAMES))
            from icct.ir import evaluate

            assert same_doubles(np.array(mod.evaluate(x)[1]), evaluate(policy, x)).all()
    if discrete:
        # The action-name lookup gives back the exact UTF-8 bytes of every name.
        files = generate_c(policy, prefix="names")
        for name, text in files.items():
            (tmp_path / name).write_text(text)
        (tmp_path / "main.c").write_text(
            '#include <stdio.h>\n#include "names.h"\nint main(void)\n{\n    int k;\n'
            "    for (k = -1; k <= NAMES_N_ACTIONS; ++k) {\n"
            "        const char *s = names_action_name(k);\n"
            '        if (s) { fputs(s, stdout); fputc(0, stdout); } else fputs("(null)", stdout);\n'
            "    }\n    return 0;\n}\n"
        )
        exe = tmp_path / "names"
        subprocess.run(
            [
                GCC or "gcc",
                "-std=c99",
                "-Wall",
                "-Wextra",
                "-Werror",
                "-pedantic",
                "-O2",
                "-o",
                str(exe),
                str(tmp_path / "main.c"),
                str(tmp_path / "names.c"),
                "-lm",
            ],
            check=True,
        )
        out = subprocess.run([str(exe)], capture_output=True, check=True).stdout
        # NUL inside a name ends the C string: names are compared up to their first NUL.
        want = b"(null)" + b"".join(a.encode().split(b"\0")[0] + b"\0" for a in ACTIONS) + b"(null)"
        assert out == want
