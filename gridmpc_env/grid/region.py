"""Admissible convex regions from a binary grid (thesis 3.4.2) and their half-spaces.

For every prediction step h, around the EV's predicted position (s_h, d_h):

1. The rear column lies ``rear_margin`` behind the EV's rear, the front column
   ``reach`` ahead of its front (docs/architecture.md, Grid details, 1: a front column at the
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
6. The vertices h1..h4 are the centres of the cells m1, e1, e2, m2: a trapezoid with
   vertical sides, convex by construction.

Choices the thesis leaves open, made here and tested:
- Bresenham picks the cells nearest to a line, not all cells it crosses, and the thesis
  checks lines only, so a polygon edge can clip the corner of an occupied cell and a
  small obstacle could sit between the lines. Every region is therefore verified
  against every occupied cell (separating-axis test of the polygon against the cell's
  rectangle). A trapezoid that touches one has the offending lower and / or upper edge
  pulled in by up to REPAIR_ROWS rows; failing that, the region is the largest
  rectangle of free cells around the EV's cell (kind 'rectangle'). No region exists
  (``valid`` False) when the EV's own cell is occupied.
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
from gridmpc_env.grid.region_kernel import KIND_NAMES, regions_kernel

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
    """How step h's region was built: 'thesis', 'rectangle' or 'none', shape (H,)."""

    def centre_b(self, half_length: float, half_width: float) -> np.ndarray:
        """Offsets b' such that a x <= b' keeps a footprint of these half-dimensions inside."""
        return self.b - np.abs(self.a) @ np.array([half_length, half_width])


