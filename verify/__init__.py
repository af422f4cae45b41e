"""Analyses of an IR policy: exact output bounds, minimal adversarial perturbations,
property checks (leaf boxes and z3), and the jumps at leaf boundaries.

Never imports torch; cvxpy is imported only for L1/L2 robustness.
"""

from .check import PropertyResult, check
from .errors import PropertyError
from .expressions import parse
from .properties import Property, PropertySet, load_properties, loads_properties
from .ranges import ActionWitness, Extreme, OutputRange, output_range, reachable_actions
from .robustness import Perturbation, min_perturbation, min_perturbation_batch
from .switching import Jump, switching

__all__ = [
    "ActionWitness",
    "Extreme",
    "Jump",
    "OutputRange",
    "Perturbation",
    "Property",
    "PropertyError",
    "PropertyResult",
    "PropertySet",
    "check",
    "load_properties",
    "loads_properties",
    "min_perturbation",
    "min_perturbation_batch",
    "output_range",
    "parse",
    "reachable_actions",
    "switching",
]
