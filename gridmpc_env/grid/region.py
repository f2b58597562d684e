"""Admissible convex regions from a binary grid (thesis 3.4.2) and their half-spaces.

For every prediction step h, around the EV's predicted position (s_h, d_h):

1. The rear column lies ``rear_margin`` behind the EV's rear, the front column
   ``reach`` ahead of its front (DESIGN.md section 4, note 1: a front column at the
   full detection range is blocked by any TV ahead). The rear corners c_r1, c_r2 are
   the cells of the EV's rear-right and rear-left corners in the rear column; C_range
   is the free cells of the front column.
2. A front cell joins C_free when the Bresenham lines from both rear corners to it are
   free (lines always run from the rear cell to the front cell, so ties are
   deterministic).
3. e1, e2 are the lowest and highest cell of the run of C_free that holds the EV's
   row (or the run nearest to it); m1, m2 start at the rear corners.
4. / 5. m1 moves down (to the right) and m2 up (to the left) along the rear column for
   as long as their lines to e1 and e2 stay free, at most to the road edge.
6. The vertices h1..h4 are the outer edges of the cells m1, e1, e2, m2: a trapezoid
   with vertical sides, convex by construction.

Choices the thesis leaves open, made here and tested:
- The thesis checks lines only, so a thin obstacle could still poke into the
  trapezoid between them. Every region is therefore verified against every occupied
  cell (separating-axis test of the polygon against the cell's rectangle). If the
  trapezoid touches one, m1/m2 fall back to the rear corners; if it still does, the
  region becomes the largest rectangle of fully free rows across the columns from
  rear to front that holds the EV's corner rows. No region exists (``valid`` False)
  when the EV's own rows are blocked.
- Regions must contain the EV's predicted cell; a trapezoid that does not (its free
  front run lies beside the EV) is replaced by the rectangle as well.
- The EV footprint is handled by :meth:`Regions.centre_b`: the EV's centre must lie in
  the region shrunk by its half-dimensions, so all four corners lie inside.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from gridmpc_env.grid.bresenham import lines_free
from gridmpc_env.grid.geometry import GridStrips, GridWindow

_EPS = 1e-9


class Regions(NamedTuple):
    """One convex region per prediction step; A [s, d]^T <= b describes it."""

    valid: np.ndarray
    """Whether step h has a region, shape (H,)."""
    vertices: np.ndarray
    """Counter-clockwise vertices [s, d] (rear-right, front-right, front-left, rear-left), (H, 4, 2)."""
    a: np.ndarray
    """Outward unit normals of the edges, shape (H, 4, 2)."""
    b: np.ndarray
    """Offsets, shape (H, 4): the region is {x : a x <= b}."""
    kind: np.ndarray
    """How step h's region was built: 'thesis', 'corners', 'rectangle' or 'none', shape (H,)."""

    def centre_b(self, half_length: float, half_width: float) -> np.ndarray:
        """Offsets b' such that a x <= b' keeps a footprint of these half-dimensions inside."""
        return self.b - np.abs(self.a) @ np.array([half_length, half_width])

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Whether each point [s, d] (shape (H, P, 2)) lies in its step's region, (H, P)."""
        lhs = np.einsum("hkc,hpc->hpk", self.a, points)
        return np.all(lhs <= self.b[:, None, :] + _EPS, axis=-1) & self.valid[:, None]


