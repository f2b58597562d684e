"""One grid MPC, SMPC (eq. 2.14) or FMPC (eq. 2.15): build once, solve every step.

Linear (point-mass) problems are one QP. Nonlinear (bicycle) problems are solved by
sequential quadratic programming: linearize the casadi model along the current guess,
solve the QP with OSQP, roll the exact model out with its inputs, repeat. Either way a
solution counts as feasible only if the EXACT model, driven by the solution's inputs,
satisfies every constraint within ``constraint_tolerance``: the EV footprint (its real
heading, no padding) inside each step's region, the state bounds and the terminal set.
A solver failure of any kind is reported as infeasible, never raised.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
from numba import njit

from agents.ev_model import BicycleModel, PointMassModel
from agents.infeasibility import REASONS, REGION_MARGIN, point_mass_certificate
from agents.qp import MPCQP
from agents.settings import MPCWeights, SolverSettings
from gridmpc_env.grid.geometry import GridStrips
from gridmpc_env.grid.region import Regions
from gridmpc_env.grid.worst_case import first_overlap


class MPCSolution(NamedTuple):
    feasible: bool
    u: np.ndarray
    """Inputs u_0 .. u_{N-1}, shape (N, 2)."""
    x: np.ndarray
    """States x_0 .. x_N of the exact model under ``u``, shape (N + 1, 4)."""
    reason: str
    """Empty when feasible; otherwise why not (no region, solver status, verification)."""
    solve_ms: float
    iterations: int


class Terminal(NamedTuple):
    """The FMPC's terminal safe set (thesis 3.3, as :mod:`agents.terminal_set` builds it)."""

    max_speed: float
    """Upper bound on v_N [m/s] (the speed the stopping rows hold up to; the thesis' v_TV*
    with ``terminal_speed_cap``)."""
    rows: np.ndarray
    """(m, 2) rows (c_j, b_j) of s_N + c_j v_N <= b_j [s, m]: the EV can still stop behind
    every TV and phantom it ends behind."""
    min_s: float
    """... and ends ahead of those it is passing: s_N >= min_s [m] (road frame)."""
    steering: float
    """Steering that follows the lane (0 on straight roads) [rad] (bicycle)."""
    heading: float
    """Heading error that follows the lane (0 on straight roads) [rad] (bicycle)."""
    d_band: tuple[float, float] = (-np.inf, np.inf)
    """Range of d_N: near the centre of the lane the set belongs to [m]."""
    lane: tuple[float, float] | None = None
    """Range of d from state ``lane_from`` on, or None: the in-lane failsafe keeps the EV's
    body in one lane from there (``agents.failsafe``) [m]."""
    lane_from: int = 1
    """The first state x_k (k >= 1) that ``lane`` binds: later than 1 when the failsafe
    starts with the EV's body across a lane line and must first bring it into the lane."""

    def s_excess(self, s: float, v: float) -> float:
        """How far (s, v) lies beyond the stopping rows [m] (< 0: inside; -inf: no rows)."""
        if not len(self.rows):
            return -np.inf
        return float(np.max(s + self.rows[:, 0] * v - self.rows[:, 1]))

    def rear_at(self, v: float) -> float:
        """The largest s_N the rows allow at terminal speed v [m] (inf: no rows)."""
        if not len(self.rows):
            return np.inf
        return float(np.min(self.rows[:, 1] - self.rows[:, 0] * v))


