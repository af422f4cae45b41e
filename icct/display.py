"""Text from input files on its way to a person: what cannot be seen is shown as an escape.

A policy, property or plant file may hold any character in a name, unit or description:
terminal escapes (``ESC [1A`` moves the cursor up, ``ESC [2K`` erases the line), carriage
returns, line separators, bidirectional overrides. Shown raw, they can make one line look
like another (a VIOLATED line redrawn as PROVED). Every character that Python does not call
printable (``str.isprintable``: controls, format characters, separators other than the
space, surrogates, unassigned code points) is written as its JSON escape (``\\u001b``,
``\\n``), so the text stays a visible run of characters and, inside a JSON string, reads
back as the same string. The renderers (``export``) and every line the ``icct`` command
prints use these functions.
"""

from __future__ import annotations

import json
import re

# Words of the paragraph form's grammar (export.text): a name spelled like one is quoted.
_WORDS = frozenset({"If", "if", "and", "then", "In", "every", "case"})


def _escape(ch: str) -> str:
    return json.dumps(ch)[1:-1]


def _escaped(text: str) -> str:
    if text.isprintable():
        return text
    return "".join(ch if ch.isprintable() else _escape(ch) for ch in text)


def printable(text: str, keep: str = "") -> str:
    """``text`` with every non-printable character except those in ``keep`` (e.g. ``"\\n"``
    for a multi-line text) written as its JSON escape."""
    if text.isprintable():
        return text
    if not keep:
        return _escaped(text)
    parts = re.split(f"([{re.escape(keep)}])", text)
    return "".join(p if len(p) == 1 and p in keep else _escaped(p) for p in parts)


def json_string(text: str) -> str:
    """A JSON string literal for ``text`` that ``json.loads`` reads back exactly; printable
    characters as themselves, the others as escapes."""
    return printable(json.dumps(text, ensure_ascii=False))


def name_text(name: str) -> str:
    """A name (of an input, output, action, policy) as people read it: bare if it is a
    plain identifier, else a JSON string (so spaces, quotes and escapes are unambiguous)."""
    if name.isidentifier() and name not in _WORDS:
        return name
    return json_string(name)


def unit_text(unit: str) -> str:
    """A unit after a number: bare if it is one plain token, else a JSON string."""
    if (
        unit
        and all(ch.isprintable() and not ch.isspace() for ch in unit)
        and not any(ch in unit for ch in ',;"\\')
        and not unit.endswith(".")
    ):
        return unit
    return json_string(unit)


def free_text(text: str) -> str:
    """Free text (a description, a property name) on one line: runs of white space as one
    space, other non-printable characters as escapes."""
    return printable(" ".join(text.split()))


def number(x: float) -> str:
    """The shortest text that reads back (``float(text)``) as the same double: ``repr``
    without a trailing ``.0`` or exponent zeros (``15``, ``15.000000000000002``, ``1e-5``,
    ``-0``, ``inf``, ``nan``)."""
    text = repr(float(x))
    mantissa, e, exponent = text.partition("e")
    if mantissa.endswith(".0"):
        mantissa = mantissa[:-2]
    if not e:
        return mantissa
    sign = "-" if exponent.startswith("-") else ""
    return f"{mantissa}e{sign}{exponent.lstrip('+-').lstrip('0')}"
