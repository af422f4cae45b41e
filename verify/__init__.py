"""Analyses of an IR policy (output ranges, minimal perturbations, property checks).

Planned in DESIGN.md sections 4-5; nothing is implemented here yet. Never imports torch.
"""
