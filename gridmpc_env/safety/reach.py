"""Reachable sets of the bounded point mass along one axis, in closed form.

A coordinate x with speed v = dx/dt, acceleration a in [a_lo, a_hi] (a_lo <= 0 <= a_hi)
and speed v in [v_lo, v_hi]: the TV model's longitudinal and lateral motion (thesis
eq. 2.11, the bounds of Assumption 5). Continuous time, so that every input the
simulator may hold over a sampling period lies inside. All functions broadcast.
"""

from __future__ import annotations

import numpy as np


def drive(v0: np.ndarray, a: float, v_limit: float, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Displacement and speed after accelerating at ``a`` toward ``v_limit`` (then holding
    it) for time t, from speed v0 (clipped to the limit's side)."""
    v0 = np.asarray(v0, dtype=float)
    t = np.asarray(t, dtype=float)
    if a == 0.0:
        return v0 * t, v0 + 0.0 * t
    v0 = np.minimum(v0, v_limit) if a > 0 else np.maximum(v0, v_limit)
    t_sat = np.clip((v_limit - v0) / a, 0.0, None)
    t1 = np.minimum(t, t_sat)
    displacement = v0 * t1 + 0.5 * a * t1**2 + v_limit * (t - t1)
    return displacement, v0 + a * t1


def bounds(
    x0: np.ndarray, v0: np.ndarray, t: np.ndarray, a_lo: float, a_hi: float, v_lo: float, v_hi: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(x_min, x_max, v_min, v_max) reachable at time t: full braking toward v_lo, full
    acceleration toward v_hi (interval bounds; each extreme is one input history)."""
    v0 = np.clip(v0, v_lo, v_hi)
    dx_lo, v_min = drive(v0, a_lo, v_lo, t)
    dx_hi, v_max = drive(v0, a_hi, v_hi, t)
    return x0 + dx_lo, x0 + dx_hi, v_min, v_max


def least_speed_at(
    x0: np.ndarray, v0: np.ndarray, t: np.ndarray, target: np.ndarray,
    a_lo: float, a_hi: float, v_lo: float, v_hi: float, iterations: int = 24,
) -> np.ndarray:  # fmt: skip
    """The smallest speed at time t of a motion with x(t) >= target (NaN if no motion
    reaches the target).

    For a given final speed the farthest motion accelerates at a_hi first and then brakes
    at a_lo (bang-bang; speed limits only cut each phase short), and its distance grows
    with the switching time, as does its final speed: bisect on the switching time.
    """
    x0, v0, t, target = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (x0, v0, t, target)))
    v0 = np.clip(v0, v_lo, v_hi)

    def reach(t1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dx1, v1 = drive(v0, a_hi, v_hi, t1)
        dx2, v2 = drive(v1, a_lo, v_lo, t - t1)
        return x0 + dx1 + dx2, v2

    x_brake, v_brake = reach(np.zeros_like(t))
    x_full, _ = reach(t)
    low, high = np.zeros_like(t), t.copy()
    for _ in range(iterations):
        mid = 0.5 * (low + high)
        far_enough = reach(mid)[0] >= target
        high = np.where(far_enough, mid, high)
        low = np.where(far_enough, low, mid)
    _, v_switch = reach(high)
    out = np.where(x_brake >= target, v_brake, v_switch)
    return np.where(x_full >= target - 1e-9, out, np.nan)
