"""A cheap certificate that a point-mass MPC's QP has no solution, checked before OSQP.

OSQP proves a QP infeasible only after hundreds to thousands of iterations: with 8 TVs
around the point mass, 44 of its QPs in 480 steps ran 300-4,000 iterations each, two
fifths of its solver time, to say so. Most are infeasible for a reason plane geometry
sees: the EV cannot bring its lateral motion into the lane band in time, cannot slow down
enough to reach the terminal set's stopping rows (eq. 3.19), or cannot be inside one
step's region (eq. 2.14g), whatever it does.

The argument (point mass, eq. 2.3: s and d are decoupled double integrators). Along one
axis, the states (p, v) reachable at step k while keeping every bound of steps 1..k form
a convex polygon: P_{k+1} = (A P_k + B [u_lo, u_hi]) cut by the bounds of step k + 1 (on
the s axis at N also by the stopping rows s_N + c_j v_N <= b_j). If a polygon is empty,
no input sequence satisfies that axis' constraints: the QP is infeasible. Otherwise the
EV's position at step k lies in the rectangle of the two polygons' projections (the axes
are independent), and if no point of that rectangle is inside step k's region, the QP is
infeasible too. The converse does not hold (each step's region is tested alone), so a QP
the certificate lets through still goes to OSQP, which decides it.

Every bound is loosened first, so that the verdict stays the one OSQP and the solution's
verification would reach: the state and input bounds and the stopping rows by twice
the verification's ``constraint_tolerance`` (a sequence within the tolerance of each lies
inside the loosened polygons, so if they are empty, every sequence fails the
verification, whatever OSQP returns); the regions by :data:`REGION_MARGIN`, since the QP's
regions hold a padded footprint that the verification does not (there the certificate
relies on OSQP: a QP infeasible by that much has no "solved (inaccurate)" answer).
"""

from __future__ import annotations

import numpy as np
from numba import njit

REGION_MARGIN = 0.05
"""How far [m] the regions are loosened before the certificate may refuse a QP on them:
ten times OSQP's primal residual tolerance for a "solved (inaccurate)" answer at our
eps_abs = eps_rel = 1e-5 and positions of ~100 m (about 0.015)."""

REASONS = (
    "",
    "lateral motion cannot keep its bounds by step {step}",
    "longitudinal motion cannot keep its bounds by step {step}",
    "the terminal set is out of reach",
    "the region of step {step} is out of reach",
)
"""What the codes of :func:`point_mass_certificate` mean ('' : no certificate)."""

_CAPACITY = 256
"""Vertices a polygon may hold (a reach polygon after 12 steps has a few dozen); a larger
one ends the test without a verdict."""


@njit(cache=True)
def _cut(xs, ys, m, a, b, c, ox, oy):
    """The convex polygon (xs, ys)[:m] cut to a x + b y <= c (one Sutherland-Hodgman edge),
    written to (ox, oy); its vertex count (c = inf: copied)."""
    if not np.isfinite(c):
        ox[:m], oy[:m] = xs[:m], ys[:m]
        return m
    h = 0
    for i in range(m):
        j = (i + 1) % m
        fi = a * xs[i] + b * ys[i] - c
        fj = a * xs[j] + b * ys[j] - c
        if fi <= 0.0:
            ox[h], oy[h] = xs[i], ys[i]
            h += 1
        if m > 1 and ((fi < 0.0 < fj) or (fj < 0.0 < fi)):
            t = fi / (fi - fj)
            ox[h], oy[h] = xs[i] + t * (xs[j] - xs[i]), ys[i] + t * (ys[j] - ys[i])
            h += 1
    return h


@njit(cache=True)
def _step(xs, ys, m, a01, b0, b1, u_lo, u_hi, ox, oy):
    """A P + B [u_lo, u_hi] of one axis (p+ = p + a01 v + b0 u, v+ = v + b1 u) for a convex
    counter-clockwise P (the shear keeps both), written to (ox, oy); its vertex count. The
    sum with the segment w = B (u_hi - u_lo) shifts by w the chain of P that faces w: the
    vertices from the lowest to the highest along w's left normal."""
    wx, wy = b0 * (u_hi - u_lo), b1 * (u_hi - u_lo)
    low = high = 0
    f_low = f_high = 0.0
    for i in range(m):
        x = xs[i] + a01 * ys[i] + b0 * u_lo
        y = ys[i] + b1 * u_lo
        xs[i], ys[i] = x, y
        f = wx * y - wy * x  # along the left normal (-wy, wx)
        if i == 0 or f < f_low:
            low, f_low = i, f
        if i == 0 or f > f_high:
            high, f_high = i, f
    if m == 1:
        ox[0], oy[0], ox[1], oy[1] = xs[0], ys[0], xs[0] + wx, ys[0] + wy
        return 2
    h = 0
    ox[h], oy[h] = xs[low], ys[low]
    h += 1
    j = low
    while True:  # the chain facing w, shifted
        ox[h], oy[h] = xs[j] + wx, ys[j] + wy
        h += 1
        if j == high:
            break
        j = (j + 1) % m
    j = high
    while True:  # the chain back, as it was
        ox[h], oy[h] = xs[j], ys[j]
        h += 1
        j = (j + 1) % m
        if j == low:
            break
    return h


