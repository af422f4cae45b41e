"""icct: verification-first toolkit for interpretable tree controllers.

Kept light on purpose: importing ``icct`` or ``icct.ir`` never imports torch.
"""

__version__ = "0.1.0"
