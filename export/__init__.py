"""Rendering (DOT/SVG/PNG, paragraph text, rules, Markdown) and code generation (C, Python)
of IR policies (DESIGN.md sections 6-7). Imports icct.ir and graphviz, never torch."""

from .c_codegen import generate_c
from .errors import ExportError
from .python_codegen import generate_python

__all__ = ["ExportError", "generate_c", "generate_python"]