class GridMPC:
    """An MPC on the grid's admissible regions, for the point-mass or the bicycle model."""

    def __init__(
        self,
        model: PointMassModel | BicycleModel,
        horizon: int,
        weights: MPCWeights,
        solver: SolverSettings,
        heading_pad: float = 0.0,
    ) -> None:
        self.model = model
        self.n = horizon
        self.settings = solver
        self.heading_pad = heading_pad
        lateral_range = float(model.u_max[1])
        q = np.array([0.0, weights.speed, weights.lateral, weights.lateral_rate])
        if isinstance(model, BicycleModel):
            q[3] *= 100.0  # phi [rad] is ~10x smaller than v_d [m/s]
        r = np.array([weights.accel, weights.lateral_input / lateral_range**2])
        self.qp = MPCQP(horizon, q, r, weights.terminal * q, solver)
        bounds = (model.x_min, model.x_max, model.u_min, model.u_max)
        self._model_bounds = tuple(np.tile(b, (horizon, 1)) for b in bounds)
        """The model's state and input bounds at every step (copied per solve)."""
        self._no_regions = Regions(np.ones(horizon, dtype=bool), np.zeros((horizon, 0, 2)), np.zeros((horizon, 0, 2)),
                                   np.zeros((horizon, 0)), np.zeros(horizon, dtype=int))  # fmt: skip
        """Steps without half-spaces: :meth:`verify` against the occupied cells instead."""

    def solve(
        self,
        x0: np.ndarray,
        regions: Regions,
        d_ref: float,
        v_ref: float,
        guess: tuple[np.ndarray, np.ndarray],
        terminal: Terminal | None = None,
        rng: np.random.Generator | None = None,
        rear_bound: np.ndarray | None = None,
    ) -> MPCSolution:
        """Solve from x0 on ``regions`` (one per step 1..N) toward (d_ref, v_ref).

        Args:
            guess: states x_0..x_N (N + 1, 4) and inputs (N, 2) to linearize around and
                warm-start from (the shifted previous solution).
            terminal: the terminal set (FMPC) or None (SMPC).
            rng: source of the fault-injection draws.
            rear_bound: rows (c, b) of s_N + c v_N <= b without the rest of a terminal set
                (the SMPC's end: it may still stop behind the TVs ahead); ``terminal`` has its own.
        """
        start = time.perf_counter()
        n, model = self.n, self.model
        # Solve in coordinates relative to the EV's s: absolute s of hundreds of metres would
        # spoil the QP's conditioning (OSQP's tolerances are relative).
        s0 = float(x0[0])
        shift = np.array([s0, 0.0, 0.0, 0.0])
        x0 = x0 - shift
        x_bar, u_bar = guess[0] - shift, guess[1]
        regions = regions._replace(b=regions.b - regions.a[..., 0] * s0)
        if not regions.valid.all():
            return self._fail(f"no admissible region at step {int(np.argmin(regions.valid)) + 1}", start, 0)
        fault = self.settings.fail_rate > 0 and rng is not None and rng.random() < self.settings.fail_rate
        if fault and self.settings.fault_kind == "fail":
            return self._fail("injected solver fault", start, 0)
        half_s, half_d = model.footprint_half(x_bar[1:], self.heading_pad)
        region_b = regions.b - np.abs(regions.a[..., 0]) * half_s[:, None] - np.abs(regions.a[..., 1]) * half_d[:, None]
        x_ref = np.empty((n, 4))
        x_ref[:] = (0.0, v_ref, d_ref, 0.0)
        bounds_x, bounds_u = self._bounds(terminal)
        rows = rear_bound if terminal is None else terminal.rows
        terminal_rows = None if rows is None else np.asarray(rows, dtype=float).reshape(-1, 2) - [0.0, s0]
        if terminal is not None:
            bounds_x[0][-1, 0] = terminal.min_s - s0
            if isinstance(model, BicycleModel):
                x_ref[-1, 3] = terminal.heading
        if isinstance(model, PointMassModel) and terminal is not None and self.settings.infeasibility_certificate:
            # FMPCs only: an SMPC is seldom infeasible (5 of 394 QPs with 8 TVs), an FMPC's
            # re-tries often are, and there the certificate pays for its ~20 us.
            assert terminal_rows is not None  # an FMPC always has its terminal set's rows
            code, k = point_mass_certificate(x0, model.a, model.b, bounds_x[0], bounds_x[1], bounds_u[0],
                                             bounds_u[1], regions.a, region_b, terminal_rows,
                                             2.0 * self.settings.constraint_tolerance, REGION_MARGIN)  # fmt: skip
            if code:
                return self._fail(f"certified infeasible: {REASONS[code].format(step=k + 1)}", start, 0)
        iterations = 0
        u = u_bar
        for _ in range(1 if model.linear else self.settings.sqp_iterations):
            dynamics = model.linearize(x_bar, u_bar, s0)
            result = self.qp.solve(
                x0,
                dynamics,
                x_ref,
                bounds_x,
                bounds_u,
                regions.a,
                region_b,
                guess=(x_bar[1:], u_bar),
                terminal_rows=terminal_rows,
            )
            iterations += result.iterations
            if not result.solved:
                return self._fail(f"solver: {result.status}", start, iterations)
            u = np.minimum(np.maximum(result.u, model.u_min), model.u_max)  # np.clip's values, without its overhead
            step = np.abs(u - u_bar).max()
            u_bar, x_bar = u, model.rollout(x0, u, s0)
            if step < 1e-4:
                break
        if fault:  # an injected timeout: the solve ran, its result missed the deadline
            return self._fail("injected solver timeout", start, iterations)
        x = x_bar  # the exact model's rollout of the last iterate's inputs u, made in the loop
        violation = self._violation(x, u, regions, bounds_x, bounds_u, terminal_rows)
        if violation:
            return self._fail(f"verification: {violation}", start, iterations, u, x + shift)
        return MPCSolution(True, u, x + shift, "", (time.perf_counter() - start) * 1e3, iterations)

    def verify(
        self, x0: np.ndarray, u: np.ndarray, regions: Regions | None, terminal: Terminal | None,
        occupied: tuple[np.ndarray, GridStrips] | None = None,
    ) -> str:  # fmt: skip
        """What the EXACT model, driven by ``u`` from x0, violates of ``regions``, the state and
        input bounds and ``terminal`` ('' if nothing): the re-check of a stored failsafe on a
        new observation. The terminal set's lateral pins (v_d = 0 or the lane's heading and
        steering) are left out: the sequence continues with the terminal law, not an FMPC.

        With ``occupied`` (a worst-case grid and its strips) the footprint is checked against
        its occupied cells instead of ``regions`` (pass None): the occupancy itself is the
        certificate; its convex regions are only what makes the FMPC a QP."""
        if regions is not None and not regions.valid.all():
            return f"no admissible region at step {int(np.argmin(regions.valid)) + 1}"
        s0 = float(x0[0])
        shift = np.array([s0, 0.0, 0.0, 0.0])
        x = self.model.rollout(x0 - shift, u, s0)
        bounds_x, bounds_u = self._bounds(terminal, pinned=False)
        rows = None if terminal is None else np.asarray(terminal.rows, dtype=float).reshape(-1, 2) - [0.0, s0]
        if terminal is not None:
            bounds_x[0][-1, 0] = terminal.min_s - s0
        regions = self._no_regions if regions is None else regions._replace(b=regions.b - regions.a[..., 0] * s0)
        violation = self._violation(x, u, regions, bounds_x, bounds_u, rows)
        if violation or occupied is None:
            return violation
        grid, strips = occupied
        half_s, half_d = self.model.footprint_half(x[1:], 0.0)
        tol = float(self.settings.constraint_tolerance)
        step = first_overlap(grid, strips, x[1:, 0] + s0, x[1:, 2], np.asarray(half_s) - tol, np.asarray(half_d) - tol)
        return "" if step < 0 else f"footprint meets the worst-case occupancy at step {step + 1}"

    def _bounds(self, terminal: Terminal | None, pinned: bool = True):
        model = self.model
        x_lo, x_hi, u_lo, u_hi = (bound.copy() for bound in self._model_bounds)
        if terminal is not None:
            x_hi[-1, 1] = min(x_hi[-1, 1], max(terminal.max_speed, model.x_min[1]))
            x_lo[-1, 2] = max(x_lo[-1, 2], terminal.d_band[0])
            x_hi[-1, 2] = min(x_hi[-1, 2], terminal.d_band[1])
            if terminal.lane is not None:
                rows = slice(max(terminal.lane_from, 1) - 1, None)  # row k - 1 holds x_k
                x_lo[rows, 2] = np.maximum(x_lo[rows, 2], terminal.lane[0])
                x_hi[rows, 2] = np.minimum(x_hi[rows, 2], terminal.lane[1])
            if pinned and isinstance(model, BicycleModel):
                x_lo[-1, 3] = x_hi[-1, 3] = terminal.heading
                u_lo[-1, 1] = u_hi[-1, 1] = terminal.steering
            elif pinned:
                x_lo[-1, 3] = x_hi[-1, 3] = 0.0  # v_d = 0 in the terminal set
        return (x_lo, x_hi), (u_lo, u_hi)

    def _violation(self, x, u, regions: Regions, bounds_x, bounds_u, terminal_rows=None) -> str:
        """What the exact trajectory violates beyond the tolerance ('' if nothing)."""
        states = x[1:]
        half_s, half_d = self.model.footprint_half(states, 0.0)  # the real footprint
        rows = np.zeros((0, 2)) if terminal_rows is None else np.asarray(terminal_rows, dtype=float).reshape(-1, 2)
        kind, step = _violation_kernel(
            np.ascontiguousarray(states), np.ascontiguousarray(u, dtype=float), regions.a, regions.b,
            bounds_x[0], bounds_x[1], bounds_u[0], bounds_u[1], np.asarray(half_s, dtype=float),
            np.asarray(half_d, dtype=float), rows, float(self.settings.constraint_tolerance),
        )  # fmt: skip
        return _VIOLATIONS[kind].format(step=step + 1)

    def refused(self, reason: str) -> MPCSolution:
        """An infeasible solution without a solve: refused before the MPC runs, for ``reason``."""
        return self._fail(reason, time.perf_counter(), 0)

    def _fail(self, reason: str, start: float, iterations: int, u=None, x=None) -> MPCSolution:
        n = self.n
        u = np.full((n, 2), np.nan) if u is None else u
        x = np.full((n + 1, 4), np.nan) if x is None else x
        return MPCSolution(False, u, x, reason, (time.perf_counter() - start) * 1e3, iterations)


