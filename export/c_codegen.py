"""C99 code generation: ``<prefix>.h`` and ``<prefix>.c``, a standalone controller.

The double variant computes bit for bit what ``icct.ir.evaluate`` computes: float64
comparisons against the stored thresholds (hexadecimal literals), linear leaves summed as
``((bias + c0*x0) + c1*x1) + ...``, the transforms in the reference's operation order with
the C library's ``tanh``, and no contraction into fused multiply-adds (a pragma for GCC and
clang; ISO modes such as ``-std=c99`` never contract). Compile-time checks refuse targets
whose double is not IEEE binary64 (``DBL_MANT_DIG != 53``) or whose double arithmetic
carries excess precision (x87).

The float variant takes ``float`` inputs and takes the IR's branch for every float input:
each threshold is replaced by the float ``F`` with ``f <= F`` iff ``(double)f op t`` (see
``icct.ir.floats``), domain bounds likewise. Its leaf arithmetic and transforms are float
(``tanhf``); the outputs differ from the reference by rounding only: for a leaf
``u = b + sum c_k x_k`` and ``S = |b| + sum |c_k x_k|``, ``|y_float - y| <= 2^-20 (1 + S)``
for identity and clip, times ``max(1, high - low)`` plus ``2^-20 (|low| + |high|)`` for
tanh_affine (as long as nothing overflows float at run time). A policy with a leaf or
tanh_affine constant (or span) beyond the float range is refused for the float variant.

Nested mode writes the tree as if/else code that nests only the smaller side of each
split and returns from each leaf (``plan.flat_preorder``): a chain of any depth stays
flat. Table mode writes static tables (indices in the smallest unsigned type that holds
them) and a loop. ``auto`` nests up to ``AUTO_NODES`` nodes (gcc -O2 took 13-22 s on
trees of 34-35k nodes), and uses tables beyond. The nested code is inlined into eval, its
one caller (the batch calls eval); the leaf id and the probabilities walk the node table, data
that compiles in a fraction of a second, so there is one copy of the code to compile. In
trees of more than ``HINT_NODES`` nodes the smaller side of each split is marked unlikely
(``__builtin_expect``): the larger side, which usually holds more of the inputs, stays on
the straight path. The domain check reads only the inputs the tree reads (the others
cannot change the result), branch-free in one pass.

Contraction: GCC obeys the pragma even under ``-ffp-contract=fast`` (checked); clang's
``-ffp-contract=fast`` disregards every pragma by design, so do not use it (nor
``-ffast-math``) for the double variant. ``-ffinite-math-only`` (part of ``-ffast-math``)
lets a compiler drop the finiteness part of the domain check.

No allocation, no recursion, no mutable globals; only ``<math.h>`` and the freestanding
``<float.h>``, ``<stddef.h>`` and ``<stdint.h>``. The same policy and options always give
the same bytes, and the files name the IR's sha256.
"""

from __future__ import annotations

import math

from icct.ir import CategoricalLeaf, Policy, Split, Transform, digest
from icct.ir.floats import (
    DBL_MAX,
    FLOAT_MAX,
    float32_at_least,
    float32_at_most,
    float32_le_threshold,
    le_threshold,
    nearest_float32,
)

from .errors import ExportError
from .literals import c_double, c_float
from .names import c_comment, c_string, check_prefix, macro_names
from .plan import (
    argmax,
    choose_mode,
    deployed,
    features_read,
    flat_preorder,
    leaf_terms,
    nesting,
    node_note,
    subtree_sizes,
)

DTYPES = ("double", "float")
NESTED_LIMIT = 100  # C99 promises 127 nested blocks; keep a margin
AUTO_NODES = 40_000  # auto: nested code up to this many nodes (gcc -O2: ~20 s), tables beyond
HINT_NODES = 5_000  # beyond this many nodes, nested code marks the smaller side unlikely

_NO_CONTRACT = """\
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#elif defined(__GNUC__)
#pragma GCC optimize ("fp-contract=off")
#endif
"""


