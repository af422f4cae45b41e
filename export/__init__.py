"""Rendering (DOT/SVG/PNG, paragraph text, rules, Markdown) and code generation (C, Python)
of IR policies (docs/architecture.md). Imports icct.ir and graphviz, never torch.

Each name is loaded on first use, so a command that only needs ``ExportError`` (every
command, for its error handling) does not import graphviz or numpy.
"""

from typing import TYPE_CHECKING

from icct.lazy import lazy_names

from .errors import ExportError

_LAZY = {
    "generate_c": ".c_codegen",
    "generate_python": ".python_codegen",
    "render": ".dot",
    "to_dot": ".dot",
    "to_text": ".text",
}

if TYPE_CHECKING:  # what the lazy names are, for the type checker
    from .c_codegen import generate_c
    from .dot import render, to_dot
    from .python_codegen import generate_python
    from .text import to_text

lazy_names(__name__, _LAZY)

__all__ = ["ExportError", "generate_c", "generate_python", "render", "to_dot", "to_text"]
