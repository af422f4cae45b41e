"""Hand-written expert controllers for the distillation benchmark (``module:function``
experts of ``icct distill``: ``bench.experts:lunar_lander`` from the repository root).

- ``lunar_lander``: Gymnasium's own heuristic for LunarLanderContinuous (its
  ``lunar_lander.heuristic``, continuous branch): a piecewise-linear controller of the
  angle and hover targets, clipped to [-1, 1].
- ``lane_keeping``: a proportional controller of icct/LaneKeeping-v0's lateral and heading
  errors to the lane centre, clipped to [-1, 1]: ``-1.0·(y − y_lane) − 4.0·(ψ − ψ_lane)
  + 0.2·ẏ``, the best of a coarse grid of gains on reset seeds 0-1 (return 197.5 of 200 per
  episode; 497 of 500 on icct/LaneKeeping500-v0).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from gymnasium.envs.box2d.lunar_lander import heuristic

_CONTINUOUS = SimpleNamespace(unwrapped=SimpleNamespace(continuous=True))


def lunar_lander(obs: np.ndarray) -> np.ndarray:
    """Gymnasium's LunarLander heuristic, continuous actions (main, lateral engine)."""
    return np.asarray(heuristic(_CONTINUOUS, obs), dtype=np.float64)


def lane_keeping(obs: np.ndarray) -> np.ndarray:
    """Steering from the lateral and heading errors (features 0, 1, 4, 8, 9)."""
    lateral, heading = obs[0] - obs[8], obs[1] - obs[9]
    return np.array([np.clip(-1.0 * lateral - 4.0 * heading + 0.2 * obs[4], -1.0, 1.0)])