def _uint(largest: int) -> str:
    """The smallest standard unsigned type holding 0..largest."""
    for bits in (8, 16, 32):
        if largest < 2**bits:
            return f"uint_least{bits}_t"
    return "uint_least64_t"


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
            raise ExportError(
                f"the constant {x!r} is beyond the range of float (largest "
                f"{FLOAT_MAX!r}): the float variant cannot compute this "
                "policy; use dtype 'double'"
            )
        return c_float(f)

    def exact(self, x: float) -> str:
        """A value that is already of this type (a rounded threshold or bound)."""
        return c_float(x) if self.is_float else c_double(x)

    def split(self, node: Split, table: bool) -> tuple[str, str]:
        """(operator, literal) deciding ``x op t`` exactly like the IR for this type."""
        if self.is_float:
            return "<=", c_float(float32_le_threshold(node.op, node.threshold))
        if table:
            return "<=", c_double(le_threshold(node.op, node.threshold))
        return node.op, c_double(node.threshold)

    def bounds(self, low: float | None, high: float | None) -> tuple[str, str]:
        """Literals L, H with ``L <= x && x <= H`` iff x is finite and in [low, high]."""
        if self.is_float:
            lo = -FLOAT_MAX if low is None else float32_at_least(low)
            hi = FLOAT_MAX if high is None else float32_at_most(high)
        else:
            lo = -DBL_MAX if low is None else low
            hi = DBL_MAX if high is None else high
        return self.exact(lo), self.exact(hi)


def generate_c(
    policy: Policy,
    *,
    prefix: str = "policy",
    dtype: str = "double",
    mode: str = "auto",
    domain_check: bool = True,
) -> dict[str, str]:
    """``{"<prefix>.h": ..., "<prefix>.c": ...}`` for ``policy``.

    Functions: ``int <prefix>_eval(const T in[], T out[])`` (discrete:
    ``int <prefix>_eval(const T in[], int *action)``, ``int <prefix>_proba(const T in[],
    T proba[])`` with the leaf's class probabilities, and ``const char
    *<prefix>_action_name(int action)``, NULL when out of range) returning 0 when every
    input the tree reads is finite and inside its declared domain, 1 otherwise (the outputs
    are computed either way); ``size_t <prefix>_eval_batch(size_t rows, const T in[], T
    out[], unsigned char status[])`` for ``rows`` inputs one after the other (``status``
    may be NULL; returns how many rows had status 1); ``int <prefix>_leaf(const T in[])``,
    the IR node id of the leaf reached. T is ``double`` or ``float`` (``dtype``).
    ``mode``: ``"nested"`` if/else, ``"table"`` (static const tables and a loop), or
    ``"auto"`` (nested up to ``AUTO_NODES`` nodes). ``domain_check=False`` leaves the check
    out: the status is then always 0, even for NaN or out-of-domain inputs (unsafe: only
    where the caller guarantees finite in-domain inputs).
    """
    check_prefix(prefix, "c")
    if dtype not in DTYPES:
        raise ExportError(f"dtype must be 'double' or 'float', got {dtype!r}")
    chosen = choose_mode(policy, mode, AUTO_NODES)
    if chosen == "nested" and nesting(policy) > NESTED_LIMIT:  # needs 2**100 nodes
        raise ExportError(
            f"nested C code is limited to {NESTED_LIMIT} levels of blocks: use mode 'table'"
        )
    writer = _Writer(policy, prefix, _Real(dtype), chosen, domain_check)
    return {f"{prefix}.h": writer.header(), f"{prefix}.c": writer.source()}


