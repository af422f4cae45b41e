"""Partial evaluation: fix some inputs (e.g. a PNT person embedding) and fold them away."""

from __future__ import annotations

import math
from collections.abc import Mapping

from ..display import name_text, number
from .errors import IRError
from .model import LinearLeaf, LinearOutput, Node, Policy, Split, Term, thaw
from .provenance import derived_description
from .rebuild import rebuild


def _fold(out: LinearOutput, fixed: dict[int, float], new_index: dict[int, int]) -> LinearOutput:
    """Fixed terms folded into the bias.

    Fixed terms before the first free term are added in float64 in their order, exactly as
    the evaluator adds them, so a leaf whose fixed terms all lead computes bit-identical
    values. Fixed terms after a free term are summed exactly and rounded once into the bias
    (the only place where specializing reassociates a float64 sum).
    """
    bias = out.bias
    k = 0
    while k < len(out.terms) and out.terms[k].feature in fixed:
        bias = bias + out.terms[k].coef * fixed[out.terms[k].feature]
        k += 1
    later = [t for t in out.terms[k:] if t.feature in fixed]
    if later:
        from fractions import Fraction  # here: importing icct.ir (every command) need not

        bias = float(
            Fraction(bias) + sum(Fraction(t.coef) * Fraction(fixed[t.feature]) for t in later)
        )
    if not math.isfinite(bias):
        raise IRError("folding the fixed inputs overflows a linear leaf's bias")
    terms = tuple(
        Term(new_index[t.feature], t.coef) for t in out.terms[k:] if t.feature not in fixed
    )
    return LinearOutput(bias, terms)


def specialize(policy: Policy, fixed: Mapping[str, float]) -> Policy:
    """The policy with the named inputs fixed to finite values inside their domain.

    Splits on fixed inputs are decided (float64 comparison, as the evaluator does) and
    vanish; fixed linear terms fold into the biases (see ``_fold``: bit-identical unless a
    fixed term follows a free one, then float64 reassociation only); the fixed inputs leave
    the input list. Routing is identical: every remaining input reaches the specialized
    copy of the leaf the full input reaches. The fixed values are recorded in
    ``metadata["specialized"]``, and the description says so (``icct.ir.provenance``).
    """
    values: dict[int, float] = {}
    for name, value in fixed.items():
        i = policy.input_index(name)
        try:
            v = float(value)
        except (TypeError, ValueError, OverflowError):
            raise IRError(f"fixed value of {name!r} must be a number, got {value!r}") from None
        inp = policy.inputs[i]
        if not math.isfinite(v):
            raise IRError(f"fixed value of {name!r} must be finite, got {v!r}")
        if (inp.low is not None and v < inp.low) or (inp.high is not None and v > inp.high):
            raise IRError(
                f"fixed value {v!r} of {name!r} is outside its declared domain "
                f"[{inp.low}, {inp.high}]"
            )
        values[i] = v
    new_index: dict[int, int] = {}
    for i in range(len(policy.inputs)):
        if i not in values:
            new_index[i] = len(new_index)

    def follow(_: int, split: Split) -> int | None:
        if split.feature not in values:
            return None
        v, t = values[split.feature], split.threshold
        holds = v <= t if split.op == "<=" else v < t
        return split.true if holds else split.false

    def fold(_: int, leaf: Node) -> Node:
        if isinstance(leaf, LinearLeaf):
            return LinearLeaf(tuple(_fold(o, values, new_index) for o in leaf.outputs))
        return leaf

    nodes = rebuild(policy.nodes, follow, fold, new_index.__getitem__)
    metadata = thaw(policy.metadata)
    earlier = metadata.get("specialized")
    metadata["specialized"] = {
        **(earlier if isinstance(earlier, dict) else {}),
        **{policy.inputs[i].name: v for i, v in values.items()},
    }
    inputs = [inp for i, inp in enumerate(policy.inputs) if i not in values]
    result = policy.replace(nodes=nodes, inputs=inputs, metadata=metadata)
    fixed_text = ", ".join(
        f"{name_text(policy.inputs[i].name)} = {number(v)}" for i, v in values.items()
    )
    what = f"Specialized with {fixed_text}" if values else "Specialized"
    return result.replace(description=derived_description(policy, result, what))