@njit(cache=True)
def _axis_reach(p0, v0, a01, b0, b1, u_lo, u_hi, p_lo, p_hi, v_lo, v_hi, rows, margin, low, high, work):
    """Propagate one axis' reach polygon over the horizon (see the module docstring),
    recording each step's position range in ``low`` / ``high``. Returns (k, by_rows): the
    first step whose polygon is empty (by_rows: emptied by the stopping rows at N), or
    (-1, False) if none is; (-2, False) if a polygon outgrew the buffers (no verdict)."""
    n = u_lo.shape[0]
    ax, ay, bx, by = work[0], work[1], work[2], work[3]
    ax[0], ay[0] = p0, v0
    m = 1
    for k in range(n):
        if 2 * m + 8 > ax.shape[0]:
            return -2, False
        m = _step(ax, ay, m, a01, b0, b1, u_lo[k], u_hi[k], bx, by)
        m = _cut(bx, by, m, 1.0, 0.0, p_hi[k] + margin, ax, ay)
        m = _cut(ax, ay, m, -1.0, 0.0, -p_lo[k] + margin, bx, by)
        m = _cut(bx, by, m, 0.0, 1.0, v_hi[k] + margin, ax, ay)
        m = _cut(ax, ay, m, 0.0, -1.0, -v_lo[k] + margin, bx, by)
        ax[:m], ay[:m] = bx[:m], by[:m]
        if m == 0:
            return k, False
        if k == n - 1:
            for j in range(rows.shape[0]):
                m = _cut(ax, ay, m, 1.0, rows[j, 0], rows[j, 1] + margin, bx, by)
                ax[:m], ay[:m] = bx[:m], by[:m]
                if m == 0:
                    return k, True
        low[k], high[k] = ax[:m].min(), ax[:m].max()
    return -1, False


@njit(cache=True)
def point_mass_certificate(x0, a, b, x_lo, x_hi, u_lo, u_hi, region_a, region_b, rows, margin, region_margin):
    """(code, step) proving the point-mass QP infeasible, (0, 0) if this test cannot.

    Args: the QP's own numbers, in the EV-relative frame the MPC solves in: x0 (4,)
    [s, v_s, d, v_d]; a, b the double integrator (eq. 2.3); x_lo, x_hi (N, 4) bounds on
    x_1..x_N; u_lo, u_hi (N, 2); region_a (N, R, 2), region_b (N, R) the half-spaces
    a . [s_k, d_k] <= b with the footprint already taken off; rows (m, 2) the terminal rows
    (c_j, b_j) of s_N + c_j v_N <= b_j; margin [m, m/s] loosens the bounds and rows,
    region_margin [m] the regions.
    """
    n = x_lo.shape[0]
    work = np.empty((4, _CAPACITY))
    d_low, d_high, s_low, s_high = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    no_rows = np.zeros((0, 2))
    k, _ = _axis_reach(x0[2], x0[3], a[2, 3], b[2, 1], b[3, 1], u_lo[:, 1], u_hi[:, 1], x_lo[:, 2], x_hi[:, 2],
                       x_lo[:, 3], x_hi[:, 3], no_rows, margin, d_low, d_high, work)  # fmt: skip
    if k == -2:
        return 0, 0
    if k >= 0:
        return 1, k
    k, by_rows = _axis_reach(x0[0], x0[1], a[0, 1], b[0, 0], b[1, 0], u_lo[:, 0], u_hi[:, 0], x_lo[:, 0],
                             x_hi[:, 0], x_lo[:, 1], x_hi[:, 1], rows, margin, s_low, s_high, work)  # fmt: skip
    if k == -2:
        return 0, 0
    if k >= 0:
        return (3 if by_rows else 2), k
    # where the EV can be at step k: the rectangle of the two axes' reach, cut by its region
    rx, ry, tx, ty = work[0], work[1], work[2], work[3]
    for k in range(n):
        rx[0], rx[1], rx[2], rx[3] = s_low[k], s_high[k], s_high[k], s_low[k]
        ry[0], ry[1], ry[2], ry[3] = d_low[k], d_low[k], d_high[k], d_high[k]
        m = 4
        for r in range(region_a.shape[1]):
            m = _cut(rx, ry, m, region_a[k, r, 0], region_a[k, r, 1], region_b[k, r] + region_margin, tx, ty)
            rx[:m], ry[:m] = tx[:m], ty[:m]
            if m == 0:
                return 4, k
    return 0, 0
