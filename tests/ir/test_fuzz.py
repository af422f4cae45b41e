"""Fuzzing the loader: mutated documents and texts only ever raise IRError.

Mutations are applied at two levels, to several valid base documents (the shipped examples
included): the decoded JSON document (delete keys, retype values, shift indices, reorder or
duplicate nodes, nest deeply) and the raw text (truncate, edit characters, insert NaN /
Infinity / overflowing numbers, duplicate keys, invalid UTF-8). Whenever ``loads`` accepts a
mutant, the policy must round-trip: ``loads(dumps(p)) == p`` and ``dumps`` is stable.
"""

from __future__ import annotations

import copy
import json
import random
import re
import traceback
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from icct.ir import IRError, digest, dumps, loads
from tests.ir.test_validation import continuous_base, discrete_base

Doc = Any
Source = str | bytes

EXAMPLES = sorted((Path(__file__).resolve().parents[2] / "examples").glob("*.json"))


def _minimal() -> dict[str, Any]:
    return {
        "format": "icct.tree",
        "version": 1,
        "name": "m",
        "inputs": [],
        "outputs": [{"name": "y"}],
        "nodes": [{"leaf": {"kind": "constant", "values": [0.0]}}],
    }


BASES: list[dict[str, Any]] = [
    *(json.loads(p.read_text(encoding="utf-8")) for p in EXAMPLES),
    continuous_base(),
    discrete_base(),
    _minimal(),
]

INDEX_KEYS = ("feature", "true", "false")
NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:[eE][+-]?\d+)?")
KEY = re.compile(r'"((?:[^"\\]|\\.)*)"\s*:')
SCALAR = re.compile(r':\s*(-?\d[-+.\deE]*|"(?:[^"\\]|\\.)*"|true|false|null)')
NAME_VALUE = re.compile(r'"name":\s*"')
BAD_TOKENS = [
    "NaN",
    "Infinity",
    "-Infinity",
    "1e999",
    "-1e999",
    "1e400",
    "9" * 400,
    str(2**53 + 1),
    "1" + "0" * 309,
    str(2**1024),
    "-0",
    "-0.0",
    "5e-324",
    "1e-400",
    "0.1e1",
    "1E2",
    "true",
    "null",
    '""',
    "[]",
    "{}",
]
BAD_UTF8 = [
    b"\xff",
    b"\xfe",
    b"\xc3",
    b"\x80",
    b"\xed\xa0\x80",
    b"\xc0\xaf",
    b"\xf8\x88\x80\x80\x80",
    b"\xf4\x90\x80\x80",
]
ESCAPES = ["\\ud800", "\\udfff", "\\ud83d", "\\u0000", "\\n", '\\"', "*/", "\\\\", "\u00e9"]
CHARS = '{}[]:,"\\ 0123456789.-+eEtrufalsn\n\t\u00e9'


# --- random JSON values --------------------------------------------------------------


def _random_value(rnd: random.Random, avoid: type | None = None) -> Any:
    """A random JSON value, preferably not of type ``avoid``."""
    makers: list[Callable[[], Any]] = [
        lambda: None,
        lambda: rnd.choice([True, False]),
        lambda: rnd.randint(-3, 10),
        lambda: rnd.choice(
            [2**53 + 1, -(2**53 + 1), 2**63, 10**30, 10**308, 2**1024, 10**399, -(10**309)]
        ),
        lambda: rnd.choice(
            [0.5, -1.25, 1e308, -1.7976931348623157e308, 5e-324, 1e-300, rnd.uniform(-1e6, 1e6)]
        ),
        lambda: -0.0,
        lambda: rnd.choice(
            [
                "",
                " ",
                "x",
                "<=",
                "<",
                "identity",
                "constant",
                "categorical",
                "icct.tree",
                "\u00e9\u03b8",
                "\n",
                "*/",
            ]
        ),
        lambda: rnd.choice([[], [0], [None], [1.0, 0.0], [[]], ["a", "a"]]),
        lambda: rnd.choice([{}, {"kind": "constant"}, {"a": 1}, {"leaf": {}}, {"name": "z"}]),
    ]
    for _ in range(8):
        value = rnd.choice(makers)()
        if avoid is None or type(value) is not avoid:
            return value
    return value


# --- document level ------------------------------------------------------------------


