"""Rendering (DOT/SVG/PNG, paragraph text, rules, Markdown) and code generation (C, Python)
of IR policies (docs/architecture.md). Imports icct.ir and graphviz, never torch."""

from .c_codegen import generate_c
from .dot import render, to_dot
from .errors import ExportError
from .python_codegen import generate_python
from .text import to_text

__all__ = ["ExportError", "generate_c", "generate_python", "render", "to_dot", "to_text"]
