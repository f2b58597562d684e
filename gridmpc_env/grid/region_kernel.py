"""The admissible-region construction of :mod:`gridmpc_env.grid.region` as one compiled
kernel (numba), step by step instead of batched.

The batched numpy form spends most of its time in numpy's per-call overhead on small
arrays (about 1 ms for the 24 steps of both horizons, of a 3 ms planner step); this loop
does the same integer work in a tenth of that. It follows the numpy form line for line:
the same Bresenham cells (its closed form, kept as a running remainder), the same runs,
the same separating-axis test and repair, the same float expressions for the vertices and
their half-spaces (as :func:`region.trapezoid_half_spaces`), so its regions are the numpy
form's, bit for bit (``tests/gridmpc_env/test_grid_region_kernel.py`` compares them on
random grids through every branch). Steps 4-5 walk from the EV's corner rows instead of
testing every rear cell: only the runs holding the corners count.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

KIND_NONE, KIND_THESIS, KIND_RECTANGLE = 0, 1, 2
KIND_NAMES = ("none", "thesis", "rectangle")
"""Region kinds by code (``Regions.kind``)."""
_EPS = 1e-9
REPAIR_ROWS = 2  # as region.REPAIR_ROWS (kept equal by a test)


@njit(cache=True)
def _line_free(occ: np.ndarray, x0: int, y0: int, x1: int, y1: int) -> bool:
    """Whether every cell of the Bresenham line (x0, y0) -> (x1, y1) is free (the closed
    form of ``bresenham.bresenham_batch``: ties go to the next cell)."""
    a, b = abs(x1 - x0), abs(y1 - y0)
    sx = 1 if x1 > x0 else (-1 if x1 < x0 else 0)
    sy = 1 if y1 > y0 else (-1 if y1 < y0 else 0)
    # minor(t) = floor((2 minor_delta t + major_delta) / (2 major_delta)), kept as a running
    # remainder in [0, 2 major_delta) instead of a division per cell (the same integers).
    along_s = a >= b  # one column per cell, else one row per cell
    major, minor_delta = (a, b) if along_s else (b, a)
    remainder, minor = major, 0
    for t in range(major + 1):
        i, j = (t, minor) if along_s else (minor, t)
        if occ[x0 + sx * i, y0 + sy * j]:
            return False
        remainder += 2 * minor_delta
        if remainder >= 2 * major:
            remainder -= 2 * major
            minor += 1
    return True


@njit(cache=True)
def _sees_both(occ: np.ndarray, i_rear: int, j: int, i_front: int, e1: int, e2: int) -> bool:
    """Whether the rear cell (i_rear, j) sees both front cells e1 and e2 (steps 4-5)."""
    return _line_free(occ, i_rear, j, i_front, e1) and _line_free(occ, i_rear, j, i_front, e2)


@njit(cache=True)
def _slide(occ: np.ndarray, i_rear: int, i_front: int, e1: int, e2: int, j_r1: int, j_r2: int) -> tuple[int, int]:
    """m1 and m2: the low and high ends of the runs of rear cells that see both e1 and e2
    holding the corners j_r1 and j_r2 (a corner that does not see them stays), by walking."""
    m1, m2 = j_r1, j_r2
    if _sees_both(occ, i_rear, j_r1, i_front, e1, e2):
        while m1 > 0 and _sees_both(occ, i_rear, m1 - 1, i_front, e1, e2):
            m1 -= 1
    if _sees_both(occ, i_rear, j_r2, i_front, e1, e2):
        while m2 < occ.shape[1] - 1 and _sees_both(occ, i_rear, m2 + 1, i_front, e1, e2):
            m2 += 1
    return m1, m2


@njit(cache=True)
def _run_around(mask: np.ndarray, anchor: int, anchored: bool) -> tuple[int, int]:
    """Lowest and highest index of the True run of ``mask`` holding ``anchor``; without
    ``anchored``, the nearest run (lowest index on a tie) if the anchor is False."""
    n = mask.shape[0]
    if not anchored and not mask[anchor]:
        best = n + 1
        found = 0
        for i in range(n):
            if mask[i] and abs(i - anchor) < best:
                best, found = abs(i - anchor), i
        anchor = found
    low = anchor
    while low > 0 and mask[low - 1] and mask[anchor]:
        low -= 1
    high = anchor
    while high < n - 1 and mask[high + 1] and mask[anchor]:
        high += 1
    return low, high


@njit(cache=True)
def _half_spaces(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """region.trapezoid_half_spaces of one trapezoid (4, 2)."""
    a = np.zeros((4, 2))
    b = np.zeros(4)
    for k in range(4):
        q = (k + 1) % 4
        nx, ny = v[q, 1] - v[k, 1], -(v[q, 0] - v[k, 0])
        length = math.sqrt(nx * nx + ny * ny)
        if length > 0:
            nx, ny = nx / length, ny / length
        a[k, 0], a[k, 1] = nx, ny
        b[k] = nx * v[k, 0] + ny * v[k, 1]
    a[1, 0], a[1, 1], b[1] = 1.0, 0.0, v[1, 0]
    a[3, 0], a[3, 1], b[3] = -1.0, 0.0, -v[0, 0]
    return a, b


@njit(cache=True)
def _check(cells: np.ndarray, v: np.ndarray, centre_s: float, centre_d: float, s0: float,
           cell_s: float, cell_d: float, d0: float) -> tuple[bool, bool, bool]:  # fmt: skip
    """(clear of every listed boundary cell and holding the centre, a hit nearer the lower
    edge, a hit nearer the upper edge): region._check for one polygon."""
    a, b = _half_spaces(v)
    inside = True
    for k in range(4):
        if not a[k, 0] * centre_s + a[k, 1] * centre_d <= b[k] + _EPS:
            inside = False
    clear, low_hit, up_hit = True, False, False
    half_s, half_d = cell_s / 2, cell_d / 2
    margin = np.empty(4)
    for c in range(cells.shape[0]):
        cs = s0 + (cells[c, 0] + 0.5) * cell_s
        cd = d0 + (cells[c, 1] + 0.5) * cell_d
        separated = False
        for k in range(4):
            reach = abs(a[k, 0]) * half_s + abs(a[k, 1]) * half_d
            margin[k] = a[k, 0] * cs + a[k, 1] * cd - reach - b[k]
            if margin[k] >= -_EPS:
                separated = True
        if not separated:
            clear = False
            if margin[0] >= margin[2]:
                low_hit = True
            else:
                up_hit = True
    return clear and inside, low_hit, up_hit


@njit(cache=True)
def _trapezoid(s_rear: float, s_front: float, m1: int, e1: int, e2: int, m2: int, half: float,
               d0: float, c: float, top: int) -> np.ndarray:  # fmt: skip
    """region._trapezoid of one step: cell centres, road edges in the outer rows."""
    v = np.empty((4, 2))
    v[0, 0] = v[3, 0] = s_rear + half
    v[1, 0] = v[2, 0] = s_front - half
    v[0, 1] = d0 + (0.0 if m1 == 0 else (m1 + 0.5) * c)
    v[1, 1] = d0 + (0.0 if e1 == 0 else (e1 + 0.5) * c)
    v[2, 1] = d0 + ((top + 1) * c if e2 == top else (e2 + 0.5) * c)
    v[3, 1] = d0 + ((top + 1) * c if m2 == top else (m2 + 0.5) * c)
    return v


@njit(cache=True)
def _boundary(occ: np.ndarray, i_lo: int, i_hi: int) -> np.ndarray:
    """Occupied cells with a free 4-neighbour (past the border counts as free) in columns
    i_lo..i_hi: region.boundary_cells, listed."""
    n_s, n_d = occ.shape
    out = np.empty(((i_hi - i_lo + 1) * n_d, 2), dtype=np.int64)
    count = 0
    for i in range(i_lo, i_hi + 1):
        for j in range(n_d):
            if not occ[i, j]:
                continue
            inner = 0 < i < n_s - 1 and 0 < j < n_d - 1
            inner = inner and occ[i - 1, j] and occ[i + 1, j] and occ[i, j - 1] and occ[i, j + 1]
            if not inner:
                out[count, 0], out[count, 1] = i, j
                count += 1
    return out[:count]


@njit(cache=True)
def _rectangle(occ: np.ndarray, i_rear: int, i_front: int, i_ev: int, j_r1: int, j_r2: int, centre_d: float,
               s0: float, cell_s: float, cell_d: float, d0: float) -> tuple[bool, np.ndarray]:  # fmt: skip
    """region._rectangles for one step: the largest free rectangle around the EV's cell."""
    n_s, n_d = occ.shape
    j_ev = min(max(math.floor((centre_d - d0) / cell_d), 0), n_d - 1)
    ev_rows_free = np.ones(n_s, dtype=np.bool_)
    for i in range(n_s):
        for j in range(j_r1, j_r2 + 1):
            if occ[i, j]:
                ev_rows_free[i] = False
    passable = np.empty(n_s, dtype=np.bool_)
    for i in range(n_s):
        passable[i] = (ev_rows_free[i] if ev_rows_free[i_ev] else not occ[i, j_ev]) and i_rear <= i <= i_front
    rear, front = _run_around(passable, i_ev, True)
    rows_free = np.ones(n_d, dtype=np.bool_)
    for j in range(n_d):
        for i in range(rear, front + 1):
            if occ[i, j]:
                rows_free[j] = False
    v = np.empty((4, 2))
    if not (passable[i_ev] and rows_free[j_ev]):
        return False, v
    low, high = _run_around(rows_free, j_ev, True)
    s_lo, s_hi = s0 + rear * cell_s, s0 + (front + 1) * cell_s
    d_lo, d_hi = d0 + low * cell_d, d0 + (high + 1) * cell_d
    v[0, 0], v[0, 1] = s_lo, d_lo
    v[1, 0], v[1, 1] = s_hi, d_lo
    v[2, 0], v[2, 1] = s_hi, d_hi
    v[3, 0], v[3, 1] = s_lo, d_hi
    return True, v


