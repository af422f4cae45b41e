"""Analyses of an IR policy: exact output bounds, minimal adversarial perturbations,
property checks (leaf boxes, LPs per leaf with rigorous bounds, z3), the jumps at leaf
boundaries, and the closed loop with a linear plant (polytope reachability, forward
invariants, bounded model checking, interval reachability, Lyapunov certificates).

Never imports torch. The closed-loop names are loaded on first use: they need
python-control and cvxpy, which take seconds to import, and most commands never use them.
"""

import importlib
from typing import Any

from .check import PropertyResult, check
from .errors import PropertyError
from .expressions import parse
from .properties import Property, PropertySet, load_properties, loads_properties
from .ranges import ActionWitness, Extreme, OutputRange, output_range, reachable_actions
from .robustness import Perturbation, min_perturbation, min_perturbation_batch
from .switching import Jump, switching

_LAZY = {
    **dict.fromkeys(["ClosedLoopResult", "bmc", "check_closed_loop", "intervals", "reach"],
                    ".closed_loop"),
    **dict.fromkeys(["Certificate", "common_lyapunov", "leaf_analysis", "piecewise_lyapunov",
                     "stability"], ".lyapunov"),
    **dict.fromkeys(["Plant", "PlantError", "from_statespace", "identify", "load_plant"],
                    ".plants"),
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "ActionWitness",
    "Certificate",
    "ClosedLoopResult",
    "Extreme",
    "Jump",
    "OutputRange",
    "Perturbation",
    "Plant",
    "PlantError",
    "Property",
    "PropertyError",
    "PropertyResult",
    "PropertySet",
    "bmc",
    "check",
    "check_closed_loop",
    "common_lyapunov",
    "from_statespace",
    "identify",
    "intervals",
    "leaf_analysis",
    "load_plant",
    "load_properties",
    "loads_properties",
    "min_perturbation",
    "min_perturbation_batch",
    "output_range",
    "parse",
    "piecewise_lyapunov",
    "reach",
    "reachable_actions",
    "stability",
    "switching",
]
