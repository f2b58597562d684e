"""The target-vehicle model (thesis 2.2, eq. 2.11-2.13): a point mass in the road frame
driven by a discrete LQR, with bounded acceleration noise and clipped inputs.

State xi = [s, v_s, d, v_d], input u = [a_s, a_d]. The same matrices serve the env
(which simulates the TVs) and the grid library (which predicts them, eq. 3.4-3.8).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.linalg import solve_discrete_are

from gridmpc_env.config import LQRWeights, TVModelConfig


@functools.cache
def double_integrator(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Matrices A, B of eq. 2.3 for the state [s, v_s, d, v_d] and input [a_s, a_d] (read-only)."""
    a = np.array([[1.0, dt, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, dt], [0.0, 0.0, 0.0, 1.0]])
    b = np.array([[0.5 * dt**2, 0.0], [dt, 0.0], [0.0, 0.5 * dt**2], [0.0, dt]])
    a.setflags(write=False)
    b.setflags(write=False)
    return a, b


def lqr_gain(weights: LQRWeights, dt: float) -> np.ndarray:
    """Feedback K of u = K (xi - xi_ref) with the structure of eq. 2.13.

    The longitudinal loop feeds back only the speed error (k12): the TV tracks a speed,
    not a position. The lateral loop feeds back position and velocity (k21, k32). Each
    is the infinite-horizon discrete LQR of its own subsystem (the model decouples).
    """
    # Longitudinal speed: v+ = v + dt a.
    p = solve_discrete_are(
        np.array([[1.0]]), np.array([[dt]]), np.array([[weights.speed]]), np.array([[weights.accel]])
    )
    k_speed = float(dt * p[0, 0] / (weights.accel + dt**2 * p[0, 0]))
    # Lateral: [d, v_d]+ = A2 [d, v_d] + B2 a_d.
    a2 = np.array([[1.0, dt], [0.0, 1.0]])
    b2 = np.array([[0.5 * dt**2], [dt]])
    q2 = np.diag([weights.lateral, weights.lateral_speed])
    r2 = np.array([[weights.lateral_accel]])
    p2 = solve_discrete_are(a2, b2, q2, r2)
    k_lat = np.linalg.solve(r2 + b2.T @ p2 @ b2, b2.T @ p2 @ a2)[0]
    return -np.array([[0.0, k_speed, 0.0, 0.0], [0.0, 0.0, k_lat[0], k_lat[1]]])


