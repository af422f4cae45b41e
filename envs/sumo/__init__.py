"""SUMO traffic scenarios (Flow's ring and figure eight) run in-process through libsumo.

Importing this package is light: libsumo is imported only when an environment is built.
"""
