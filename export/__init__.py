"""Rendering (DOT/SVG/PNG, paragraph text) and code generation (C, Python) of IR policies.

Planned in DESIGN.md sections 6-7; nothing is implemented here yet. Never imports torch.
"""
