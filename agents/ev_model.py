"""EV prediction models of the planner (thesis 2.1), discretized exactly as the env
integrates (thesis Assumption 4): the same sub-steps of 1 / simulation_frequency with
the input held over dt.

- :class:`PointMassModel`: eq. 2.1-2.3, linear; its exact discretization over dt equals
  the env's sub-stepping.
- :class:`BicycleModel`: eq. 2.7 (= eq. 2.5 where K = 0) with K(s) of the road, explicit
  Euler sub-steps as a casadi function, built once, with its Jacobians for the SQP.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numba import njit

from gridmpc_env.env import GridMPCHighwayEnv
from gridmpc_env.tv_model import double_integrator, linear_step
from gridmpc_env.vehicles import SLOW_SPEED


class PointMassModel:
    """x = [s, v_s, d, v_d], u = [a_s, a_d]."""

    name = "point_mass"
    linear = True

    def __init__(self, env: GridMPCHighwayEnv, edge_margin: float = 0.0) -> None:
        self.dt = env.config.dt
        self.a, self.b = (np.array(m) for m in double_integrator(self.dt))
        ego = env.config.ego
        self.u_min = np.array([ego.accel[0], ego.lateral_accel[0]])
        self.u_max = np.array([ego.accel[1], ego.lateral_accel[1]])
        half = ego.width / 2 + edge_margin  # the body stays edge_margin inside the road
        self.x_min = np.array([-np.inf, ego.speed_bounds[0], half, ego.lateral_speed_bounds[0]])
        self.x_max = np.array([np.inf, ego.speed_bounds[1], env.geometry.width - half, ego.lateral_speed_bounds[1]])
        self.length, self.width = ego.length, ego.width
        self._linearizations: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    @staticmethod
    def state_from_obs(ego_obs: np.ndarray) -> np.ndarray:
        """Model state from ``obs['ego']`` = [s, d, v_s, v_d, speed, heading]."""
        s, d, v_s, v_d = (float(x) for x in ego_obs[:4])
        return np.array([s, v_s, d, v_d])

    def step(self, x: np.ndarray, u: np.ndarray, s_offset: float = 0.0) -> np.ndarray:
        """x+ (``s_offset``: where s = 0 lies on the road; the point mass does not care)."""
        return self.a @ x + self.b @ u

    def rollout(self, x0: np.ndarray, u: np.ndarray, s_offset: float = 0.0) -> np.ndarray:
        """States x_0..x_N under inputs u (N, 2), shape (N + 1, 4)."""
        return _linear_rollout(self.a, self.b, np.asarray(x0, dtype=float), np.asarray(u, dtype=float).reshape(-1, 2))

    def linearize(
        self, x: np.ndarray, u: np.ndarray, s_offset: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Affine dynamics x+ = A_k x + B_k u + c_k along (x_k, u_k), k < N: exact here, the
        same for every guess (read-only arrays, built once per horizon length)."""
        n = len(u)
        if n not in self._linearizations:
            c = np.zeros((n, 4))
            c.flags.writeable = False
            self._linearizations[n] = np.broadcast_to(self.a, (n, 4, 4)), np.broadcast_to(self.b, (n, 4, 2)), c
        return self._linearizations[n]

    def speed(self, x: np.ndarray) -> np.ndarray:
        """Longitudinal speed v_s of states (..., 4)."""
        return x[..., 1]

    def footprint_half(self, x: np.ndarray, pad: float) -> tuple[np.ndarray, np.ndarray]:
        """Half extents along s and d per state of the body as the env turns it: along the
        velocity's course, atan(v_d / v_s) with v_s at least SLOW_SPEED (``RoadFrameVehicle.
        heading_error``), plus ``pad`` where it moves across the road (a lane change at 5 m/s
        turns it by 0.2 rad, half a metre wider than its upright box)."""
        v_d = np.abs(x[:, 3])
        phi = np.where(v_d > 0.0, np.arctan2(v_d, np.maximum(x[:, 1], SLOW_SPEED)) + pad, 0.0)
        c, s = np.cos(phi), np.sin(phi)
        return self.length / 2 * c + self.width / 2 * s, self.length / 2 * s + self.width / 2 * c

    def lateral_hold(self, x: np.ndarray, d_ref: float) -> float:
        """Lateral input a_d that steers toward d_ref (a PD on d and v_d)."""
        return float(-0.2 * (x[2] - d_ref) - 0.8 * x[3])

    def lateral_seek(self, x: np.ndarray, d_ref: float) -> float:
        """A brisk lateral input toward d_ref (critically damped in about 2 s): a guess for a
        failsafe that must bring the EV's body into a lane within its horizon."""
        return float(-1.5 * (x[2] - d_ref) - 2.4 * x[3])


