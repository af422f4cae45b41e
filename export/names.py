"""Names from an IR file on their way into generated code: identifiers, comments, strings.

An IR name can hold anything (quotes, ``*/``, newlines, ``#include``, backslashes, keywords,
trigraphs, any Unicode). It reaches generated code only as a sanitized identifier (letters,
digits and ``_``), as comment text that cannot end its comment or its line, or as a string
literal made only of plain characters and escapes.
"""

from __future__ import annotations

import keyword
import re
import sys
from collections.abc import Iterable

from .errors import ExportError

C_KEYWORDS = frozenset(
    (
        "auto",
        "break",
        "case",
        "char",
        "const",
        "continue",
        "default",
        "do",
        "double",
        "else",
        "enum",
        "extern",
        "float",
        "for",
        "goto",
        "if",
        "inline",
        "int",
        "long",
        "register",
        "restrict",
        "return",
        "short",
        "signed",
        "sizeof",
        "static",
        "struct",
        "switch",
        "typedef",
        "union",
        "unsigned",
        "void",
        "volatile",
        "while",
        "_Bool",
        "_Complex",
        "_Imaginary",
        "_Alignas",
        "_Alignof",
        "_Atomic",
        "_Generic",
        "_Noreturn",
        "_Static_assert",
        "_Thread_local",
        "alignas",
        "alignof",
        "bool",
        "constexpr",
        "false",
        "nullptr",
        "static_assert",
        "thread_local",
        "true",
        "typeof",
        "typeof_unqual",
    )
)

# Headers a generated file with this name would shadow (``-I DIR`` searches DIR first).
C_HEADERS = frozenset(
    (
        "assert",
        "complex",
        "ctype",
        "errno",
        "fenv",
        "float",
        "inttypes",
        "iso646",
        "limits",
        "locale",
        "math",
        "setjmp",
        "signal",
        "stdalign",
        "stdarg",
        "stdatomic",
        "stdbool",
        "stddef",
        "stdint",
        "stdio",
        "stdlib",
        "stdnoreturn",
        "string",
        "tgmath",
        "threads",
        "time",
        "uchar",
        "wchar",
        "wctype",
    )
)

_IDENTIFIER = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
MAX_PREFIX = 63


def check_prefix(prefix: str, lang: str) -> str:
    """``prefix`` if it can name the generated files and functions, else ExportError.

    A prefix is an ASCII identifier that starts with a letter (a leading ``_`` is reserved
    in C), at most 63 characters, not a C or Python keyword, not the name of a C standard
    header (for C) or of a Python standard module (for Python) it would shadow.
    """
    if not isinstance(prefix, str) or not _IDENTIFIER.match(prefix):
        raise ExportError(
            f"prefix {prefix!r} is not a plain identifier: use ASCII letters, "
            "digits and '_', starting with a letter (e.g. 'pendulum_ctrl')"
        )
    if len(prefix) > MAX_PREFIX:
        raise ExportError(f"prefix {prefix!r} is longer than {MAX_PREFIX} characters")
    if prefix in C_KEYWORDS or keyword.iskeyword(prefix) or keyword.issoftkeyword(prefix):
        raise ExportError(
            f"prefix {prefix!r} is a reserved word in C or Python; "
            f"choose another, e.g. '{prefix}_policy'"
        )
    if lang == "c" and prefix in C_HEADERS:
        raise ExportError(
            f"prefix {prefix!r} would make {prefix}.h, which shadows the C "
            f"standard header <{prefix}.h>; choose another"
        )
    if lang == "python" and prefix in sys.stdlib_module_names:
        raise ExportError(
            f"prefix {prefix!r} would make {prefix}.py, which shadows the "
            f"Python standard module {prefix!r}; choose another"
        )
    return prefix


def macro_names(names: Iterable[str], fallback: str) -> list[str]:
    """One distinct upper-case identifier part per name (``pole angle`` -> ``POLE_ANGLE``).

    Only ASCII letters and digits survive; an empty result becomes ``fallback`` and the
    position; a clash gets the position appended.
    """
    result: list[str] = []
    taken: set[str] = set()
    for i, name in enumerate(names):
        base = re.sub(r"[^A-Z0-9]+", "_", name.upper()).strip("_") or f"{fallback}{i}"
        if base[0].isdigit():
            base = f"{fallback}_{base}"
        candidate = base
        while candidate in taken:
            candidate = f"{base}_{i}" if candidate == base else f"{candidate}_"
        taken.add(candidate)
        result.append(candidate)
    return result


def visible(text: str) -> str:
    """``text`` in printable ASCII: a backslash doubled, any other character outside
    printable ASCII written as ``\\xNN``, ``\\uNNNN`` or ``\\UNNNNNNNN``. Never holds a
    line break."""
    out = []
    for ch in text:
        code = ord(ch)
        if ch == "\\":
            out.append("\\\\")
        elif 0x20 <= code < 0x7F:
            out.append(ch)
        elif code < 0x100:
            out.append(f"\\x{code:02x}")
        elif code < 0x10000:
            out.append(f"\\u{code:04x}")
        else:
            out.append(f"\\U{code:08x}")
    return "".join(out)


def c_comment(text: str) -> str:
    """Text that is safe between ``/*`` and ``*/``: :func:`visible`, and ``*`` next to ``/``
    and ``?`` next to ``?`` (trigraphs) written as ``\\x2a`` and ``\\x3f``."""
    s = visible(text)
    out = []
    for i, ch in enumerate(s):
        prev = s[i - 1] if i else ""
        nxt = s[i + 1] if i + 1 < len(s) else ""
        if ch == "*" and "/" in (prev, nxt):
            out.append("\\x2a")
        elif ch == "?" and "?" in (prev, nxt):
            out.append("\\x3f")
        else:
            out.append(ch)
    return "".join(out)


def py_comment(text: str) -> str:
    """Text that is safe after ``#`` (one line, printable ASCII)."""
    return visible(text)


_C_PLAIN = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789 _-.,:;=+")


def c_string(text: str) -> str:
    """A C string literal holding the UTF-8 bytes of ``text``; every byte outside a small
    plain set (letters, digits, space, ``_-.,:;=+``) as a three-digit octal escape."""
    parts = []
    for byte in text.encode("utf-8", "surrogatepass"):
        ch = chr(byte)
        parts.append(ch if ch in _C_PLAIN else f"\\{byte:03o}")
    return '"' + "".join(parts) + '"'


def py_string(text: str) -> str:
    """A Python string literal for ``text`` made of printable ASCII only."""
    return '"' + visible(text).replace('"', '\\"') + '"'
