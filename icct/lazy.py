"""Package attributes loaded on first use, so that a command imports only what it needs
(numpy, graphviz, z3 and cvxpy each take a noticeable part of a second to import)."""

from __future__ import annotations

import importlib
import sys
import types
from collections.abc import Mapping
from typing import Any


def lazy_names(package: str, names: Mapping[str, str]) -> None:
    """Make each ``name`` of the package ``package`` the attribute of the same name of the
    submodule ``names[name]`` (relative, e.g. ``".evaluate"``), imported on first access.

    A submodule that shares its name with the function it provides (``icct.ir.evaluate``)
    would be bound over that function when something imports it; the function is kept,
    as an eager ``from .evaluate import evaluate`` keeps it."""

    class LazyPackage(types.ModuleType):
        def __getattr__(self, name: str) -> Any:
            if name not in names:
                raise AttributeError(f"module {package!r} has no attribute {name!r}")
            value = getattr(importlib.import_module(names[name], package), name)
            super().__setattr__(name, value)
            return value

        def __setattr__(self, name: str, value: Any) -> None:
            if name in names and isinstance(value, types.ModuleType) and hasattr(value, name):
                value = getattr(value, name)
            super().__setattr__(name, value)

    sys.modules[package].__class__ = LazyPackage