@dataclass(frozen=True)
class TVDynamics:
    """Discrete TV model built once per env: matrices, gain and bounds."""

    dt: float
    a: np.ndarray
    b: np.ndarray
    k: np.ndarray
    u_min: np.ndarray
    """Lower bound of the total acceleration [a_s, a_d] [m/s^2]."""
    u_max: np.ndarray
    v_min: np.ndarray
    """Lower bound of [v_s, v_d] [m/s]."""
    v_max: np.ndarray
    noise_std: np.ndarray
    noise_bound: np.ndarray
    """w_max: the noise is truncated at +-noise_bound [m/s^2]."""

    @classmethod
    def from_config(cls, config: TVModelConfig, dt: float) -> TVDynamics:
        a, b = double_integrator(dt)
        std = np.array(config.noise_std, dtype=float)
        return cls(
            dt=dt,
            a=a,
            b=b,
            k=lqr_gain(config.lqr, dt),
            u_min=np.array([config.accel[0], config.lateral_accel[0]]),
            u_max=np.array([config.accel[1], config.lateral_accel[1]]),
            v_min=np.array([config.speed_bounds[0], config.lateral_speed[0]]),
            v_max=np.array([config.speed_bounds[1], config.lateral_speed[1]]),
            noise_std=std,
            noise_bound=config.noise_truncation * std,
        )

    @property
    def closed_loop(self) -> np.ndarray:
        """A + B K, the error dynamics of eq. 3.7."""
        return self.a + self.b @ self.k

    def input_bounds(self, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Acceleration bounds at state xi: u_min/u_max tightened so that v stays in its limits."""
        v = xi[..., [1, 3]]
        low = np.maximum(self.u_min, (self.v_min - v) / self.dt)
        high = np.minimum(self.u_max, (self.v_max - v) / self.dt)
        return np.minimum(low, high), high

    def control(self, xi: np.ndarray, xi_ref: np.ndarray, noise: np.ndarray) -> np.ndarray:
        """Applied acceleration: LQR feedback (eq. 2.12) plus noise, clipped to the bounds.

        Clipping the total acceleration (noise included) keeps every TV inside the
        envelope the FMPC assumes (thesis Assumption 5).
        """
        low, high = self.input_bounds(xi)
        return np.clip(self.k @ (xi - xi_ref) + noise, low, high)

    def rollout(
        self,
        xi0: np.ndarray,
        horizon: int,
        references: np.ndarray | None = None,
        bias: np.ndarray | None = None,
    ) -> np.ndarray:
        """Noise-free trajectories of a batch of TVs, shape (B, H + 1, 4).

        Row b applies u = clip(K (xi - references[b]) + bias[b]) with the bounds of
        :meth:`input_bounds`; a row without a reference (NaN) applies only its bias, e.g.
        u_max for a worst-case trajectory. One loop over the horizon serves the whole batch.
        """
        xi, refs, with_feedback, u_bias = _rollout_inputs(xi0, references, bias)
        return _rollout_kernel(self.a, self.b, self.k, self.u_min, self.u_max, self.v_min, self.v_max, self.dt,
                               xi, int(horizon), refs, with_feedback, u_bias)  # fmt: skip

    def rollout_numpy(
        self,
        xi0: np.ndarray,
        horizon: int,
        references: np.ndarray | None = None,
        bias: np.ndarray | None = None,
    ) -> np.ndarray:
        """:meth:`rollout` batched in numpy: the compiled kernel's reference (they agree to
        rounding: numpy's matrix products fuse multiply-adds where the kernel does not)."""
        xi, refs, with_feedback, u_bias = _rollout_inputs(xi0, references, bias)
        n = xi.shape[0]
        gain = self.k[None] * with_feedback[:, None, None]  # (B, 2, 4)
        out = np.empty((n, horizon + 1, 4))
        out[:, 0] = xi
        at, bt = self.a.T, self.b.T
        for h in range(horizon):
            v = xi[:, 1::2]
            low = np.maximum(self.u_min, (self.v_min - v) / self.dt)
            high = np.minimum(self.u_max, (self.v_max - v) / self.dt)
            u = np.einsum("bij,bj->bi", gain, xi - refs) + u_bias
            u = np.minimum(np.maximum(u, np.minimum(low, high)), high)
            xi = xi @ at + u @ bt
            out[:, h + 1] = xi
        return out

    def sample_noise(self, rng: np.random.Generator) -> np.ndarray:
        """Acceleration noise w ~ N(0, diag(std^2)) truncated at +-w_max (by redrawing)."""
        w = rng.standard_normal(2) * self.noise_std
        for i in range(2):
            while abs(w[i]) > self.noise_bound[i]:
                w[i] = rng.standard_normal() * self.noise_std[i]
        return w

    def step(self, xi: np.ndarray, u: np.ndarray, dt: float | None = None) -> np.ndarray:
        """Exact state after holding u for dt (default: one sampling period), eq. 2.11."""
        a, b = double_integrator(self.dt if dt is None else dt)
        return a @ xi + b @ u


def _rollout_inputs(xi0, references, bias) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Start states, references (0 where a row has none), which rows have feedback, biases."""
    xi = np.array(xi0, dtype=float)
    n = xi.shape[0]
    refs = np.full((n, 4), np.nan) if references is None else np.asarray(references, dtype=float)
    with_feedback = ~np.isnan(refs[:, 0])
    refs = np.where(with_feedback[:, None], refs, 0.0)
    u_bias = np.zeros((n, 2)) if bias is None else np.ascontiguousarray(bias, dtype=float)
    return xi, refs, with_feedback, u_bias


@njit(cache=True)
def linear_step(a: np.ndarray, b: np.ndarray, x: np.ndarray, u: np.ndarray, out: np.ndarray) -> None:
    """out = A x + B u (eq. 2.11), each sum in index order, as numpy's ``A @ x + B @ u`` of
    one state computes it (the planner's point-mass model relies on the same bits)."""
    for i in range(a.shape[0]):
        free = 0.0
        for j in range(a.shape[1]):
            free += a[i, j] * x[j]
        forced = 0.0
        for j in range(b.shape[1]):
            forced += b[i, j] * u[j]
        out[i] = free + forced


@njit(cache=True)
def _rollout_kernel(a, b, k, u_min, u_max, v_min, v_max, dt, xi0, horizon, refs, with_feedback, u_bias):
    """TVDynamics.rollout, row by row: u = clip(K (xi - ref) + bias) within the input and
    speed bounds, then xi+ = A xi + B u (eq. 2.11-2.12)."""
    n = xi0.shape[0]
    out = np.empty((n, horizon + 1, 4))
    xi = xi0.copy()
    u = np.empty(2)
    nxt = np.empty(4)
    for r in range(n):
        out[r, 0] = xi[r]
    for h in range(horizon):
        for r in range(n):
            for i in range(2):
                v = xi[r, 1 + 2 * i]
                low = max(u_min[i], (v_min[i] - v) / dt)
                high = min(u_max[i], (v_max[i] - v) / dt)
                feedback = 0.0
                if with_feedback[r]:
                    for j in range(4):
                        feedback += k[i, j] * (xi[r, j] - refs[r, j])
                u[i] = min(max(feedback + u_bias[r, i], min(low, high)), high)
            linear_step(a, b, xi[r], u, nxt)
            for i in range(4):
                xi[r, i] = nxt[i]
                out[r, h + 1, i] = nxt[i]
    return out