def _paths(value: Any) -> list[tuple[Any, ...]]:
    """Every location inside ``value`` (excluding the root), found without recursion."""
    out: list[tuple[Any, ...]] = []
    stack: list[tuple[tuple[Any, ...], Any]] = [((), value)]
    while stack:
        prefix, v = stack.pop()
        items: Any = (
            v.items() if isinstance(v, dict) else (enumerate(v) if isinstance(v, list) else ())
        )
        for key, item in items:
            out.append((*prefix, key))
            stack.append(((*prefix, key), item))
    return out


def _get(doc: Any, path: tuple[Any, ...]) -> Any:
    for key in path:
        doc = doc[key]
    return doc


def _delete(doc: Doc, rnd: random.Random) -> Doc:
    paths = _paths(doc)
    if not paths:
        return doc
    path = rnd.choice(paths)
    del _get(doc, path[:-1])[path[-1]]
    return doc


def _retype(doc: Doc, rnd: random.Random) -> Doc:
    paths = _paths(doc)
    if not paths or rnd.random() < 0.03:
        return _random_value(rnd, type(doc))
    path = rnd.choice(paths)
    parent = _get(doc, path[:-1])
    parent[path[-1]] = _random_value(rnd, type(parent[path[-1]]))
    return doc


def _add_key(doc: Doc, rnd: random.Random) -> Doc:
    dicts = [p for p in _paths(doc) if isinstance(_get(doc, p), dict)]
    target = _get(doc, rnd.choice(dicts)) if dicts and rnd.random() < 0.8 else doc
    if isinstance(target, dict):
        key = rnd.choice(
            [
                "extra",
                "low",
                "high",
                "kind",
                "leaf",
                "split",
                "true",
                "terms",
                "probs",
                "values",
                "actions",
                "metadata",
                "role",
                "",
            ]
        )
        target[key] = _random_value(rnd)
    return doc


def _shift_index(doc: Doc, rnd: random.Random) -> Doc:
    paths = [p for p in _paths(doc) if p[-1] in INDEX_KEYS and type(_get(doc, p)) is int]
    if not paths:
        return _retype(doc, rnd)
    path = rnd.choice(paths)
    v = _get(doc, path)
    _get(doc, path[:-1])[path[-1]] = rnd.choice(
        [v - 1, v + 1, v - 2, v + 2, -1, -v, 0, 2**31, 2**63, 10**100, -(10**100)]
    )
    return doc


def _nodes(doc: Doc) -> list[Any] | None:
    nodes = doc.get("nodes") if isinstance(doc, dict) else None
    return nodes if isinstance(nodes, list) and nodes else None


def _swap_nodes(doc: Doc, rnd: random.Random) -> Doc:
    nodes = _nodes(doc)
    if nodes and len(nodes) > 1:
        i, j = rnd.sample(range(len(nodes)), 2)
        nodes[i], nodes[j] = nodes[j], nodes[i]
    return doc


def _duplicate_node(doc: Doc, rnd: random.Random) -> Doc:
    nodes = _nodes(doc)
    if nodes:
        nodes.insert(rnd.randint(0, len(nodes)), copy.deepcopy(rnd.choice(nodes)))
    return doc


def _drop_node(doc: Doc, rnd: random.Random) -> Doc:
    nodes = _nodes(doc)
    if nodes:
        nodes.pop(rnd.randrange(len(nodes)))
    return doc


def _nest(doc: Doc, rnd: random.Random) -> Doc:
    depth = rnd.choice([1, 2, 3, 10, 50, 150])  # deeper nesting: see _nest_text
    paths = _paths(doc)
    wrap_list = rnd.random() < 0.5
    if paths and rnd.random() < 0.9:
        # Mostly inside metadata, where nested values are legal.
        meta = [p for p in paths if p[0] == "metadata"]
        path = rnd.choice(meta if meta and rnd.random() < 0.6 else paths)
        parent = _get(doc, path[:-1])
        value = parent[path[-1]]
    else:
        parent, path, value = None, (), doc
    for _ in range(depth):
        value = [value] if wrap_list else {"k": value}
    if parent is None:
        return value
    parent[path[-1]] = value
    return doc


DOC_MUTATIONS: dict[str, Callable[[Doc, random.Random], Doc]] = {
    "delete": _delete,
    "retype": _retype,
    "add_key": _add_key,
    "shift_index": _shift_index,
    "swap_nodes": _swap_nodes,
    "duplicate_node": _duplicate_node,
    "drop_node": _drop_node,
    "nest": _nest,
}


