"""EV dynamics as the env integrates them (thesis 2.1), in the road frame.

These numpy functions are the ground truth the planner's prediction models must
reproduce (thesis Assumption 4): same equations, same explicit Euler sub-steps, input
held over the sampling period.
"""

from __future__ import annotations

import numpy as np


def point_mass_step(x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """Exact double-integrator step, eq. 2.1-2.3: x = [s, v_s, d, v_d], u = [a_s, a_d]."""
    s, vs, d, vd = x
    a_s, a_d = u
    return np.array([s + vs * dt + 0.5 * a_s * dt**2, vs + a_s * dt, d + vd * dt + 0.5 * a_d * dt**2, vd + a_d * dt])


def slip_angle(delta: float, l_r: float, l_f: float) -> float:
    """Body slip angle alpha of eq. 2.5e / 2.7e [rad]."""
    return float(np.arctan(l_r / (l_r + l_f) * np.tan(delta)))


def bicycle_step(x: np.ndarray, u: np.ndarray, dt: float, kappa: float, l_r: float, l_f: float) -> np.ndarray:
    """Explicit Euler step of the road-aligned kinematic bicycle, eq. 2.7.

    x = [s, v, d, phi], u = [a, delta], kappa = K_r(s). With kappa = 0 this is eq. 2.5
    and exactly highway-env's ``Vehicle.step`` (l_f = l_r = LENGTH / 2).
    """
    s, v, d, phi = x
    a, delta = u
    alpha = slip_angle(delta, l_r, l_f)
    s_dot = v * np.cos(phi + alpha) / (1.0 - kappa * d)
    d_dot = v * np.sin(phi + alpha)
    phi_dot = v / l_r * np.sin(alpha) - kappa * s_dot
    return np.array([s + s_dot * dt, v + a * dt, d + d_dot * dt, phi + phi_dot * dt])


def speed_limited_accel(accel: float, speed: float, bounds: tuple[float, float], dt: float) -> float:
    """Acceleration cut so that the speed stays within ``bounds`` over a step of dt."""
    low, high = bounds
    return float(min(max(accel, (low - speed) / dt), (high - speed) / dt))
