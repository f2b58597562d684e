"""The EV's path along a fallback, compiled: the monitor's :meth:`SafetyMonitor.rollout_reference`
(the fallback's inputs, then the terminal law with :func:`monitor.hold_lane`, through the
env's EV dynamics of :mod:`gridmpc_env.ev_models`, sub-step by sub-step until the EV
stops) as one numba loop.

The loop is the same arithmetic in the same order as those numpy and ``math`` functions
(``tests/gridmpc_env/test_safety_monitor_path.py`` compares the paths on random
fallbacks); it only drops their per-call overhead, which made the monitor's check a
sixth of an episode's time (about 90 sub-steps per check).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _hold_lane(x, bicycle, lane_width, lanes, kappa_at, length, kp, kv, tau_phi, tau_d, lat_lo, lat_hi, st_lo, st_hi):
    """monitor.hold_lane: toward the centre of the lane the EV is in."""
    lane = min(max(math.floor(x[2] / lane_width), 0), lanes - 1)
    centre = (lane + 0.5) * lane_width
    if not bicycle:
        a_d = -kp * (x[2] - centre) - kv * x[3]
        return min(max(a_d, lat_lo), lat_hi)
    v, d, phi = x[1], x[2], x[3]
    half = length / 2
    beta = math.asin(max(-1.0, min(1.0, half * kappa_at / (1.0 - kappa_at * d))))
    speed = max(v, 1.0)
    phi_wanted = -beta - (d - centre) / (speed * tau_d)
    beta_wanted = beta + (phi_wanted - phi) * half / (speed * tau_phi)
    delta = math.atan(2.0 * math.tan(max(-0.5, min(0.5, beta_wanted))))
    return min(max(delta, st_lo), st_hi)


@njit(cache=True)
def fallback_path(
    x0: np.ndarray, inputs: np.ndarray, brake: float, bicycle: bool, dt: float, dt_sub: float, substeps: int,
    max_time: float, stopped_speed: float, speed_bounds: np.ndarray, lateral: np.ndarray, steering: np.ndarray,
    length: float, kappa: float, curve_start: float, lane_width: float, lanes: int, gains: np.ndarray,
    times: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """States at t = 0 and every sub-step of the fallback until the EV stops, (K + 1, 4)."""
    m = inputs.shape[0]
    t_end = m * dt + max_time
    steps = m + math.ceil(t_end / dt) + 1
    out = np.empty((steps * substeps + 1, 4))
    x = x0.copy()
    out[0] = x
    count = 1
    k = 0
    while True:
        if k < m:
            u0, u1 = inputs[k, 0], inputs[k, 1]
        elif x[1] <= stopped_speed or k * dt >= t_end:
            break
        else:
            kappa_at = kappa if x[0] >= curve_start else 0.0
            u0 = -brake
            u1 = _hold_lane(x, bicycle, lane_width, lanes, kappa_at, length, gains[0], gains[1], times[0], times[1],
                            lateral[0], lateral[1], steering[0], steering[1])  # fmt: skip
        for _ in range(substeps):
            # ev_models.speed_limited_accel, then point_mass_step / bicycle_step
            accel = min(max(u0, (speed_bounds[0] - x[1]) / dt_sub), (speed_bounds[1] - x[1]) / dt_sub)
            s, v, d, w = x[0], x[1], x[2], x[3]
            if not bicycle:
                x[0] = s + v * dt_sub + 0.5 * accel * dt_sub**2
                x[1] = v + accel * dt_sub
                x[2] = d + w * dt_sub + 0.5 * u1 * dt_sub**2
                x[3] = w + u1 * dt_sub
            else:
                kappa_at = kappa if s >= curve_start else 0.0
                half = length / 2
                alpha = math.atan(half / (half + half) * math.tan(u1))
                s_dot = v * math.cos(w + alpha) / (1.0 - kappa_at * d)
                d_dot = v * math.sin(w + alpha)
                phi_dot = v / half * math.sin(alpha) - kappa_at * s_dot
                x[0] = s + s_dot * dt_sub
                x[1] = v + accel * dt_sub
                x[2] = d + d_dot * dt_sub
                x[3] = w + phi_dot * dt_sub
            out[count] = x
            count += 1
        k += 1
    return out[:count].copy()