# --- text level ----------------------------------------------------------------------


def _text(source: Source) -> str:
    return source if isinstance(source, str) else source.decode("utf-8", "surrogateescape")


def _is_utf8(s: str) -> bool:
    try:
        s.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def _truncate(s: Source, rnd: random.Random) -> Source:
    return s[: rnd.randrange(len(s) + 1)]


def _delete_char(s: Source, rnd: random.Random) -> Source:
    if not s:
        return s
    i = rnd.randrange(len(s))
    return s[:i] + s[i + 1 :]


def _insert_char(s: Source, rnd: random.Random) -> Source:
    t = _text(s)
    i = rnd.randrange(len(t) + 1)
    return t[:i] + rnd.choice(CHARS) + t[i:]


def _flip_char(s: Source, rnd: random.Random) -> Source:
    if not s:
        return s
    if rnd.random() < 0.5:  # flip one bit of one byte (may break UTF-8)
        b = bytearray(s.encode("utf-8", "surrogateescape") if isinstance(s, str) else s)
        i = rnd.randrange(len(b))
        b[i] ^= 1 << rnd.randrange(8)
        return bytes(b)
    t = _text(s)
    i = rnd.randrange(len(t))
    return t[:i] + rnd.choice(CHARS) + t[i + 1 :]


def _bad_number(s: Source, rnd: random.Random) -> Source:
    t = _text(s)
    token = rnd.choice(BAD_TOKENS)
    numbers = list(NUMBER.finditer(t))
    if numbers and rnd.random() < 0.8:
        m = rnd.choice(numbers)
        return t[: m.start()] + token + t[m.end() :]
    i = rnd.randrange(len(t) + 1)
    return t[:i] + token + t[i:]


def _duplicate_key(s: Source, rnd: random.Random) -> Source:
    t = _text(s)
    keys = list(KEY.finditer(t))
    if not keys:
        return t
    m = rnd.choice(keys)
    value = json.dumps(_random_value(rnd))
    # Repeat the key (with a random value) just before its first occurrence.
    return t[: m.start()] + f'"{m.group(1)}": {value}, ' + t[m.start() :]


def _bad_utf8(s: Source, rnd: random.Random) -> Source:
    b = s.encode("utf-8", "surrogateescape") if isinstance(s, str) else s
    i = rnd.randrange(len(b) + 1)
    return b[:i] + rnd.choice(BAD_UTF8) + b[i:]


def _escape_in_name(s: Source, rnd: random.Random) -> Source:
    t = _text(s)
    names = list(NAME_VALUE.finditer(t))
    if not names:
        return t
    i = rnd.choice(names).end()
    return t[:i] + rnd.choice(ESCAPES) + t[i:]


def _nest_text(s: Source, rnd: random.Random) -> Source:
    """Nest very deeply (beyond what json.dumps can write), inside metadata or around a
    scalar value."""
    t = _text(s)
    depth = rnd.choice([300, 600, 900, 1100, 3000, 50_000])
    opener, closer = ("[", "]") if rnd.random() < 0.5 else ('{"k": ', "}")
    meta = re.search(r'"metadata":\s*\{', t)
    if meta and rnd.random() < 0.6:
        deep = f'"deep": {opener * depth}0{closer * depth}'
        inner = t[meta.end() :].lstrip()
        sep = "" if inner.startswith("}") else ", "
        return t[: meta.end()] + deep + sep + t[meta.end() :]
    scalars = list(SCALAR.finditer(t))
    if not scalars:
        return t
    m = rnd.choice(scalars)
    return t[: m.start(1)] + opener * depth + m.group(1) + closer * depth + t[m.end(1) :]


TEXT_MUTATIONS: dict[str, Callable[[Source, random.Random], Source]] = {
    "truncate": _truncate,
    "delete_char": _delete_char,
    "insert_char": _insert_char,
    "flip_char": _flip_char,
    "bad_number": _bad_number,
    "duplicate_key": _duplicate_key,
    "bad_utf8": _bad_utf8,
    "escape_in_name": _escape_in_name,
    "nest_text": _nest_text,
}


# --- the property --------------------------------------------------------------------


