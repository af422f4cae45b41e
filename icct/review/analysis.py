"""Every analysis a reviewer looks at, as one JSON document: verdicts, bounds, jumps.

The report and the studio both show this document, so the two never disagree. Numbers are
the doubles themselves (JSON writes them as shortest round-trip decimals; NaN and infinity
become null). Results are read field by field from the verify dataclasses, so a field the
verifier gains later (a method name, a flag) reaches the document without a change here.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import verify
from icct.ir import Policy, digest
from verify import PropertySet


def number(x: Any) -> float | None:
    """A JSON number: the double itself, or None for NaN and infinities."""
    x = float(x)
    return x if math.isfinite(x) else None


def point(policy: Policy, x: Any) -> dict[str, float | None] | None:
    """An input vector as ``{input name: value}`` (None stays None)."""
    if x is None:
        return None
    return {inp.name: number(v) for inp, v in zip(policy.inputs, x, strict=True)}


def _json_value(value: Any) -> Any:
    if isinstance(value, bool) or value is None or isinstance(value, str | int):
        return value
    if isinstance(value, float):
        return number(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _json_value(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, dict):
        return {str(k): _json_value(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_value(v) for v in value]
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return _json_value(value.tolist())
    return str(value)


def is_vacuous(result: Any) -> bool:
    """Whether a proof holds only because no input meets the assumption: the verifier's
    ``vacuous`` flag where it has one, else its note saying so."""
    flag = getattr(result, "vacuous", None)
    if flag is not None:
        return bool(flag)
    return result.status == "proved" and (result.reason or "").startswith("vacuous")


def property_json(policy: Policy, result: Any) -> dict[str, Any]:
    """One PropertyResult as JSON: every field it has, the counterexample named by input,
    the outputs by output name, and ``vacuous``."""
    doc = {f.name: _json_value(getattr(result, f.name)) for f in dataclasses.fields(result)}
    doc["counterexample"] = point(policy, result.counterexample)
    outputs = getattr(result, "outputs", None)
    if outputs is not None and not policy.is_discrete:
        doc["outputs"] = {o.name: number(v) for o, v in zip(policy.outputs, outputs, strict=True)}
    doc["vacuous"] = is_vacuous(result)
    return doc


def bounds_json(policy: Policy) -> dict[str, Any]:
    """Exact bounds over the declared domain: per output its min and max with an input
    attaining each and its leaf; for a discrete policy the actions it can take."""
    if policy.is_discrete:
        taken = {a.action: a for a in verify.reachable_actions(policy)}
        return {
            name: {
                "reachable": name in taken,
                "witness": point(policy, taken[name].witness) if name in taken else None,
                "leaf": taken[name].leaf if name in taken else None,
            }
            for name in policy.actions or ()
        }
    doc: dict[str, Any] = {}
    for r in verify.output_range(policy):
        doc[r.output] = {
            "min": number(r.min.value),
            "max": number(r.max.value),
            "argmin": point(policy, r.min.witness),
            "argmax": point(policy, r.max.witness),
            "min_leaf": r.min.leaf,
            "max_leaf": r.max.leaf,
            "min_open_end": r.min.open_end,
            "max_open_end": r.max.open_end,
            "method": r.method,
        }
    return doc


def switching_json(policy: Policy) -> list[dict[str, Any]]:
    """Every jump between neighbouring leaves, largest first (none for discrete policies)."""
    if policy.is_discrete:
        return []
    return [
        {**_json_value(j), "witness": point(policy, j.witness)} for j in verify.switching(policy)
    ]


def analyse(
    policy: Policy, properties: PropertySet | None, *, method: str = "auto"
) -> dict[str, Any]:
    """The analysis document of ``policy``: its sha256, every property's result (when a
    property set is given), the exact bounds and the switching jumps, with timings."""
    start = time.perf_counter()
    results = () if properties is None else verify.check(policy, properties, method=method)  # type: ignore[arg-type]  # check rejects an unknown str
    checked = time.perf_counter()
    bounds = bounds_json(policy)
    jumps = switching_json(policy)
    done = time.perf_counter()
    return {
        "sha256": digest(policy),
        "properties": [property_json(policy, r) for r in results],
        "bounds": bounds,
        "switching": jumps,
        "seconds": {
            "properties": checked - start,
            "bounds_and_switching": done - checked,
            "total": done - start,
        },
    }


def verdict_counts(doc: dict[str, Any]) -> dict[str, int]:
    """How many properties are proved, violated, unknown (and how many proofs are vacuous)."""
    counts = {"proved": 0, "violated": 0, "unknown": 0, "vacuous": 0}
    for p in doc["properties"]:
        counts[p["status"]] = counts.get(p["status"], 0) + 1
        counts["vacuous"] += bool(p.get("vacuous"))
    return counts


def compare(before: dict[str, Any], after: dict[str, Any]) -> dict[str, Any]:
    """What changed from one analysis document to another: verdicts (by property name)
    and bounds (by output or action)."""
    old = {p["name"]: p for p in before["properties"]}
    verdicts = []
    for p in after["properties"]:
        was = old.get(p["name"])
        was_status = None if was is None else was["status"]
        if was_status != p["status"] or (
            was is not None and was.get("vacuous") != p.get("vacuous")
        ):
            verdicts.append({"name": p["name"], "before": was_status, "after": p["status"]})
    bounds = []
    for name, now in after["bounds"].items():
        prev = before["bounds"].get(name)
        keys = ("reachable",) if "reachable" in now else ("min", "max")
        for key in keys:
            b = None if prev is None else prev.get(key)
            if b != now.get(key):
                bounds.append({"name": name, "what": key, "before": b, "after": now.get(key)})
    return {"verdicts": verdicts, "bounds": bounds}
