"""Thesis-style pictures of the grids (Fig. 3.4, 3.8-3.13): POG, BOG or worst-case cells,
the TVs, the EV and the admissible region, in the road frame."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes

EV_COLOR = "#2858dc"
TV_COLORS = ("#dc3232", "#ff961e")
REGION_COLOR = "#8fd3ff"
VERTEX_COLOR = "#ff8c00"


def draw_cells(
    ax: Axes, values: np.ndarray, s_edges: np.ndarray, d_edges: np.ndarray, *, binary: bool = False, vmax: float = 1.0
) -> None:
    """Cells (n_s, n_d): a probability map (POG) or grey occupied cells (BOG / worst case)."""
    if binary:
        ax.pcolormesh(s_edges, d_edges, np.where(values.T, 1.0, np.nan), cmap="Greys", vmin=0, vmax=1.6, shading="flat")
    else:
        shown = np.where(values.T > 1e-3, values.T, np.nan)
        mesh = ax.pcolormesh(s_edges, d_edges, shown, cmap="viridis", vmin=0, vmax=vmax, shading="flat")
        ax.figure.colorbar(mesh, ax=ax, fraction=0.025, pad=0.01, label="p")


def draw_vehicle(ax: Axes, s: float, d: float, length: float, width: float, color: str, alpha: float = 1.0) -> None:
    """A vehicle's footprint as an outlined rectangle."""
    from matplotlib.patches import Rectangle

    ax.add_patch(
        Rectangle(
            (s - length / 2, d - width / 2), length, width, facecolor="none", edgecolor=color, lw=1.6, alpha=alpha
        )
    )
    ax.plot([s], [d], marker="+", color=color, alpha=alpha)


def draw_region(ax: Axes, vertices: np.ndarray, label: str | None = None) -> None:
    """An admissible region with its vertices h1..h4 marked."""
    from matplotlib.patches import Polygon

    ax.add_patch(Polygon(vertices, closed=True, facecolor=REGION_COLOR, edgecolor="#1f77b4", alpha=0.45, label=label))
    ax.plot(vertices[:, 0], vertices[:, 1], "s", color=VERTEX_COLOR, ms=3)


def draw_road(ax: Axes, s_range: tuple[float, float], lanes: int, lane_width: float) -> None:
    """Road edges (solid) and lane markings (dashed)."""
    for k in range(lanes + 1):
        style = "-" if k in (0, lanes) else "--"
        ax.plot(s_range, [k * lane_width] * 2, style, color="black", lw=0.8)
    ax.set_xlim(*s_range)
    ax.set_ylim(-0.3, lanes * lane_width + 0.3)
    ax.set_xlabel("s [m]")
    ax.set_ylabel("d [m]")


def draw_scene(
    ax: Axes,
    *,
    ev: tuple[float, float, float, float],
    tvs: Sequence[tuple[float, float, float, float]],
    road: tuple[int, float],
    s_range: tuple[float, float],
    title: str = "",
) -> None:
    """Road, EV (blue) and TVs (red / orange); vehicles as (s, d, length, width)."""
    draw_road(ax, s_range, *road)
    draw_vehicle(ax, *ev, color=EV_COLOR)
    for k, tv in enumerate(tvs):
        draw_vehicle(ax, *tv, color=TV_COLORS[k % 2])
    ax.set_title(title, fontsize=9)
    ax.set_aspect("auto")
