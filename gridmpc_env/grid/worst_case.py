"""Worst-case TV occupancy for the FMPC (thesis 3.3, eq. 3.14-3.18).

Because the TV model decouples, the reachable set of the CoG at every step is a box:
its upper corner comes from the worst initial state xi_hat + w_max driven by u_max,
its lower corner from xi_hat - w_max driven by u_min (the thesis' four worst initial
states pair these per axis). Each extreme trajectory respects the velocity limits the
env enforces, and both the position and the velocity update are monotone in the
previous velocity, so every admissible trajectory stays between them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from gridmpc_env.grid.geometry import GridStrips, GridWindow
from gridmpc_env.grid.occupancy_kernel import worst_case_strips

if TYPE_CHECKING:  # tv_model imports config, which imports this package
    from gridmpc_env.tv_model import TVDynamics


def reachable_boxes(
    states: np.ndarray, dynamics: TVDynamics, horizon: int, w_max: np.ndarray | None = None
) -> np.ndarray:
    """Box of every TV's reachable CoG per step (eq. 3.14-3.15).

    Args:
        states: observed TV states [s, v_s, d, v_d], shape (n, 4).
        dynamics: the TV model with its bounds (thesis Assumption 5).
        horizon: number of steps H.
        w_max: worst measurement error on [s, v_s, d, v_d] (eq. 3.15); zeros if None.

    Returns:
        Shape (n, H + 1, 2, 2): ``[..., 0, :]`` = (s_min, s_max), ``[..., 1, :]`` = (d_min, d_max).
    """
    return boxes_from_extremes(*extreme_trajectories(states, dynamics, horizon, w_max))


def extreme_starts(states: np.ndarray, dynamics: TVDynamics, w_max: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Start states and accelerations of the upper and lower extreme trajectories, (2n, 4), (2n, 2)."""
    w = np.zeros(4) if w_max is None else np.asarray(w_max, dtype=float)
    n = states.shape[0]
    starts = np.concatenate([states + w, states - w])
    accel = np.concatenate([np.tile(dynamics.u_max, (n, 1)), np.tile(dynamics.u_min, (n, 1))])
    return starts, accel