@njit(cache=True)
def _index(x: float, origin: float, cell: float, n: int) -> int:
    """region.admissible_regions' col() / row(): the cell of x, clipped to the grid."""
    return min(max(math.floor((x - origin) / cell + _EPS), 0), n - 1)


@njit(cache=True)
def regions_kernel(occupied: np.ndarray, s0: np.ndarray, ev_s: np.ndarray, ev_d: np.ndarray, reach: np.ndarray,
                   ev_length: float, ev_width: float, rear_margin: float, cell_s: float, cell_d: float,
                   d0: float):  # fmt: skip
    """Thesis 3.4.2 steps 1-6 with the verification and repair of region.admissible_regions,
    per step h on ``occupied`` (H, n_s, n_d) whose first column edge lies at ``s0`` (H,).
    Returns valid (H,), vertices (H, 4, 2), a (H, 4, 2), b (H, 4) and the kind code (H,)."""
    n_h, n_s, n_d = occupied.shape
    valid = np.zeros(n_h, dtype=np.bool_)
    vertices = np.zeros((n_h, 4, 2))
    a = np.zeros((n_h, 4, 2))
    b = np.zeros((n_h, 4))
    kind = np.zeros(n_h, dtype=np.int64)
    half, top = cell_s / 2, n_d - 1
    c_free = np.empty(n_d, dtype=np.bool_)
    for h in range(n_h):
        occ = occupied[h]
        # Step 1: the rear and front columns, the EV's corner rows and its own cell.
        ir = _index(ev_s[h] - ev_length / 2 - rear_margin, s0[h], cell_s, n_s)
        jf = _index(ev_s[h] + ev_length / 2 + reach[h], s0[h], cell_s, n_s)
        ie = _index(ev_s[h], s0[h], cell_s, n_s)
        j_r1 = _index(ev_d[h] - ev_width / 2 + _EPS, d0, cell_d, n_d)
        j_r2 = _index(ev_d[h] + ev_width / 2 - _EPS, d0, cell_d, n_d)
        j_ev = _index(ev_d[h], d0, cell_d, n_d)
        # Every line of steps 2-5 runs between the rear and the front column: with no occupied
        # cell there, each is free, and tracing them (most of the kernel's time) is skipped.
        band_free = not occ[min(ir, jf) : max(ir, jf) + 1].any()
        # Step 2: C_free, the front cells both rear corners see (lines rear -> front).
        for j in range(n_d):
            c_free[j] = band_free or (_line_free(occ, ir, j_r1, jf, j) and _line_free(occ, ir, j_r2, jf, j))
        has_front = c_free.any()
        # Step 3: the run of C_free holding (or nearest to) the EV's row.
        e1, e2 = _run_around(c_free, j_ev, False)
        # Steps 4-5: m1 down and m2 up the rear column while they see e1 and e2 (to the
        # road's edges when every line is free).
        m1, m2 = (0, top) if band_free else _slide(occ, ir, jf, e1, e2, j_r1, j_r2)
        # Step 6: the trapezoid over the cells m1, e1, e2, m2.
        s_rear, s_front = s0[h] + ir * cell_s, s0[h] + (jf + 1) * cell_s
        v = _trapezoid(s_rear, s_front, m1, e1, e2, m2, half, d0, cell_d, top)
        centre_s, centre_d = s0[h] + (ie + 0.5) * cell_s, d0 + (j_ev + 0.5) * cell_d
        cells = _boundary(occ, ir, jf)
        ok, lower, upper = _check(cells, v, centre_s, centre_d, s0[h], cell_s, cell_d, d0)
        ev_free = not occ[ie, j_ev]
        vertices[h] = v
        kind[h] = KIND_THESIS if has_front else KIND_NONE
        valid[h] = has_front
        if not ok and ev_free:
            # Repair: pull the clipping edge(s) in, row by row, then the largest rectangle.
            found = False
            vertices[h] = 0.0
            kind[h] = KIND_NONE
            todo = bool(has_front)
            for _ in range(REPAIR_ROWS):
                if not todo:
                    break
                if lower:
                    m1, e1 = min(m1 + 1, j_r1), e1 + 1
                if upper:
                    m2, e2 = max(m2 - 1, j_r2), e2 - 1
                if e1 > e2:
                    break
                cand = _trapezoid(s_rear, s_front, m1, e1, e2, m2, half, d0, cell_d, top)
                ok, low_hit, up_hit = _check(cells, cand, centre_s, centre_d, s0[h], cell_s, cell_d, d0)
                if ok:
                    vertices[h], kind[h], found = cand, KIND_THESIS, True
                    break
                lower, upper = low_hit, up_hit
                todo = low_hit or up_hit  # beside the EV rather than clipping: pulling in cannot help
            if not found:
                has_rect, rect = _rectangle(occ, ir, jf, ie, j_r1, j_r2, centre_d, s0[h], cell_s, cell_d, d0)
                if has_rect and _check(cells, rect, centre_s, centre_d, s0[h], cell_s, cell_d, d0)[0]:
                    vertices[h], kind[h], found = rect, KIND_RECTANGLE, True
            valid[h] = found
        if not ev_free:
            valid[h] = False
        if not valid[h]:
            kind[h] = KIND_NONE
        a[h], b[h] = _half_spaces(vertices[h])
    return valid, vertices, a, b, kind
