"""Gymnasium environments with feature schemas (DESIGN.md section 9); not implemented yet."""