class _Buffered:
    """A casadi Function evaluated through its buffer (``Function.buffer``): the same
    computation as calling it, without the per-call conversion to and from DM (about 40 us
    against 1 us). Inputs are given as arrays in the order of the function's column-major
    storage (a 4 x n input: the n columns, i.e. an (n, 4) array); outputs come back flat,
    in the same order. Every input and output must be dense."""

    def __init__(self, function: ca.Function) -> None:
        for i in range(function.n_in()):
            assert function.sparsity_in(i).is_dense(), f"{function.name()}: input {i} is sparse"
        for i in range(function.n_out()):
            assert function.sparsity_out(i).is_dense(), f"{function.name()}: output {i} is sparse"
        self.buffer, self._eval = function.buffer()
        self._args = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self._res = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        for i, arg in enumerate(self._args):
            self.buffer.set_arg(i, memoryview(arg))  # type: ignore[call-arg, arg-type]  # stubs: (i, buf, size)
        for i, res in enumerate(self._res):
            self.buffer.set_res(i, memoryview(res))  # type: ignore[call-arg, arg-type]

    def __call__(self, *args) -> list[np.ndarray]:
        for slot, value in zip(self._args, args, strict=True):
            slot[:] = np.ravel(value)
        self._eval()
        return [res.copy() for res in self._res]


