"""Flow's IDMController in Python, with its acceleration noise drawn from a given generator.

SUMO's own IDM ignores ``sigma``, and stop-and-go waves need the noise, so the human cars
are driven from here: a = a_max·[1 − (v/v0)^δ − (s*/h)²] with
s* = s0 + max(0, v·T + v·(v − v_lead)/(2√(a_max·b))), plus √dt·N(0, noise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class IDM:
    """IDM parameters (Flow's defaults)."""

    v0: float = 30.0
    T: float = 1.0
    a: float = 1.0
    b: float = 1.5
    delta: float = 4.0
    s0: float = 2.0
    noise: float = 0.2

    def accel(
        self, v: np.ndarray, v_lead: np.ndarray, h: np.ndarray, rng: np.random.Generator, dt: float
    ) -> np.ndarray:
        """Accelerations of cars at speeds ``v`` with leaders at ``v_lead`` (NaN: no leader)
        and bumper-to-bumper headways ``h``; one noise draw per car, in order."""
        h = np.where(np.abs(h) < 1e-3, 1e-3, h)
        interaction = v * self.T + v * (v - v_lead) / (2 * np.sqrt(self.a * self.b))
        s_star = np.where(np.isnan(v_lead), 0.0, self.s0 + np.maximum(0.0, interaction))
        accel = self.a * (1 - (v / self.v0) ** self.delta - (s_star / h) ** 2)
        if self.noise > 0:
            accel = accel + np.sqrt(dt) * rng.normal(0.0, self.noise, size=v.shape)
        return accel
