"""Torch learners that produce IR trees: ICCT (continuous), IDCT (discrete), the soft CDDT
baselines with post-hoc crispification, exact export to the IR and loading back.

Imports torch: never imported by ``icct``, ``icct.ir`` or ``icct.cli`` at start-up.
"""

from .argmax import diff_argmax, top_e
from .params import active_parameters, trainable_parameters
from .to_ir import from_policy, to_policy
from .tree import ICCT, IDCT, check_leaves

__all__ = [
    "ICCT",
    "IDCT",
    "active_parameters",
    "check_leaves",
    "diff_argmax",
    "from_policy",
    "to_policy",
    "top_e",
    "trainable_parameters",
]