@njit(cache=True)
def _linear_rollout(a: np.ndarray, b: np.ndarray, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """x_{k+1} = A x_k + B u_k, compiled: the sums run in the order numpy's ``A @ x + B @ u``
    does (the same bits; ``tests/agents/test_models_and_qp.py``), at a thirtieth of its cost."""
    n = u.shape[0]
    out = np.empty((n + 1, 4))
    out[0] = x0
    for k in range(n):
        linear_step(a, b, out[k], u[k], out[k + 1])
    return out


class BicycleModel:
    """x = [s, v, d, phi], u = [a, delta]; road-aligned kinematic bicycle (eq. 2.7)."""

    name = "bicycle"
    linear = False

    def __init__(self, env: GridMPCHighwayEnv, edge_margin: float = 0.0) -> None:
        cfg = env.config
        self.dt = cfg.dt
        ego = cfg.ego
        self.l_r = self.l_f = ego.length / 2  # as the env (and highway-env)
        self.length, self.width = ego.length, ego.width
        self.u_min = np.array([ego.accel[0], ego.steering[0]])
        self.u_max = np.array([ego.accel[1], ego.steering[1]])
        # d keeps the unrotated body inside; the regions bound the rotated footprint.
        half = ego.width / 2 + edge_margin
        self.x_min = np.array([-np.inf, ego.speed_bounds[0], half, -0.5])
        self.x_max = np.array([np.inf, ego.speed_bounds[1], env.geometry.width - half, 0.5])
        self.curve_start = env.geometry.curve_start
        self.kappa = env.geometry.kappa
        x = ca.SX.sym("x", 4)
        u = ca.SX.sym("u", 2)
        s_offset = ca.SX.sym("s_offset")  # road s of the state's s = 0 (solvers work relative)
        x_next = x
        dt_sub = 1.0 / cfg.simulation_frequency
        for _ in range(cfg.substeps):  # the env's explicit Euler sub-steps
            x_next = x_next + dt_sub * self._rhs(x_next, u, s_offset)
        self.f = ca.Function("f", [x, u, s_offset], [x_next])
        jac = [x_next, ca.densify(ca.jacobian(x_next, x)), ca.densify(ca.jacobian(x_next, u))]
        self.f_jac = ca.Function("f_jac", [x, u, s_offset], jac)
        self._step = _Buffered(self.f)
        self._jac_map: dict[int, _Buffered] = {}
        self._rollout_map: dict[int, _Buffered] = {}

    def _rhs(self, x: ca.SX, u: ca.SX, s_offset: ca.SX) -> ca.SX:
        s, v, d, phi = x[0], x[1], x[2], x[3]
        accel, delta = u[0], u[1]
        kappa = ca.if_else(s + s_offset >= self.curve_start, self.kappa, 0.0)
        alpha = ca.atan(self.l_r / (self.l_r + self.l_f) * ca.tan(delta))  # eq. 2.7e
        s_dot = v * ca.cos(phi + alpha) / (1 - kappa * d)  # eq. 2.7a
        d_dot = v * ca.sin(phi + alpha)  # eq. 2.7b
        phi_dot = v / self.l_r * ca.sin(alpha) - kappa * s_dot  # eq. 2.7c
        return ca.vertcat(s_dot, accel, d_dot, phi_dot)  # eq. 2.7d: v_dot = a

    @staticmethod
    def state_from_obs(ego_obs: np.ndarray) -> np.ndarray:
        s, d, _, _, speed, heading = (float(x) for x in ego_obs[:6])
        return np.array([s, speed, d, heading])

    def step(self, x: np.ndarray, u: np.ndarray, s_offset: float = 0.0) -> np.ndarray:
        return self._step(x, u, s_offset)[0]

    def rollout(self, x0: np.ndarray, u: np.ndarray, s_offset: float = 0.0) -> np.ndarray:
        """States x_0..x_N under inputs u (N, 2): one casadi call of ``f`` accumulated over the
        N steps (``mapaccum``), bit-identical to stepping ``f`` N times."""
        n = len(u)
        out = np.empty((n + 1, 4))
        out[0] = x0
        if n:
            if n not in self._rollout_map:
                self._rollout_map[n] = _Buffered(self.f.mapaccum(n))
            out[1:] = self._rollout_map[n](x0, u, np.full(n, s_offset))[0].reshape(n, 4)
        return out

    def linearize(
        self, x: np.ndarray, u: np.ndarray, s_offset: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A_k, B_k, c_k of x+ ~ A_k x + B_k u + c_k around (x_k, u_k), batched over k."""
        n = len(u)
        if n not in self._jac_map:
            self._jac_map[n] = _Buffered(self.f_jac.map(n))
        f, jx, ju = self._jac_map[n](x[:n], u, np.full(n, s_offset))
        f = f.reshape(n, 4)
        # Column-major 4 x 4n and 4 x 2n (column k * 4 + j: d x+_k / d x_k[j]), laid out row by
        # row as casadi's DM would be: einsum's summation order follows the memory layout.
        a = np.ascontiguousarray(jx.reshape(4 * n, 4).T).reshape(4, n, 4).transpose(1, 0, 2)
        b = np.ascontiguousarray(ju.reshape(2 * n, 4).T).reshape(4, n, 2).transpose(1, 0, 2)
        c = f - np.einsum("kij,kj->ki", a, x[:n]) - np.einsum("kij,kj->ki", b, u)
        return a, b, c

    def speed(self, x: np.ndarray) -> np.ndarray:
        return x[..., 1] * np.cos(x[..., 3])

    def footprint_half(self, x: np.ndarray, pad: float) -> tuple[np.ndarray, np.ndarray]:
        """Half extents of the rotated footprint along s and d, for a heading error up to
        |phi| + pad (docs/architecture.md, Grid details, 2)."""
        phi = np.abs(x[:, 3]) + pad
        half_s = self.length / 2 * np.cos(phi) + self.width / 2 * np.sin(phi)
        half_d = self.length / 2 * np.sin(phi) + self.width / 2 * np.cos(phi)
        return half_s, half_d

    def steady_steering(self, s: float, d: float) -> tuple[float, float]:
        """(delta, phi) that follow the lane at (s, d): the course along the lane, phi_dot = 0."""
        kappa = self.kappa if s >= self.curve_start else 0.0
        if kappa == 0.0:
            return 0.0, -0.0  # what the trigonometry below gives on a straight road, without its ~4 us
        alpha = float(np.arcsin(np.clip(self.l_r * kappa / (1 - kappa * d), -1, 1)))
        delta = float(np.arctan((self.l_r + self.l_f) / self.l_r * np.tan(alpha)))
        return delta, -alpha

    def lateral_hold(self, x: np.ndarray, d_ref: float) -> float:
        """Steering toward d_ref: the lane-following steering plus feedback on d and phi."""
        delta_ff, phi_ff = self.steady_steering(float(x[0]), float(x[2]))
        return float(delta_ff - 0.004 * (x[2] - d_ref) - 0.15 * (x[3] - phi_ff))

    def lateral_seek(self, x: np.ndarray, d_ref: float) -> float:
        """Brisk steering toward d_ref: a heading that closes the gap at up to 1.2 m/s (0.8 per
        second of it), held by feedback on phi; a guess for a failsafe that must bring the
        EV's body into a lane within its horizon."""
        delta_ff, phi_ff = self.steady_steering(float(x[0]), float(x[2]))
        v_d = float(np.clip(-0.8 * (x[2] - d_ref), -1.2, 1.2))
        phi_ref = phi_ff + float(np.arcsin(np.clip(v_d / max(float(x[1]), 1.0), -0.4, 0.4)))
        return float(delta_ff - 0.6 * (x[3] - phi_ref))


def cruise(
    model: PointMassModel | BicycleModel, x0: np.ndarray, n: int, d_ref: float, v_ref: float
) -> tuple[np.ndarray, np.ndarray]:
    """A first guess: drift to d_ref and v_ref with bounded inputs, (N + 1, 4), (N, 2)."""
    u = np.zeros((n, 2))
    x = np.empty((n + 1, 4))
    x[0] = x0
    for k in range(n):
        u[k] = np.clip([0.5 * (v_ref - x[k, 1]), model.lateral_hold(x[k], d_ref)], model.u_min, model.u_max)
        x[k + 1] = model.step(x[k], u[k])
    return x, u


def make_model(env: GridMPCHighwayEnv, edge_margin: float = 0.0) -> PointMassModel | BicycleModel:
    """The planner's model of the env's EV (``edge_margin``: road-edge clearance [m])."""
    model = PointMassModel if env.config.ego.model == "point_mass" else BicycleModel
    return model(env, edge_margin)
