"""The point-mass QP's infeasibility certificate, against an LP solver and against OSQP."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog

import agents.mpc as mpc
from agents.infeasibility import REGION_MARGIN, point_mass_certificate
from gridmpc_env.tv_model import double_integrator

DT = 0.2
N = 12
A, B = double_integrator(DT)


def _problem(rng: np.random.Generator, regions: bool, rows: bool) -> dict:
    """A random point-mass QP's constraints shaped like the FMPC's: the EV at 10-30 m/s,
    braking at up to 6 m/s^2; a lateral band it may start outside of, v_d pinned to 0 at
    the end; regions that close in ahead; stopping rows s_N + c v_N <= b."""
    x0 = np.array([0.0, rng.uniform(10, 30), rng.uniform(0.5, 3.5), rng.uniform(-1.5, 1.5)])
    x_lo = np.tile([-np.inf, 0.0, 0.0, -1.5], (N, 1))
    x_hi = np.tile([np.inf, 40.0, 3.5, 1.5], (N, 1))
    band = np.sort(rng.uniform(0.0, 3.5, 2))
    first = int(rng.integers(0, N))
    x_lo[first:, 2], x_hi[first:, 2] = band
    x_lo[-1, 3] = x_hi[-1, 3] = 0.0
    u_lo, u_hi = np.tile([-6.0, -1.0], (N, 1)), np.tile([3.0, 1.0], (N, 1))
    region_a = np.zeros((N, 4 if regions else 0, 2))
    region_b = np.zeros((N, 4 if regions else 0))
    if regions:
        wall = rng.uniform(10, 120)  # a front wall that comes closer, a slanted side
        for k in range(N):
            region_a[k] = [[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.3, -1.0]]
            region_b[k] = [wall + 3 * k, 20.0, 3.5, 0.3 * (wall + 3 * k) - rng.uniform(0, 3)]
    terminal = np.array([[rng.uniform(0.5, 3.0), rng.uniform(5, 80)]]) if rows else np.zeros((0, 2))
    return dict(x0=x0, x_lo=x_lo, x_hi=x_hi, u_lo=u_lo, u_hi=u_hi, ra=region_a, rb=region_b, rows=terminal)


def _lp_feasible(p: dict, loosen: float = 0.0) -> bool:
    """HiGHS on the same constraints (every bound loosened by ``loosen``): an independent
    verdict, sharing nothing with the certificate but the numbers."""
    nz = 6 * N
    eq, rhs = [], []
    for k in range(N):
        for i in range(4):
            row = np.zeros(nz)
            row[4 * k + i] = 1.0
            if k:
                row[4 * (k - 1) : 4 * k] -= A[i]
            row[4 * N + 2 * k : 4 * N + 2 * k + 2] -= B[i]
            eq.append(row)
            rhs.append(A[i] @ p["x0"] if k == 0 else 0.0)
    bounds = [
        (None if not np.isfinite(lo) else lo - loosen, None if not np.isfinite(hi) else hi + loosen)
        for lo, hi in zip(p["x_lo"].ravel(), p["x_hi"].ravel(), strict=True)
    ] + list(zip(p["u_lo"].ravel(), p["u_hi"].ravel(), strict=True))
    ub, ub_rhs = [], []
    for k in range(N):
        for r in range(p["ra"].shape[1]):
            row = np.zeros(nz)
            row[4 * k], row[4 * k + 2] = p["ra"][k, r]
            ub.append(row)
            ub_rhs.append(p["rb"][k, r] + loosen)
    for c, b in p["rows"]:
        row = np.zeros(nz)
        row[4 * (N - 1)], row[4 * (N - 1) + 1] = 1.0, c
        ub.append(row)
        ub_rhs.append(b + loosen)
    result = linprog(np.zeros(nz), A_ub=np.array(ub) if ub else None, b_ub=ub_rhs or None, A_eq=np.array(eq),
                     b_eq=rhs, bounds=bounds, method="highs")  # fmt: skip
    return result.status == 0


def _certificate(p: dict, margin: float, region_margin: float) -> int:
    code, _ = point_mass_certificate(p["x0"], A, B, p["x_lo"], p["x_hi"], p["u_lo"], p["u_hi"], p["ra"], p["rb"],
                                     p["rows"], margin, region_margin)  # fmt: skip
    return int(code)


@pytest.mark.parametrize("regions, rows", [(False, False), (False, True), (True, True)])
def test_a_refused_qp_is_infeasible_for_the_lp_solver_too(regions: bool, rows: bool) -> None:
    """Soundness: whenever the certificate refuses a QP, HiGHS finds even the loosened
    constraints infeasible; and it refuses a good share of those HiGHS finds infeasible."""
    rng = np.random.default_rng(7)
    refused = infeasible = 0
    for _ in range(150):
        p = _problem(rng, regions, rows)
        code = _certificate(p, 2e-3, REGION_MARGIN)
        if code:
            refused += 1
            assert not _lp_feasible(p, loosen=1e-3), code
        infeasible += not _lp_feasible(p)
    assert refused >= 10 and infeasible >= refused
    if not regions:  # the two axes alone: the test is exact
        assert refused >= 0.9 * infeasible


def test_bounds_alone_are_decided_exactly() -> None:
    """Without regions the axes are independent and each reach polygon is exact: with no
    margin the certificate and HiGHS agree on every instance clear of the boundary."""
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(150):
        p = _problem(rng, regions=False, rows=True)
        tight, loose = _lp_feasible(p, loosen=-1e-4), _lp_feasible(p, loosen=1e-4)
        if tight != loose:
            continue  # on the boundary: either verdict is right
        checked += 1
        assert bool(_certificate(p, 0.0, 0.0)) == (not loose)
    assert checked >= 100


def test_every_qp_the_planner_refuses_by_certificate_osqp_rejects_too(monkeypatch: pytest.MonkeyPatch) -> None:
    """Eight TVs around the point mass (bench_planner's traffic), certificate on: every FMPC
    the certificate refuses is solved again without it, from the same state and guess, and
    OSQP with the verification finds no solution either."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
    import bench_planner

    refused = []
    solve = mpc.GridMPC.solve

    def checked(self, x0, regions, d_ref, v_ref, guess, terminal=None, rng=None, rear_bound=None):
        result = solve(self, x0, regions, d_ref, v_ref, guess, terminal, rng, rear_bound)
        if result.reason.startswith("certified infeasible"):
            self.settings = replace(self.settings, infeasibility_certificate=False)
            try:
                again = solve(self, x0, regions, d_ref, v_ref, guess, terminal, rng, rear_bound)
            finally:
                self.settings = replace(self.settings, infeasibility_certificate=True)
            refused.append(again.reason)
            assert not again.feasible
        return result

    init = mpc.GridMPC.__init__

    def certified(self, model, horizon, weights, solver, heading_pad=0.0):
        init(self, model, horizon, weights, replace(solver, infeasibility_certificate=True), heading_pad)

    monkeypatch.setattr(mpc.GridMPC, "solve", checked)
    monkeypatch.setattr(mpc.GridMPC, "__init__", certified)
    for seed in range(2):
        bench_planner.drive("point_mass", 8, seed)
    assert len(refused) >= 3, refused
