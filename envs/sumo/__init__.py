"""SUMO traffic scenarios (Flow's ring and figure eight) run in-process through libsumo.

Importing this package is light: libsumo is imported only when an environment starts.
The scenarios are registered by :func:`register_sumo_envs` (see ``registration.py``).
"""

from .registration import register_sumo_envs
from .vector import make_vec_env

__all__ = ["make_vec_env", "register_sumo_envs"]