def _serialize(doc: Doc, rnd: random.Random) -> str:
    """The document as JSON text in one of several layouts (canonical when valid)."""
    style = rnd.randrange(4)
    if style == 0:
        try:
            return dumps(loads(json.dumps(doc)))
        except Exception:  # the same text is then checked by check_source
            pass
    if style == 1:
        return json.dumps(doc, indent=2, ensure_ascii=False)
    if style == 2:
        return json.dumps(doc, separators=(",", ":"))
    return json.dumps(doc)


def check_source(source: Source) -> bool:
    """``loads`` raises only IRError; an accepted policy round-trips. True iff accepted."""
    try:
        p = loads(source)
    except IRError as err:
        assert isinstance(str(err), str)
        return False
    s = dumps(p)
    q = loads(s)
    assert q == p, "loads(dumps(p)) != p"
    assert dumps(q) == s, "dumps is not stable"
    digest(p)  # hashes the UTF-8 text that dump() writes
    return True


def _where(exc: BaseException) -> str:
    """Exception type and the innermost frame inside icct (or the test) that raised it."""
    frames = traceback.extract_tb(exc.__traceback__)
    own = [f for f in frames if "/icct/" in f.filename] or frames[-1:]
    f = own[-1]
    return f"{type(exc).__name__} at {Path(f.filename).name}:{f.lineno} in {f.name}"


def mutate(base: Doc, ops: list[str], rnd: random.Random) -> Source:
    """Apply document mutations, serialize, then apply text mutations, in ``ops`` order."""
    doc = copy.deepcopy(base)
    doc_ops = [o for o in ops if o in DOC_MUTATIONS]
    text_ops = [o for o in ops if o in TEXT_MUTATIONS]
    for op in doc_ops:
        doc = DOC_MUTATIONS[op](doc, rnd)
    source: Source = _serialize(doc, rnd)
    for op in text_ops:
        source = TEXT_MUTATIONS[op](source, rnd)
    if isinstance(source, str) and (rnd.random() < 0.2 or not _is_utf8(source)):
        source = source.encode("utf-8", "surrogateescape")
    return source


ALL_OPS = sorted(DOC_MUTATIONS) + sorted(TEXT_MUTATIONS)
N_SEEDED = 3000


def test_bases_are_valid() -> None:
    """Every base loads (the fuzz starts from valid documents)."""
    assert len(BASES) >= 5
    for base in BASES:
        assert check_source(json.dumps(base))


def test_fuzz_seeded() -> None:
    """3,000 deterministic mutations: only IRError, and accepted mutants round-trip."""
    rnd = random.Random(20240607)
    outcome: Counter[str] = Counter()
    failures: dict[str, list[str]] = {}
    for n in range(N_SEEDED):
        base = BASES[n % len(BASES)]
        ops = rnd.sample(ALL_OPS, rnd.choice([1, 1, 1, 2, 2, 3]))
        source = mutate(base, ops, rnd)
        try:
            outcome["accepted" if check_source(source) else "rejected"] += 1
        except Exception as exc:  # anything but IRError is a bug in the loader
            outcome["failed"] += 1
            key = _where(exc)
            failures.setdefault(key, []).append(
                f"case {n} ops={ops}: {str(exc)[:60]!r} on {source[:100]!r}"
            )
    report = "\n".join(f"{k} (x{len(v)}), e.g. {v[0]}" for k, v in failures.items())
    assert not failures, f"{outcome['failed']} of {N_SEEDED} mutants failed:\n{report}"
    assert outcome["accepted"] > 0 and outcome["rejected"] > 0, outcome
    assert outcome["accepted"] + outcome["rejected"] == N_SEEDED


def test_fuzz_hypothesis() -> None:
    """Hypothesis chooses the base, the mutations and their random choices."""
    outcome: Counter[str] = Counter()

    @settings(
        max_examples=200, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow]
    )
    @given(
        base=st.sampled_from(range(len(BASES))),
        ops=st.lists(st.sampled_from(ALL_OPS), min_size=1, max_size=3),
        rnd=st.randoms(use_true_random=False),
    )
    def run(base: int, ops: list[str], rnd: random.Random) -> None:
        source = mutate(BASES[base], ops, rnd)
        outcome["accepted" if check_source(source) else "rejected"] += 1

    run()
    assert outcome["accepted"] > 0 and outcome["rejected"] > 0, outcome