def half_spaces(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit outward normals and offsets of counter-clockwise polygons, (..., k, 2), (..., k);
    a zero-length edge gets a zero normal (and offset)."""
    edge = np.roll(vertices, -1, axis=-2) - vertices
    normal = np.stack([edge[..., 1], -edge[..., 0]], axis=-1)
    length = np.linalg.norm(normal, axis=-1, keepdims=True)
    normal = normal / np.where(length > 0, length, 1.0)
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
    compiled: bool = True,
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
        compiled: run steps 1-6, the check and the repair in the compiled kernel
            (:mod:`gridmpc_env.grid.region_kernel`, the same regions); False runs this
            module's batched numpy form, the kernel's reference.
    """
    occupied = np.asarray(occupied, dtype=bool)
    n_h, n_s, n_d = occupied.shape
    strips = GridStrips.of_window(grid, n_h) if isinstance(grid, GridWindow) else grid
    ev_s = np.broadcast_to(np.asarray(ev_s, dtype=float), (n_h,))
    ev_d = np.broadcast_to(np.asarray(ev_d, dtype=float), (n_h,))
    reach = np.broadcast_to(np.asarray(reach, dtype=float), (n_h,))
    s0 = strips.s0()
    if compiled:
        valid, vertices, a, b, code = regions_kernel(
            np.ascontiguousarray(occupied), s0.astype(float), np.ascontiguousarray(ev_s), np.ascontiguousarray(ev_d),
            np.ascontiguousarray(reach), float(ev_length), float(ev_width), float(rear_margin), float(strips.cell_s),
            float(strips.cell_d), float(strips.d0),
        )  # fmt: skip
        return Regions(valid, vertices, a, b, np.array(KIND_NAMES)[code])
    free = ~occupied
    steps = np.arange(n_h)
    rows = np.arange(n_d)

    def col(s: np.ndarray) -> np.ndarray:  # local column of s in each step's strip
        return np.clip(np.floor((s - s0) / strips.cell_s + _EPS).astype(np.int64), 0, n_s - 1)

    def row(d: np.ndarray) -> np.ndarray:
        return np.clip(np.floor((d - strips.d0) / strips.cell_d + _EPS).astype(np.int64), 0, n_d - 1)

    i_rear = col(ev_s - ev_length / 2 - rear_margin)
    i_front = col(ev_s + ev_length / 2 + reach)
    i_ev = col(ev_s)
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
    a, b = trapezoid_half_spaces(vertices)
    centre = np.stack([s0 + (i_ev + 0.5) * strips.cell_s, strips.d0 + (j_ev + 0.5) * strips.cell_d], -1)
    kind = np.where(has_front, "thesis", "none").astype(object)
    valid = has_front.copy()

    edges = boundary_cells(occupied)
    clear, low_hit, up_hit = _clear(edges, strips, steps, a, b, i_rear, i_front, sides=True)
    ok = clear & _inside(a, b, centre)
    bad = np.flatnonzero(~ok & free[steps, i_ev, j_ev])
    if bad.size:  # repair the steps whose trapezoid clips a cell or misses the EV
        fixed, fix_vertices, fix_kind = _repair(
            occupied, edges, strips, bad, (s_rear, s_front), (m1, e1, e2, m2), (j_r1, j_r2), has_front, centre,
            (i_rear, i_front, i_ev), (low_hit[bad], up_hit[bad]),
        )  # fmt: skip
        vertices[bad], kind[bad], valid[bad] = fix_vertices, fix_kind, fixed
        a[bad], b[bad] = trapezoid_half_spaces(fix_vertices)
    valid &= free[steps, i_ev, j_ev]  # the EV's own cell must be free for any region to exist
    kind[~valid] = "none"
    return Regions(valid, vertices, a, b, kind.astype(str))


REPAIR_ROWS = 2
"""A clipping trapezoid's lower / upper edge is pulled in by up to this many rows."""


def _repair(occupied, edges, strips, bad, s_edges, rows, corner_rows, has_front, centre, cols, sides):
    """Fix the steps ``bad`` whose trapezoid touches an occupied cell or misses the EV's
    cell, in batched stages: pull the offending edge(s) in by one row at a time (up to
    REPAIR_ROWS; m1 and m2 never past the EV's corner rows); failing that, the largest
    free rectangle around the EV's cell. Returns (valid, vertices, kind) for ``bad``."""
    m1, e1, e2, m2 = (x[bad].copy() for x in rows)
    j_r1, j_r2 = (x[bad] for x in corner_rows)
    s_rear, s_front = (x[bad] for x in s_edges)
    i_rear, i_front, i_ev = (x[bad] for x in cols)
    lower, upper = (x.copy() for x in sides)
    n = bad.size
    found = np.zeros(n, dtype=bool)
    vertices = np.zeros((n, 4, 2))
    kind = np.full(n, "none", dtype=object)
    todo = has_front[bad].copy()
    for _ in range(REPAIR_ROWS):
        m1 = np.where(todo & lower, np.minimum(m1 + 1, j_r1), m1)
        e1 = np.where(todo & lower, e1 + 1, e1)
        m2 = np.where(todo & upper, np.maximum(m2 - 1, j_r2), m2)
        e2 = np.where(todo & upper, e2 - 1, e2)
        todo &= e1 <= e2
        idx = np.flatnonzero(todo)
        if idx.size == 0:
            break
        cand = _trapezoid(strips, s_rear[idx], s_front[idx], m1[idx], e1[idx], e2[idx], m2[idx])
        ok, low_hit, up_hit = _check(edges, strips, bad[idx], cand, i_rear[idx], i_front[idx], centre[bad[idx]])
        vertices[idx[ok]], kind[idx[ok]], found[idx[ok]] = cand[ok], "thesis", True
        todo[idx[ok]] = False
        lower[idx], upper[idx] = low_hit, up_hit
        todo[idx] &= low_hit | up_hit  # beside the EV rather than clipping: pulling in cannot help
    idx = np.flatnonzero(~found)
    if idx.size:
        rect = _rectangles(occupied[bad[idx]], strips, bad[idx], i_rear[idx], i_front[idx], i_ev[idx],
                           (j_r1[idx], j_r2[idx]), centre[bad[idx]])  # fmt: skip
        if rect is not None:
            ok = _check(edges, strips, bad[idx], rect, i_rear[idx], i_front[idx], centre[bad[idx]])[0]
            vertices[idx[ok]], kind[idx[ok]], found[idx[ok]] = rect[ok], "rectangle", True
    return found, vertices, kind


def _check(edges, strips, h_of, vertices, i_rear, i_front, centre):
    """Batched: (clear and holding the EV's cell, clipped near the lower edge, ... upper edge)."""
    a, b = trapezoid_half_spaces(vertices)
    clear, low_hit, up_hit = _clear(edges, strips, h_of, a, b, i_rear, i_front, sides=True)
    return clear & _inside(a, b, centre), low_hit, up_hit


def _rectangles(occupied, strips, h_of, i_rear, i_front, i_ev, corner_rows, centre):
    """The largest free rectangle around each EV cell (batched), or None if no step has one.

    Columns: the run around the EV's column, within [i_rear, i_front], of columns free in
    the EV's corner rows (or, if the EV's own column is not, in its centre row). Rows:
    the widest run of rows free over those columns that holds the EV's centre row.
    """
    n, n_s, n_d = occupied.shape
    j_r1, j_r2 = corner_rows
    rows = np.arange(n_d)
    cols = np.arange(n_s)
    every = np.arange(n)
    j_ev = np.clip(np.floor((centre[:, 1] - strips.d0) / strips.cell_d).astype(np.int64), 0, n_d - 1)
    in_rows = (rows >= j_r1[:, None]) & (rows <= j_r2[:, None])
    ev_rows_free = ~(occupied & in_rows[:, None, :]).any(axis=2)  # (n, n_s)
    centre_free = ~occupied[every, :, j_ev]
    passable = np.where(ev_rows_free[every, i_ev][:, None], ev_rows_free, centre_free)
    passable &= (cols >= i_rear[:, None]) & (cols <= i_front[:, None])
    rear, front = _run_around(passable, i_ev, anchored=True)
    counts = np.concatenate([np.zeros((n, 1, n_d), dtype=np.int64), np.cumsum(occupied, axis=1)], axis=1)
    rows_free = (counts[every, front + 1] - counts[every, rear]) == 0
    ok = passable[every, i_ev] & rows_free[every, j_ev]
    if not ok.any():
        return None
    low, high = _run_around(rows_free, j_ev, anchored=True)
    s0 = strips.s0()[h_of]
    s_lo, s_hi = s0 + rear * strips.cell_s, s0 + (front + 1) * strips.cell_s
    d_lo, d_hi = strips.d0 + low * strips.cell_d, strips.d0 + (high + 1) * strips.cell_d
    rect = _polygon(s_lo, s_hi, d_lo, d_lo, d_hi, d_hi)
    rect[~ok] = np.nan  # fails every check
    return rect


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
    """Vertices (rear-right, front-right, front-left, rear-left) at the centres of the
    cells m1, e1, e2, m2 in the rear / front column (the cells h1..h4 of Fig. 3.13); a
    vertex in the first or last row sits on the road edge instead, which no cell beyond
    can clip."""
    d0, c, top = strips.d0, strips.cell_d, strips.n_d - 1
    half = strips.cell_s / 2

    def low(j):  # lower vertices m1, e1
        j = np.asarray(j)
        return d0 + np.where(j == 0, 0.0, (j + 0.5) * c)

    def high(j):  # upper vertices e2, m2
        j = np.asarray(j)
        return d0 + np.where(j == top, (top + 1) * c, (j + 0.5) * c)

    return _polygon(s_rear + half, s_front - half, low(m1), low(e1), high(e2), high(m2))


def _polygon(s_rear, s_front, d_m1, d_e1, d_e2, d_m2) -> np.ndarray:
    return np.stack(
        [
            np.stack(np.broadcast_arrays(s_rear, d_m1), -1),
            np.stack(np.broadcast_arrays(s_front, d_e1), -1),
            np.stack(np.broadcast_arrays(s_front, d_e2), -1),
            np.stack(np.broadcast_arrays(s_rear, d_m2), -1),
        ],
        axis=-2,
    ).astype(float)


def trapezoid_half_spaces(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Half-spaces of trapezoids with vertical rear and front edges, (..., 4, 2), (..., 4).

    A zero-length front or rear edge (a single free cell) still gets its normal,
    (1, 0) or (-1, 0), from the trapezoid's shape.
    """
    a, b = half_spaces(vertices)
    a[..., 1, :] = (1.0, 0.0)
    a[..., 3, :] = (-1.0, 0.0)
    b[..., 1] = vertices[..., 1, 0]
    b[..., 3] = -vertices[..., 0, 0]
    return a, b


def boundary_cells(occupied: np.ndarray) -> np.ndarray:
    """Occupied cells with a free 4-neighbour (cells past the grid's border count as free).

    A convex region that holds a free cell and overlaps an occupied one must cross from
    free to occupied, and the occupied cell where it does has a free 4-neighbour (also
    when it crosses at a corner). Checking these cells is enough, and far fewer.
    """
    inner = occupied.copy()
    inner[:, 1:, :] &= occupied[:, :-1, :]
    inner[:, :-1, :] &= occupied[:, 1:, :]
    inner[:, :, 1:] &= occupied[:, :, :-1]
    inner[:, :, :-1] &= occupied[:, :, 1:]
    inner[:, 0, :] = inner[:, -1, :] = False
    inner[:, :, 0] = inner[:, :, -1] = False
    return occupied & ~inner


def _clear(occupied, strips, h_of, a, b, i_rear, i_front, sides: bool = False):
    """Per polygon p (drawn on step ``h_of[p]``): no occupied cell of that step between
    the rear and the front column overlaps it (pass :func:`boundary_cells` for speed).
    Separating axes: the polygon's edge normals (its vertical edges lie on column
    borders, its extent in d within the rows)."""
    hs, ii, jj = np.nonzero(occupied)
    clear = np.ones(len(h_of), dtype=bool)
    low_hit, up_hit = np.zeros_like(clear), np.zeros_like(clear)
    if hs.size == 0:
        return (clear, low_hit, up_hit) if sides else clear
    # Pair every polygon with the occupied cells of its step (nonzero lists them by step).
    starts = np.searchsorted(hs, h_of)
    counts = np.searchsorted(hs, h_of, side="right") - starts
    poly = np.repeat(np.arange(len(h_of)), counts)
    cell = np.repeat(starts - np.cumsum(counts) + counts, counts) + np.arange(counts.sum())
    i, j = ii[cell], jj[cell]
    keep = (i >= i_rear[poly]) & (i <= i_front[poly])
    poly, i, j = poly[keep], i[keep], j[keep]
    if poly.size == 0:
        return (clear, low_hit, up_hit) if sides else clear
    cs = strips.s0()[h_of[poly]] + (i + 0.5) * strips.cell_s
    cd = strips.d0 + (j + 0.5) * strips.cell_d
    reach = np.abs(a[..., 0]) * (strips.cell_s / 2) + np.abs(a[..., 1]) * (strips.cell_d / 2)  # (P, 4)
    proj = a[poly, :, 0] * cs[:, None] + a[poly, :, 1] * cd[:, None]
    margin = proj - reach[poly] - b[poly]  # >= 0 on an edge that separates the cell
    hit = ~np.any(margin >= -_EPS, axis=1)
    clear[poly[hit]] = False
    if not sides:
        return clear
    lower = margin[hit, 0] >= margin[hit, 2]  # nearer the lower edge (0) than the upper one (2)
    low_hit[poly[hit][lower]] = True
    up_hit[poly[hit][~lower]] = True
    return clear, low_hit, up_hit


def _inside(a: np.ndarray, b: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Whether point h (H, 2) lies in polygon h."""
    return np.all(np.einsum("hkc,hc->hk", a, points) <= b + _EPS, axis=-1)