_VIOLATIONS = (
    "",
    "terminal set: too close behind a TV or phantom to stop",
    "state bounds at step {step}",
    "input bounds",
    "footprint leaves the region at step {step}",
)
"""What :func:`_violation_kernel`'s codes mean."""


@njit(cache=True)
def _violation_kernel(states, u, a, b, x_lo, x_hi, u_lo, u_hi, half_s, half_d, rows, tol):
    """(code in :data:`_VIOLATIONS`, step) of the first constraint the exact trajectory
    violates by more than ``tol``: the terminal rows s_N + c v_N <= b, the state bounds, the
    input bounds, then every region a . [s, d] + |a| . half extents <= b (the real
    footprint inside it). Compiled: a plain loop over the 12 steps instead of some twenty
    numpy calls, the same comparisons."""
    n = states.shape[0]
    for j in range(rows.shape[0]):
        if states[n - 1, 0] + rows[j, 0] * states[n - 1, 1] - rows[j, 1] > tol:
            return 1, n - 1
    for k in range(n):
        for i in range(states.shape[1]):
            if states[k, i] < x_lo[k, i] - tol or states[k, i] > x_hi[k, i] + tol:
                return 2, k
    for k in range(u.shape[0]):
        for i in range(u.shape[1]):
            if u[k, i] < u_lo[k, i] - tol or u[k, i] > u_hi[k, i] + tol:
                return 3, k
    for k in range(n):
        for r in range(a.shape[1]):
            lhs = a[k, r, 0] * states[k, 0] + a[k, r, 1] * states[k, 2]
            lhs = lhs + abs(a[k, r, 0]) * half_s[k] + abs(a[k, r, 1]) * half_d[k]
            if lhs > b[k, r] + tol:
                return 4, k
    return 0, 0
