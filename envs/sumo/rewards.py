"""Flow's rewards for the ring and figure-eight scenarios (both 0 on a crash)."""

from __future__ import annotations

import math

import numpy as np


def desired_velocity(speeds: np.ndarray, target: float, crashed: bool) -> float:
    """max(‖v*·1‖ − ‖v − v*·1‖, 0) / ‖v*·1‖: 1 when every car drives at ``target``."""
    if crashed or speeds.size == 0:
        return 0.0
    best = math.sqrt(speeds.size) * target
    deviation = speeds - target
    return max(best - math.sqrt(float(deviation @ deviation)), 0.0) / best


def wave_attenuation(speeds: np.ndarray, accels: np.ndarray, crashed: bool) -> float:
    """WaveAttenuationPOEnv's 0.2·mean(v) − 4·mean(|a|) over the AVs' commanded accelerations."""
    if crashed:
        return 0.0
    return 0.2 * float(np.mean(speeds)) - 4.0 * float(np.mean(np.abs(accels)))
