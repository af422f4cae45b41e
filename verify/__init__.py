"""Analyses of an IR policy: exact output bounds, minimal adversarial perturbations,
property checks (leaf boxes, LPs per leaf with rigorous bounds, z3), the jumps at leaf
boundaries, and the closed loop with a linear plant (polytope reachability, forward
invariants, bounded model checking, interval reachability, Lyapunov certificates).

Never imports torch. Every name is loaded on first use: the closed-loop ones need
python-control and cvxpy, which take seconds to import, the property checks z3, and a
command that only needs ``PropertyError`` (every command) should need none of them.
"""

from typing import TYPE_CHECKING

from icct.lazy import lazy_names

from .errors import PropertyError

_LAZY = {
    **dict.fromkeys(["PropertyResult", "check"], ".check"),
    "parse": ".expressions",
    **dict.fromkeys(
        ["Property", "PropertySet", "load_properties", "loads_properties"], ".properties"
    ),
    **dict.fromkeys(
        [
            "ActionWitness",
            "Extreme",
            "OutputRange",
            "output_range",
            "output_ranges",
            "reachable_actions",
        ],
        ".ranges",
    ),
    **dict.fromkeys(["Perturbation", "min_perturbation", "min_perturbation_batch"], ".robustness"),
    **dict.fromkeys(["Jump", "switching"], ".switching"),
    **dict.fromkeys(
        ["ClosedLoopResult", "bmc", "check_closed_loop", "intervals", "reach"], ".closed_loop"
    ),
    **dict.fromkeys(
        ["Certificate", "common_lyapunov", "leaf_analysis", "piecewise_lyapunov", "stability"],
        ".lyapunov",
    ),
    **dict.fromkeys(
        ["Plant", "PlantError", "from_statespace", "identify", "load_plant"], ".plants"
    ),
}

if TYPE_CHECKING:  # what the lazy names are, for the type checker
    from .check import PropertyResult, check
    from .closed_loop import ClosedLoopResult, bmc, check_closed_loop, intervals, reach
    from .expressions import parse
    from .lyapunov import Certificate, common_lyapunov, leaf_analysis, piecewise_lyapunov, stability
    from .plants import Plant, PlantError, from_statespace, identify, load_plant
    from .properties import Property, PropertySet, load_properties, loads_properties
    from .ranges import (
        ActionWitness,
        Extreme,
        OutputRange,
        output_range,
        output_ranges,
        reachable_actions,
    )
    from .robustness import Perturbation, min_perturbation, min_perturbation_batch
    from .switching import Jump, switching

lazy_names(__name__, _LAZY)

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
    "output_ranges",
    "parse",
    "piecewise_lyapunov",
    "reach",
    "reachable_actions",
    "stability",
    "switching",
]
