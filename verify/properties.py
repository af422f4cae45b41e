"""Property files: TOML, read with the standard library (README "Property files").

::

    [domain]                 # optional: narrow the declared input domain (closed)
    gap = [0.0, 100.0]       # inf / -inf for an unbounded side

    [[property]]
    name = "gentle when close"
    assume = "gap <= 5 and speed >= 0"   # optional: inputs only; default: the whole domain
    guarantee = "accel <= 1.5"
    timeout = 10                         # optional, seconds for the SMT solver (default 30)

Everything is checked against the policy on loading: unknown keys, names, actions,
non-linear or malformed expressions are rejected with the file, the property and the
column.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from icct.files import read_bytes
from icct.ir import Policy

from .errors import PropertyError
from .expressions import Formula, parse

DEFAULT_TIMEOUT = 30.0
_PROPERTY_KEYS = {"name", "assume", "guarantee", "timeout", "description"}


@dataclass(frozen=True)
class Property:
    """``assume`` (over inputs) implies ``guarantee`` (over inputs, outputs, the action)."""

    name: str
    assume: Formula
    guarantee: Formula
    assume_text: str = "true"
    guarantee_text: str = ""
    timeout: float = DEFAULT_TIMEOUT
    description: str | None = None


@dataclass(frozen=True)
class PropertySet:
    """The properties of one file and the domain they are checked on."""

    properties: tuple[Property, ...]
    domain: dict[str, tuple[float | None, float | None]]
    source: str | None = None


def load_properties(policy: Policy, path: str | Path) -> PropertySet:
    """Read and check a property file against ``policy``. PropertyError on any problem."""
    try:
        text = read_bytes(path).decode("utf-8")
    except OSError as exc:
        raise PropertyError(
            f"cannot read property file {str(path)!r}: {exc.strerror or exc}"
        ) from None
    except UnicodeDecodeError as exc:
        raise PropertyError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    return loads_properties(policy, text, source=str(path))


def loads_properties(policy: Policy, text: str, *, source: str | None = None) -> PropertySet:
    """``load_properties`` from a string."""
    where = source or "properties"
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise PropertyError(f"{where}: not valid TOML: {exc}") from None
    unknown = set(doc) - {"domain", "property"}
    if unknown:
        raise PropertyError(
            f"{where}: unknown top-level key {sorted(unknown)[0]!r} "
            "(expected [domain] and [[property]] tables)"
        )
    domain = _domain(policy, doc.get("domain", {}), where)
    raw = doc.get("property", [])
    if not isinstance(raw, list) or not all(isinstance(p, dict) for p in raw):
        raise PropertyError(f"{where}: 'property' must be an array of tables ([[property]])")
    if not raw:
        raise PropertyError(f"{where}: no [[property]] tables")
    props: list[Property] = []
    seen: set[str] = set()
    for k, entry in enumerate(raw):
        prop = _property(policy, entry, f"{where}: property {k + 1}")
        if prop.name in seen:
            raise PropertyError(f"{where}: property name {prop.name!r} is used twice")
        seen.add(prop.name)
        props.append(prop)
    return PropertySet(tuple(props), domain, source)


def _domain(policy: Policy, table: Any, where: str) -> dict[str, tuple[float | None, float | None]]:
    if not isinstance(table, dict):
        raise PropertyError(f"{where}: [domain] must be a table of name = [low, high]")
    out: dict[str, tuple[float | None, float | None]] = {}
    for name, bounds in table.items():
        if name not in policy.input_names:
            raise PropertyError(
                f"{where}: [domain] names unknown input {name!r}; inputs: "
                f"{', '.join(policy.input_names)}"
            )
        ok = (
            isinstance(bounds, list)
            and len(bounds) == 2
            and all(isinstance(b, int | float) and not isinstance(b, bool) for b in bounds)
        )
        if not ok:
            raise PropertyError(
                f"{where}: [domain] {name} must be [low, high] (numbers), got {bounds!r}"
            )
        lo, hi = (float(b) for b in bounds)
        if math.isnan(lo) or math.isnan(hi) or lo == math.inf or hi == -math.inf:
            raise PropertyError(f"{where}: [domain] {name} = {bounds!r} is not an interval")
        if lo > hi:
            raise PropertyError(f"{where}: [domain] {name}: low {lo!r} > high {hi!r}")
        out[name] = (None if lo == -math.inf else lo, None if hi == math.inf else hi)
    return out


def _property(policy: Policy, entry: dict[str, Any], where: str) -> Property:
    unknown = set(entry) - _PROPERTY_KEYS
    if unknown:
        raise PropertyError(
            f"{where}: unknown key {sorted(unknown)[0]!r} (allowed: "
            f"{', '.join(sorted(_PROPERTY_KEYS))})"
        )
    name = entry.get("name")
    if not isinstance(name, str) or not name.strip():
        raise PropertyError(f'{where}: needs a non-empty name = "..."')
    where = f"{where.rsplit(': ', 1)[0]}: property {name!r}"
    if "guarantee" not in entry:
        raise PropertyError(f'{where}: needs a guarantee = "..."')
    for key in ("assume", "guarantee", "description"):
        if key in entry and not isinstance(entry[key], str):
            raise PropertyError(f"{where}: {key} must be a string")
    assume_text = entry.get("assume", "true")
    assume = parse(policy, assume_text, where=f"{where} assume", allow={"x"})
    guarantee = parse(policy, entry["guarantee"], where=f"{where} guarantee")
    timeout = entry.get("timeout", DEFAULT_TIMEOUT)
    if (
        isinstance(timeout, bool)
        or not isinstance(timeout, int | float)
        or not 0 < timeout < math.inf
    ):
        raise PropertyError(f"{where}: timeout must be a positive number of seconds")
    return Property(
        name,
        assume,
        guarantee,
        assume_text,
        entry["guarantee"],
        float(timeout),
        entry.get("description"),
    )