class _Writer:
    def __init__(
        self, policy: Policy, prefix: str, real: _Real, mode: str, domain_check: bool
    ) -> None:
        self.p = policy
        self.prefix = prefix
        self.macro = prefix.upper()
        self.real = real
        self.mode = mode
        self.domain_check = domain_check
        self.sha = digest(policy)
        self.in_type = f"const {real.name} in[]"
        self.out_param = "int *action" if policy.is_discrete else f"{real.name} out[]"
        self.leaves = [i for i, node in enumerate(policy.nodes) if not isinstance(node, Split)]
        self.leaf_number = {k: r for r, k in enumerate(self.leaves)}
        self.hint = mode == "nested" and len(policy.nodes) > HINT_NODES

    # ---------------------------------------------------------------- header
    def banner(self, filename: str) -> str:
        check = "" if self.domain_check else ", no domain check"
        return (
            f'/* {filename}: policy "{c_comment(self.p.name)}", generated by icct '
            f"(export.generate_c, {self.real.name}, {self.mode} mode{check}).\n"
            f" * IR sha256 {self.sha}. Do not edit: regenerate from the policy file. */\n"
        )

    def status_note(self) -> list[str]:
        if not self.domain_check:
            return [
                "/* Generated without the domain check (unsafe): the status is always 0,",
                "   even for NaN or out-of-domain inputs; the caller guarantees them. */",
            ]
        return [
            "/* The status: 0 when every input the policy reads is finite and inside its",
            "   declared domain, 1 otherwise (the result is computed by the IR semantics",
            "   either way; inputs the policy never reads cannot change it). */",
        ]

    def header(self) -> str:
        p, m, pre, t = self.p, self.macro, self.prefix, self.real.name
        guard = f"{m}_H_{self.sha[:12].upper()}"
        lines = [
            self.banner(f"{pre}.h"),
            f"#ifndef {guard}",
            f"#define {guard}",
            "",
            "#include <stddef.h>",
            "",
            "#ifdef __cplusplus",
            'extern "C" {',
            "#endif",
            "",
            f'#define {m}_IR_SHA256 "{self.sha}"',
            f"#define {m}_N_IN {len(p.inputs)}",
        ]
        if p.is_discrete:
            assert p.actions is not None
            lines.append(f"#define {m}_N_ACTIONS {len(p.actions)}")
        else:
            lines.append(f"#define {m}_N_OUT {len(p.outputs)}")
        lines += ["", "/* Inputs: index in in[], name [unit], declared domain (closed). */"]
        for ident, i in zip(macro_names(p.input_names, "IN"), range(len(p.inputs)), strict=True):
            inp = p.inputs[i]
            lo = "-inf" if inp.low is None else repr(inp.low)
            hi = "inf" if inp.high is None else repr(inp.high)
            lines.append(
                f"#define {m}_IN_{ident} {i} /* {c_comment(inp.name)} "
                f"[{c_comment(inp.unit)}] {lo} .. {hi} */"
            )
        if p.is_discrete:
            assert p.actions is not None
            lines += ["", "/* Actions: the value *action takes. */"]
            for ident, k in zip(
                macro_names(p.actions, "ACTION"), range(len(p.actions)), strict=True
            ):
                lines.append(f"#define {m}_ACTION_{ident} {k} /* {c_comment(p.actions[k])} */")
        else:
            lines += ["", "/* Outputs: index in out[], name [unit], deployed transform. */"]
            for ident, j in zip(
                macro_names(p.output_names, "OUT"), range(len(p.outputs)), strict=True
            ):
                out = p.outputs[j]
                lines.append(
                    f"#define {m}_OUT_{ident} {j} /* {c_comment(out.name)} "
                    f"[{c_comment(out.unit)}] {_transform_note(out.transform)} */"
                )
        what = "the action index" if p.is_discrete else "the deployed outputs"
        result = "int action[]" if p.is_discrete else f"{t} out[]"
        width = "" if p.is_discrete else f" {m}_N_OUT"
        lines += [
            "",
            *self.status_note(),
            "",
            f"/* Writes {what}; returns the status. */",
            f"int {pre}_eval({self.in_type}, {self.out_param});",
            "",
            f"/* {pre}_eval for rows inputs stored one after the other ({m}_N_IN values",
            f"   each), writing{width} result(s) per row; status[r] gets row r's status unless",
            "   status is NULL. Returns how many rows had status 1. */",
            f"size_t {pre}_eval_batch(size_t rows, {self.in_type}, {result}, "
            "unsigned char status[]);",
        ]
        if p.is_discrete:
            lines += [
                "",
                f"/* The class probabilities of the leaf reached ({m}_N_ACTIONS "
                "values; the action is",
                "   their argmax, lowest index on ties); returns the status. */",
                f"int {pre}_proba({self.in_type}, {t} proba[]);",
            ]
        lines += [
            "",
            "/* The IR node id of the leaf the input reaches. */",
            f"int {pre}_leaf({self.in_type});",
        ]
        if p.is_discrete:
            lines += [
                "",
                "/* The name of an action as a UTF-8 string; NULL (0) when out of range. */",
                f"const char *{pre}_action_name(int action);",
            ]
        lines += ["", "#ifdef __cplusplus", "}", "#endif", "", f"#endif /* {guard} */", ""]
        return "\n".join(lines)

    # ---------------------------------------------------------------- source
    def source(self) -> str:
        pre = self.prefix
        parts = [
            self.banner(f"{pre}.c"),
            "#include <float.h>",
            "#include <math.h>",
            "#include <stdint.h>",
            f'#include "{pre}.h"',
            "",
            _NO_CONTRACT,
        ]
        if self.real.is_float:
            parts += [
                "#if FLT_MANT_DIG != 24 || FLT_RADIX != 2",
                f'#error "{pre}.c needs IEEE 754 binary32 floats: FLT_MANT_DIG == 24"',
                "#endif",
                "",
            ]
        else:
            parts += [
                "/* Bit-exact results need IEEE 754 binary64 doubles, and double "
                "arithmetic without",
                "   excess precision. */",
                "#if DBL_MANT_DIG != 53 || FLT_RADIX != 2",
                f'#error "{pre}.c needs IEEE 754 binary64 doubles: DBL_MANT_DIG == 53"',
                "#endif",
                f"typedef char {pre}_needs_plain_double"
                "[sizeof(double_t) == sizeof(double) ? 1 : -1];",
                "",
            ]
        if len(self.p.nodes) - 1 > 32767:
            parts += [
                "#include <limits.h>",
                f"#if INT_MAX < {len(self.p.nodes) - 1}",
                f'#error "{pre}_leaf returns node ids up to {len(self.p.nodes) - 1} in an int"',
                "#endif",
                "",
            ]
        m = self.macro
        parts += [
            "#if defined(__GNUC__)",
            f"#define {m}_INLINE static inline __attribute__((always_inline))",
            "#else",
            f"#define {m}_INLINE static inline",
            "#endif",
            "",
        ]
        if self.mode == "nested":
            parts += [
                "/* GCC's global common subexpression elimination takes most of the compile time",
                "   of big trees (39 of 59 s at 34k nodes) and finds nothing to share in them. */",
                "#if defined(__GNUC__) && !defined(__clang__)",
                '#pragma GCC optimize ("no-gcse")',
                "#endif",
                "",
            ]
        if self.hint:
            parts += [
                "/* The smaller side of a split: the larger one, which usually holds more of the",
                "   inputs, stays on the straight path. */",
                "#if defined(__GNUC__)",
                f"#define {m}_SMALLER(c) __builtin_expect(!!(c), 0)",
                "#else",
                f"#define {m}_SMALLER(c) (c)",
                "#endif",
                "",
            ]
        parts.append(self.status_function())
        parts.append(self.node_table())
        if self.p.is_discrete:
            parts.append(self.discrete_tables())
        elif self.mode == "table":
            parts.append(self.value_tables())
        parts.append(self.route())
        parts.append(self.table_walk() if self.mode == "table" else self.nested_walk())
        parts.append(self.entry_points())
        if self.p.is_discrete:
            parts.append(self.action_names())
        return "\n".join(parts)

    def status_function(self) -> str:
        """The domain check over the inputs the tree reads, without branches. A bounded
        input is compared with its ends (NaN fails every comparison); an unbounded one
        needs only to be finite: ``x - x`` is 0 for finite x and NaN for an infinity or a
        NaN, so the differences add up to 0 exactly when all are finite (two sums, half
        the chain of additions each)."""
        r = self.real
        tests, finite = [], []
        if self.domain_check:
            for i in features_read(self.p):
                inp = self.p.inputs[i]
                if inp.low is None and inp.high is None:
                    finite.append(i)
                else:
                    lo, hi = r.bounds(inp.low, inp.high)
                    tests.append(f"(in[{i}] >= {lo}) & (in[{i}] <= {hi})")
        lines = [
            *self.status_note(),
            f"{self.macro}_INLINE int {self.prefix}_status({self.in_type})",
            "{",
        ]
        sums = [" + ".join(f"(in[{i}] - in[{i}])" for i in finite[k::2]) for k in (0, 1)]
        for name, terms in zip("ab", sums, strict=True):
            if terms:
                lines.append(f"    const {r.name} {name} = {terms};")
        if len(finite) > 1:
            tests.append(f"(a + b == 0.0{r.suffix})")
        elif finite:
            tests.append(f"(a == 0.0{r.suffix})")
        if not tests:
            lines += ["    (void)in;", "    return 0;"]
        else:
            body = " &\n             ".join(tests)
            lines.append(f"    return !({body});")
        return "\n".join([*lines, "}", ""])

    def leaf_values(self, i: int, indent: str) -> list[str]:
        """Code computing the deployed outputs y0.. at leaf ``i`` (continuous)."""
        lines = []
        for j, (bias, terms) in enumerate(leaf_terms(self.p, i)):
            t = self.real.name
            if not terms:
                value = self.real.lit(deployed(self.p, j, bias))
                lines.append(f"{indent}const {t} y{j} = {value};")
                continue
            expr = " + ".join(
                [self.real.lit(bias)] + [f"{self.real.lit(c)} * in[{f}]" for f, c in terms]
            )
            lines.append(f"{indent}const {t} u{j} = {expr};")
            lines.append(
                f"{indent}const {t} y{j} = {self.transform(self.p.outputs[j].transform, f'u{j}')};"
            )
        return lines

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
        span = (
            r.lit(nearest_float32(t.high) - nearest_float32(t.low))
            if r.is_float
            else c_double(t.high - t.low)
        )
        return f"{lo} + (0.5{r.suffix} * ({r.tanh}({u}) + 1.0{r.suffix})) * {span}"

    def walk_signature(self) -> str:
        # the walk has one caller, eval, into which it is inlined: a call costs as much as
        # a few levels of the tree
        head = f"{self.macro}_INLINE"
        if self.p.is_discrete:
            return f"{head} size_t {self.prefix}_walk({self.in_type})"
        return f"{head} void {self.prefix}_walk({self.in_type}, {self.real.name} out[])"

    def nested_walk(self) -> str:
        """The tree as nested if/else code: continuous leaves write their outputs and
        return; discrete leaves return their leaf number (an index into the tables)."""
        p = self.p
        if p.is_discrete:
            what = "the leaf number of the leaf reached (an index into the tables above)"
        else:
            what = "writes the deployed outputs of the leaf reached"
        lines = [
            f"/* The tree, nesting only the smaller side of each split: {what}. */",
            self.walk_signature(),
            "{",
        ]
        if not any(isinstance(n, Split) for n in p.nodes):
            lines.append("    (void)in;")
        size = subtree_sizes(p) if self.hint else []
        for event, i, level, side in flat_preorder(p):
            pad = "    " * (level + 1)
            node = p.nodes[i]
            if event == "if":
                assert isinstance(node, Split)
                op, lit = self.real.split(node, table=False)
                cond = f"in[{node.feature}] {op} {lit}"
                if not side:  # the false side: NaN goes there, as !(NaN op t) holds
                    cond = f"!({cond})"
                inner, outer = (node.true, node.false) if side else (node.false, node.true)
                if self.hint and size[inner] < size[outer]:
                    cond = f"{self.macro}_SMALLER({cond})"
                lines.append(f"{pad}if ({cond}) {{ /* {c_comment(node_note(p, i))} */")
            elif event == "end":
                lines.append(f"{pad}}}")
            else:
                lines.append(f"{pad}/* {c_comment(node_note(p, i))} */")
                if p.is_discrete:
                    lines.append(f"{pad}return {self.leaf_number[i]};")
                    continue
                lines += self.leaf_values(i, pad)
                lines += [f"{pad}out[{j}] = y{j};" for j in range(len(p.outputs))]
                lines.append(f"{pad}return;")
        return "\n".join([*lines, "}", ""])

    def discrete_tables(self) -> str:
        p, r = self.p, self.real
        assert p.actions is not None
        k = len(p.actions)
        leaves = [p.nodes[i] for i in self.leaves]
        cats = [leaf for leaf in leaves if isinstance(leaf, CategoricalLeaf)]
        assert len(cats) == len(leaves)  # a discrete policy has only categorical leaves
        probs = [r.lit(v) for leaf in cats for v in leaf.probs]
        actions = [str(argmax(leaf.probs)) for leaf in cats]
        return "\n".join(
            [
                "/* Per leaf number: the deployed action (argmax, lowest index on ties) and the",
                f"   class probabilities ({k} per leaf). */",
                _array(f"static const {_uint(k - 1)} k_action[{len(actions)}]", actions),
                _array(f"static const {r.name} k_proba[{len(probs)}]", probs),
                "",
            ]
        )

    def entry_points(self) -> str:
        pre, p, t, m = self.prefix, self.p, self.real.name, self.macro
        leaf = [
            f"int {pre}_leaf({self.in_type})",
            "{",
            f"    return (int)k_leaf_id[{pre}_route(in)];",
            "}",
            "",
        ]
        if p.is_discrete:
            walk = f"{pre}_walk" if self.mode == "nested" else f"{pre}_route"
            lines = [
                f"int {pre}_eval({self.in_type}, int *action)",
                "{",
                f"    const size_t leaf = {walk}(in);",
                f"    const int status = {pre}_status(in);  /* before any store: in may alias */",
                "    *action = (int)k_action[leaf];",
                "    return status;",
                "}",
                "",
                f"int {pre}_proba({self.in_type}, {t} proba[])",
                "{",
                f"    const int status = {pre}_status(in);",
                f"    const {t} *p = k_proba + {m}_N_ACTIONS * {pre}_route(in);",
                "    int k;",
                f"    for (k = 0; k < {m}_N_ACTIONS; ++k)",
                "        proba[k] = p[k];",
                "    return status;",
                "}",
                "",
                *leaf,
                f"size_t {pre}_eval_batch(size_t rows, {self.in_type}, int action[], "
                "unsigned char status[])",
                "{",
                "    size_t r, bad = 0;",
                "    for (r = 0; r < rows; ++r) {",
                f"        const int s = {pre}_eval(in + r * {m}_N_IN, action + r);",
            ]
        else:
            n_out = len(p.outputs)
            lines = [
                f"int {pre}_eval({self.in_type}, {t} out[])",
                "{",
                f"    {t} y[{m}_N_OUT];",
                "    int status;",
                f"    {pre}_walk(in, y);",
                "    /* the check after the walk (measured faster), before any store to out,",
                "       which may alias in */",
                f"    status = {pre}_status(in);",
                *[f"    out[{j}] = y[{j}];" for j in range(n_out)],
                "    return status;",
                "}",
                "",
                *leaf,
                f"size_t {pre}_eval_batch(size_t rows, {self.in_type}, {t} out[], "
                "unsigned char status[])",
                "{",
                "    size_t r, bad = 0;",
                "    for (r = 0; r < rows; ++r) {",
                f"        const int s = {pre}_eval(in + r * {m}_N_IN, out + r * {m}_N_OUT);",
            ]
        lines += [
            "        if (status)",
            "            status[r] = (unsigned char)s;",
            "        bad += (size_t)s;",
            "    }",
            "    return bad;",
            "}",
            "",
        ]
        return "\n".join(lines)

    # ---------------------------------------------------------------- tables
    def node_table(self) -> str:
        """The tree as data, for the route (table mode's walk, and in nested mode the
        entry points other than eval: one copy of the nested code, eval's, to compile):
        one row per node, and each leaf number's IR node id."""
        p, r = self.p, self.real
        n = len(p.nodes)
        n_in = len(p.inputs)
        child_t = _uint(max(n - 1, len(self.leaves) - 1))
        feature_t = _uint(n_in)
        lines = []
        if any(isinstance(node, Split) for node in p.nodes):  # one leaf: no walk
            rows = []
            for i, node in enumerate(p.nodes):
                if isinstance(node, Split):
                    _, lit = r.split(node, table=True)
                    rows.append(
                        f"    {{{lit}, {node.feature}, {{{node.false}, {node.true}}}}}, "
                        f"/* {c_comment(node_note(p, i))} */"
                    )
                else:
                    k = self.leaf_number[i]
                    rows.append(
                        f"    {{0, {n_in}, {{{k}, {k}}}}}, /* {c_comment(node_note(p, i))} */"
                    )
            lines += [
                "/* One row per IR node: threshold, feature, children {false, true}. A split sends",
                "   x to child[in[feature] <= threshold]; a leaf has feature N_IN and holds its",
                "   leaf number in child. */",
                f"struct {self.prefix}_node {{ {r.name} threshold; {feature_t} feature; "
                f"{child_t} child[2]; }};",
                f"static const struct {self.prefix}_node k_nodes[{n}] = {{",
                *rows,
                "};",
                "",
            ]
        lines += [
            "/* Per leaf number: its IR node id. */",
            _array(
                f"static const {_uint(n - 1)} k_leaf_id[{len(self.leaves)}]",
                [str(i) for i in self.leaves],
            ),
            "",
        ]
        return "\n".join(lines)

    def value_tables(self) -> str:
        """Table mode's leaf values (continuous)."""
        p, r = self.p, self.real
        n_in = len(p.inputs)
        m = len(p.outputs)
        bias, start, feature, coef = [], [0], [], []
        for i in self.leaves:
            for j, (b, terms) in enumerate(leaf_terms(p, i)):
                bias.append(r.lit(b if terms else deployed(p, j, b)))
                feature += [str(f) for f, _ in terms]
                coef += [r.lit(c) for _, c in terms]
                start.append(len(feature))
        lines = [
            f"/* Leaf values: output j of leaf l is k_bias[s] (s = l*{m} + j) plus the terms",
            "   k_coef[k] * in[k_feature[k]] for k from k_start[s] to k_start[s + 1] - 1,",
            "   added in this order, then transformed; without terms k_bias holds the deployed",
            "   output itself. */",
            _array(f"static const {r.name} k_bias[{len(bias)}]", bias),
            _array(
                f"static const {_uint(len(feature))} k_start[{len(start)}]", [str(s) for s in start]
            ),
            _array(
                f"static const {_uint(max(0, n_in - 1))} k_feature[{max(1, len(feature))}]",
                feature or ["0"],
            ),
            _array(f"static const {r.name} k_coef[{max(1, len(coef))}]", coef or ["0"]),
            "",
        ]
        return "\n".join(lines)

    def route(self) -> str:
        """The leaf number the input reaches, by the node table."""
        m = self.macro
        lines = [
            "/* The leaf number of the leaf the input reaches. */",
            f"{m}_INLINE size_t {self.prefix}_route({self.in_type})",
            "{",
        ]
        if any(isinstance(node, Split) for node in self.p.nodes):
            lines += [
                "    size_t n = 0;",
                f"    while (k_nodes[n].feature < {m}_N_IN)",
                "        n = k_nodes[n].child[in[k_nodes[n].feature] <= k_nodes[n].threshold];",
                "    return k_nodes[n].child[0];",
            ]
        else:
            lines += ["    (void)in;", "    return 0;"]
        return "\n".join([*lines, "}", ""])

    def table_walk(self) -> str:
        """Table mode's walk (continuous): the route, then the leaf's values."""
        pre, r, p = self.prefix, self.real, self.p
        if p.is_discrete:
            return ""
        n_out = len(p.outputs)
        body = [
            "/* Writes the deployed outputs of the leaf the input reaches. */",
            f"{self.walk_signature()}",
            "{",
            f"    const size_t leaf = {pre}_route(in);",
            f"    {r.name} u[{n_out}];",
            "    int j;",
            f"    for (j = 0; j < {n_out}; ++j) {{",
            f"        const size_t s = leaf * {n_out} + (size_t)j;",
            f"        {r.name} v = k_bias[s];",
            "        size_t k;",
            "        for (k = k_start[s]; k < (size_t)k_start[s + 1]; ++k)",
            "            v += k_coef[k] * in[k_feature[k]];",
            "        u[j] = v;",
            "    }",
            *[
                f"    out[{j}] = u[{j}];"
                if o.transform.kind == "identity"
                else f"    out[{j}] = k_start[leaf * {n_out} + {j}] == "
                f"k_start[leaf * {n_out} + {j + 1}]"
                f" ? u[{j}] : {self.transform(o.transform, f'u[{j}]')};"
                for j, o in enumerate(p.outputs)
            ],
            "}",
            "",
        ]
        return "\n".join(body)

    def action_names(self) -> str:
        assert self.p.actions is not None
        names = [f"    {c_string(a)}, /* {c_comment(a)} */" for a in self.p.actions]
        k = len(self.p.actions)
        return "\n".join(
            [
                f"static const char *const k_action_names[{k}] = {{",
                *names,
                "};",
                "",
                f"const char *{self.prefix}_action_name(int action)",
                "{",
                f"    return action >= 0 && action < {k} ? k_action_names[action] : 0;",
                "}",
                "",
            ]
        )


def _array(decl: str, values: list[str], per_line: int = 6) -> str:
    rows = [", ".join(values[i : i + per_line]) for i in range(0, len(values), per_line)]
    return f"{decl} = {{\n    " + ",\n    ".join(rows) + "\n};"


def _transform_note(t: Transform) -> str:
    if t.kind == "identity":
        return "identity"
    return f"{t.kind} [{t.low!r}, {t.high!r}]"