def extreme_trajectories(
    states: np.ndarray, dynamics: TVDynamics, horizon: int, w_max: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Upper and lower extreme trajectories (u_max from xi + w_max, u_min from xi - w_max,
    velocity limits respected), each (n, H + 1, 4)."""
    starts, accel = extreme_starts(states, dynamics, w_max)
    both = dynamics.rollout(starts, horizon, bias=accel)
    n = states.shape[0]
    return both[:n], both[n:]


def boxes_from_extremes(upper: np.ndarray, lower: np.ndarray) -> np.ndarray:
    """(n, H + 1, 2, 2) boxes [[s_min, s_max], [d_min, d_max]] from the extreme trajectories."""
    return np.stack([lower[..., [0, 2]], upper[..., [0, 2]]], axis=-1)


def across_steps(boxes: np.ndarray, pad: float) -> np.ndarray:
    """Boxes (n, H + 2, 2, 2) of steps 0..H+1 -> (n, H, 2, 2) for steps 1..H that span across
    the road all a TV may cover between the step before and the step after, widened by ``pad``
    on both sides; along the road they stay the step's own.

    Between two samples a TV's reach [d_min(t), d_max(t)] stays inside the hull of its ends
    (d_min is concave in t, d_max convex: braking toward and accelerating toward the bounds),
    so this box holds the TV at every instant of both neighbouring intervals. An EV whose side
    moves at most ``pad`` in an interval and is clear of it across the road at one end is
    clear across the road throughout; clear along the road at both ends (on the same side), it
    is clear along the road throughout (to the millimetres of the two bodies' different
    accelerations over one step). Either way no corner is cut between the samples."""
    d_lo = np.minimum(np.minimum(boxes[:, :-2, 1, 0], boxes[:, 1:-1, 1, 0]), boxes[:, 2:, 1, 0]) - pad
    d_hi = np.maximum(np.maximum(boxes[:, :-2, 1, 1], boxes[:, 1:-1, 1, 1]), boxes[:, 2:, 1, 1]) + pad
    out = boxes[:, 1:-1].copy()
    out[:, :, 1, 0], out[:, :, 1, 1] = d_lo, d_hi
    return out


def worst_case_grid(
    grid: GridWindow | GridStrips, boxes: np.ndarray, lengths: np.ndarray, widths: np.ndarray
) -> np.ndarray:
    """Binary grid per step (eq. 3.17-3.18): a cell is occupied if it touches any TV's
    reachable box extended by half the TV's dimensions (Fig. 3.5). Shape (H + 1, n_s, n_d);
    on :class:`GridStrips`, one strip per step."""
    n_steps = boxes.shape[1]
    if boxes.shape[0] == 0:
        return np.zeros((n_steps, grid.n_s, grid.n_d), dtype=bool)
    half_l = np.asarray(lengths, dtype=float)[:, None] / 2
    half_w = np.asarray(widths, dtype=float)[:, None] / 2
    s_lo, s_hi = boxes[..., 0, 0] - half_l, boxes[..., 0, 1] + half_l
    d_lo, d_hi = boxes[..., 1, 0] - half_w, boxes[..., 1, 1] + half_w
    if isinstance(grid, GridStrips):  # the planner's case, compiled: the same comparisons
        return worst_case_strips(np.asarray(grid.col0, dtype=np.int64), grid.n_s, float(grid.cell_s), grid.d_edges(),
                                 s_lo, s_hi, d_lo, d_hi)  # fmt: skip
    s_edges, d_edges = grid.s_edges(), grid.d_edges()
    # Touching counts as occupied: the failsafe must over-approximate.
    hit_s = (s_edges[..., :-1] <= s_hi[..., None]) & (s_edges[..., 1:] >= s_lo[..., None])  # (n, H+1, n_s)
    hit_d = (d_edges[:-1] <= d_hi[..., None]) & (d_edges[1:] >= d_lo[..., None])  # (n, H+1, n_d)
    # OR over TVs of outer products = a positive count in one batched matrix product.
    counts = np.matmul(hit_s.transpose(1, 2, 0).astype(np.float32), hit_d.transpose(1, 0, 2).astype(np.float32))
    return counts > 0


def first_overlap(
    occupied: np.ndarray, strips: GridStrips, s: np.ndarray, d: np.ndarray, half_s: np.ndarray, half_d: np.ndarray
) -> int:
    """The first step whose EV box (centre s, d; half extents along and across the road)
    overlaps an occupied cell of its strip, or leaves the strip (cells not computed are not
    known free); -1 if none. ``occupied`` (H, n_s, n_d) on ``strips``, one row of s, d, half_s,
    half_d per step: the certificate of eq. 3.17-3.18 itself, not its convex inner
    approximation (the admissible regions, which the FMPC needs to be a QP, not a check)."""
    s_lo = (np.asarray(s) - half_s - strips.s0()) / strips.cell_s
    s_hi = (np.asarray(s) + half_s - strips.s0()) / strips.cell_s
    d_lo = (np.asarray(d) - half_d - strips.d0) / strips.cell_d
    d_hi = (np.asarray(d) + half_d - strips.d0) / strips.cell_d
    # Cell i spans [i, i + 1) in these units: the box meets cells floor(lo) .. ceil(hi) - 1.
    i_lo, i_hi = np.floor(s_lo).astype(int), np.ceil(s_hi).astype(int) - 1
    j_lo, j_hi = np.floor(d_lo).astype(int), np.ceil(d_hi).astype(int) - 1
    for k in range(occupied.shape[0]):
        if i_lo[k] < 0 or j_lo[k] < 0 or i_hi[k] >= strips.n_s or j_hi[k] >= strips.n_d:
            return k
        if occupied[k, i_lo[k] : i_hi[k] + 1, j_lo[k] : j_hi[k] + 1].any():
            return k
    return -1