def half_spaces(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit outward normals and offsets of a counter-clockwise polygon, (..., k, 2), (..., k)."""
    edge = np.roll(vertices, -1, axis=-2) - vertices
    normal = np.stack([edge[..., 1], -edge[..., 0]], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    return normal, np.einsum("...kc,...kc->...k", normal, vertices)


def region_strips(
    ev_s: np.ndarray,
    ev_length: float,
    reach: np.ndarray | float,
    rear_margin: float,
    cell_s: float,
    cell_d: float,
    n_d: int,
    j0: int = 0,
) -> GridStrips:
    """The strips :func:`admissible_regions` needs: per step, from the rear column to the
    front column around the EV's predicted centre ``ev_s`` (H,)."""
    ev_s = np.asarray(ev_s, dtype=float)
    reach = np.broadcast_to(np.asarray(reach, dtype=float), ev_s.shape)
    rear = np.floor((ev_s - ev_length / 2 - rear_margin) / cell_s + _EPS).astype(np.int64)
    front = np.floor((ev_s + ev_length / 2 + reach) / cell_s + _EPS).astype(np.int64)
    return GridStrips(rear, j0, int((front - rear).max(initial=0)) + 1, n_d, cell_s, cell_d)


def admissible_regions(
    occupied: np.ndarray,
    grid: GridWindow | GridStrips,
    ev_s: np.ndarray,
    ev_d: np.ndarray,
    ev_length: float,
    ev_width: float,
    reach: np.ndarray | float,
    rear_margin: float = 1.0,
) -> Regions:
    """Admissible convex region per step around the EV's predicted positions.

    Args:
        occupied: binary grids (True = inadmissible), shape (H, n_s, n_d) on ``grid``
            (a window shared by all steps, or one strip per step, see :func:`region_strips`).
        grid: the cells ``occupied`` covers.
        ev_s, ev_d: the EV's predicted centre per step [m], shape (H,).
        ev_length, ev_width: EV dimensions [m].
        reach: distance of the front column ahead of the EV's front [m], scalar or (H,);
            typically one step of travel plus a margin.
        rear_margin: distance of the rear column behind the EV's rear [m].
    """
    occupied = np.asarray(occupied, dtype=bool)
    n_h, n_s, n_d = occupied.shape
    strips = GridStrips.of_window(grid, n_h) if isinstance(grid, GridWindow) else grid
    free = ~occupied
    ev_s = np.broadcast_to(np.asarray(ev_s, dtype=float), (n_h,))
    ev_d = np.broadcast_to(np.asarray(ev_d, dtype=float), (n_h,))
    reach = np.broadcast_to(np.asarray(reach, dtype=float), (n_h,))
    steps = np.arange(n_h)
    rows = np.arange(n_d)
    s0 = strips.s0()

    def col(s: np.ndarray) -> np.ndarray:  # local column of s in each step's strip
        return np.clip(np.floor((s - s0) / strips.cell_s + _EPS).astype(np.int64), 0, n_s - 1)

    def row(d: np.ndarray) -> np.ndarray:
        return np.clip(np.floor((d - strips.d0) / strips.cell_d + _EPS).astype(np.int64), 0, n_d - 1)

    i_rear = col(ev_s - ev_length / 2 - rear_margin)
    i_front = col(ev_s + ev_length / 2 + reach)
    i_ev, i_ev0, i_ev1 = col(ev_s), col(ev_s - ev_length / 2 + _EPS), col(ev_s + ev_length / 2 - _EPS)
    j_r1, j_r2, j_ev = row(ev_d - ev_width / 2 + _EPS), row(ev_d + ev_width / 2 - _EPS), row(ev_d)

    # Step 2: C_free, the front cells both rear corners see (lines drawn rear -> front).
    corners = np.stack([np.stack([i_rear, j_r1], -1), np.stack([i_rear, j_r2], -1)], axis=1)  # (H, 2, 2)
    front_cells = np.stack(np.broadcast_arrays(i_front[:, None], rows[None, :]), -1)  # (H, n_d, 2)
    seen = lines_free(free, steps[:, None, None], corners[:, :, None, :], front_cells[:, None])
    c_free = np.asarray(seen.all(axis=1))
    has_front = np.asarray(c_free.any(axis=1))

    # Step 3: the run of C_free holding (or nearest to) the EV's row.
    e1, e2 = _run_around(c_free, j_ev)

    # Steps 4-5: slide m1 down and m2 up the rear column while they see e1 and e2.
    rear_cells = np.stack(np.broadcast_arrays(i_rear[:, None], rows[None, :]), -1)  # (H, n_d, 2)
    ends = np.stack([np.stack([i_front, e1], -1), np.stack([i_front, e2], -1)], axis=1)  # (H, 2, 2)
    sees_both = np.asarray(lines_free(free, steps[:, None, None], rear_cells[:, :, None, :], ends[:, None]).all(-1))
    m1, _ = _run_around(sees_both, j_r1, anchored=True)
    _, m2 = _run_around(sees_both, j_r2, anchored=True)

    # Step 6: the trapezoid over the outer edges of m1, e1, e2, m2.
    s_rear = s0 + i_rear * strips.cell_s
    s_front = s0 + (i_front + 1) * strips.cell_s
    vertices = _trapezoid(strips, s_rear, s_front, m1, e1, e2, m2)
    a, b = half_spaces(vertices)
    centre = np.stack([s0 + (i_ev + 0.5) * strips.cell_s, strips.d0 + (j_ev + 0.5) * strips.cell_d], -1)
    kind = np.where(has_front, "thesis", "none").astype(object)
    valid = has_front.copy()

    ok = _clear(occupied, strips, a, b, i_rear, i_front) & _inside(a, b, centre)
    for h in np.flatnonzero(~ok & free[steps, i_ev, j_ev]):  # repair only the steps that need it
        found = _repair(
            occupied[h],
            strips,
            s0[h],
            (i_rear[h], i_front[h]),
            (i_ev0[h], i_ev1[h]),
            (j_r1[h], j_r2[h]),
            (m1[h], e1[h], e2[h], m2[h]) if has_front[h] else None,
            centre[h],
        )
        if found is None:
            valid[h], kind[h] = False, "none"
        else:
            vertices[h], kind[h] = found
            a[h], b[h] = half_spaces(vertices[h])
            valid[h] = True
    valid &= free[steps, i_ev, j_ev]  # the EV's own cell must be free for any region to exist
    kind[~valid] = "none"
    return Regions(valid, vertices, a, b, kind.astype(str))


def _repair(occupied_h, strips, s0, cols, ev_cols, corner_rows, rows, centre):
    """Fix a step whose trapezoid touches an occupied cell or misses the EV's cell: pull in
    its lower / upper edge a row at a time on the side of the offending cells (at most 4
    times), then try the rear corners as m1 / m2, then the free rectangle.
    Returns (vertices, kind) or None."""
    i_rear, i_front = cols
    s_rear = s0 + i_rear * strips.cell_s
    s_front = s0 + (i_front + 1) * strips.cell_s

    def check(vertices: np.ndarray) -> tuple[bool, bool, bool]:
        ah, bh = half_spaces(vertices)
        clear, below, above = _clearance(occupied_h, strips, s0, ah, bh, i_rear, i_front)
        inside = bool(np.all(ah @ centre <= bh + _EPS))
        return clear and inside, below, above

    if rows is not None:
        m1, e1, e2, m2 = rows
        for _ in range(4):
            vertices = _trapezoid(strips, s_rear, s_front, m1, e1, e2, m2)
            ok, below, above = check(vertices)
            if ok:
                return vertices, "thesis"
            if not (below or above):
                break  # clear of cells but beside the EV: pulling edges in cannot help
            if below:
                e1, m1 = e1 + 1, min(m1 + 1, corner_rows[0])
            if above:
                e2, m2 = e2 - 1, max(m2 - 1, corner_rows[1])
            if e1 > e2:
                break
        corners = _trapezoid(strips, s_rear, s_front, corner_rows[0], rows[1], rows[2], corner_rows[1])
        if check(corners)[0]:
            return corners, "corners"
    rect = _rectangle(occupied_h, strips, s0, cols, ev_cols, corner_rows)
    if rect is not None and check(rect)[0]:
        return rect, "rectangle"
    return None


def _rectangle(occupied_h, strips, s0, cols, ev_cols, corner_rows) -> np.ndarray | None:
    """A rectangle of free cells around the EV's footprint, or None if that is blocked.

    Its columns run from the EV's footprint back to the rear column and forward to the
    front column, each stopping before the first column blocked in the EV's rows; its
    rows are then the widest run of rows free over those columns that holds the EV's rows.
    """
    (i_rear, i_front), (i_ev_rear, i_ev_front), (j_r1, j_r2) = cols, ev_cols, corner_rows
    blocked = occupied_h[:, j_r1 : j_r2 + 1].any(axis=1)  # per column: blocked in the EV's rows
    if blocked[i_ev_rear : i_ev_front + 1].any():
        return None
    ahead = np.flatnonzero(blocked[i_ev_front + 1 : i_front + 1])
    behind = np.flatnonzero(blocked[i_rear:i_ev_rear])
    front = i_ev_front + ahead[0] if ahead.size else i_front
    rear = i_rear + behind[-1] + 1 if behind.size else i_rear
    rows_free = ~occupied_h[rear : front + 1].any(axis=0)
    low, high = _run_around(rows_free[None], np.array([j_r1]), anchored=True)
    s_rear, s_front = s0 + rear * strips.cell_s, s0 + (front + 1) * strips.cell_s
    return _trapezoid(strips, s_rear, s_front, low[0], low[0], high[0], high[0])


def _run_around(mask: np.ndarray, anchor: np.ndarray, anchored: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest index of the True run of each row of ``mask`` (H, n) holding
    ``anchor`` (H,); without ``anchored``, the nearest run if the anchor is False."""
    n_h, n = mask.shape
    idx = np.arange(n)
    if not anchored:
        distance = np.where(mask, np.abs(idx - anchor[:, None]), n + 1)
        anchor = np.where(mask[np.arange(n_h), anchor], anchor, distance.argmin(axis=1))
    last_blocked = np.maximum.accumulate(np.where(mask, -1, idx), axis=1)
    next_blocked = np.minimum.accumulate(np.where(mask, n, idx)[:, ::-1], axis=1)[:, ::-1]
    rows = np.arange(n_h)
    low = last_blocked[rows, anchor] + 1
    high = next_blocked[rows, anchor] - 1
    return np.minimum(low, anchor), np.maximum(high, anchor)


def _trapezoid(strips, s_rear, s_front, m1, e1, e2, m2) -> np.ndarray:
    """Vertices (rear-right, front-right, front-left, rear-left) on the outer cell edges."""
    d0, c = strips.d0, strips.cell_d
    return np.stack(
        [
            np.stack(np.broadcast_arrays(s_rear, d0 + np.asarray(m1) * c), -1),
            np.stack(np.broadcast_arrays(s_front, d0 + np.asarray(e1) * c), -1),
            np.stack(np.broadcast_arrays(s_front, d0 + (np.asarray(e2) + 1) * c), -1),
            np.stack(np.broadcast_arrays(s_rear, d0 + (np.asarray(m2) + 1) * c), -1),
        ],
        axis=-2,
    ).astype(float)


def _clear(occupied, strips, a, b, i_rear, i_front) -> np.ndarray:
    """Per step: no occupied cell between the rear and the front column overlaps the
    polygon (separating axes: the polygon's edge normals; its vertical edges lie on the
    column borders and its extent in d on row borders)."""
    h, i, j = np.nonzero(occupied)
    keep = (i >= i_rear[h]) & (i <= i_front[h])
    h, i, j = h[keep], i[keep], j[keep]
    clear = np.ones(occupied.shape[0], dtype=bool)
    if h.size == 0:
        return clear
    cs = strips.s0()[h] + (i + 0.5) * strips.cell_s
    cd = strips.d0 + (j + 0.5) * strips.cell_d
    reach = np.abs(a) @ np.array([strips.cell_s / 2, strips.cell_d / 2])  # (H, 4)
    proj = a[h, :, 0] * cs[:, None] + a[h, :, 1] * cd[:, None]
    hit = ~np.any(proj - reach[h] >= b[h] - _EPS, axis=1)
    clear[h[hit]] = False
    return clear


def _clearance(occupied_h, strips, s0, a, b, i_rear, i_front) -> tuple[bool, bool, bool]:
    """Whether the trapezoid (a, b) is clear of occupied cells in columns [i_rear, i_front],
    and whether an offending cell is nearest to its lower edge / its upper edge."""
    ii, jj = np.nonzero(occupied_h[i_rear : i_front + 1])
    if ii.size == 0:
        return True, False, False
    cs = s0 + (i_rear + ii + 0.5) * strips.cell_s
    cd = strips.d0 + (jj + 0.5) * strips.cell_d
    reach = np.abs(a) @ np.array([strips.cell_s / 2, strips.cell_d / 2])
    margin = a[None, :, 0] * cs[:, None] + a[None, :, 1] * cd[:, None] - reach - b  # >= 0: edge separates
    hit = ~np.any(margin >= -_EPS, axis=1)
    if not hit.any():
        return True, False, False
    lower = margin[hit, 0] >= margin[hit, 2]  # edge 0 runs along the bottom, edge 2 along the top
    return False, bool(lower.any()), bool((~lower).any())


def _inside(a: np.ndarray, b: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Whether point h (H, 2) lies in polygon h."""
    return np.all(np.einsum("hkc,hc->hk", a, points) <= b + _EPS, axis=-1)
