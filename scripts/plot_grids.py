"""Draw the grids of one planner step in the style of thesis Fig. 3.4 and 3.8-3.13.

The scene: the EV at 40 m on the right lane starts a lane change; TV1 20 m ahead on
its lane (LK 0.8 / LC 0.2), TV2 on the left lane (LK 0.8 / LC 0.2). Writes
docs/img/grid_pog.png, grid_bog.png, grid_worst_case.png and grid_regions.png.

Usage: ``python scripts/plot_grids.py [--out docs/img]``
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from gridmpc_env.config import TVModelConfig
from gridmpc_env.grid import GridSettings, RegionSettings
from gridmpc_env.grid.pipeline import GridPipeline
from gridmpc_env.grid.plotting import draw_cells, draw_region, draw_scene
from gridmpc_env.tv_model import TVDynamics

DT, N = 0.2, 12
EV = (40.0, 1.75, 5.0, 2.0)
TVS = np.array(
    [
        [1, 60.0, 27.0, 1.75, 0.0, 5.0, 2.0, 0.8, 0.2, 5.25],
        [1, 52.0, 26.0, 5.25, 0.0, 5.0, 2.0, 0.8, 0.2, 1.75],
    ]
)


def ev_plan(first: int) -> np.ndarray:
    """A smooth lane change at 28 m/s: centre [s, d, v_s] for steps first .. first + N - 1."""
    t = DT * np.arange(first, first + N)
    d = 1.75 + 3.5 * np.clip(t / 4.0, 0.0, 1.0) ** 2 * (3 - 2 * np.clip(t / 4.0, 0.0, 1.0))
    return np.stack([EV[0] + 28.0 * t, d, np.full_like(t, 28.0)], axis=-1)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/img")
    parser.add_argument("--step", type=int, default=6, help="prediction step to draw (1-based)")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pipe = GridPipeline(
        GridSettings(), RegionSettings(), TVDynamics.from_config(TVModelConfig(), DT), 7.0, 3.5, 2, EV[2:], (N, N)
    )
    smpc, fmpc = ev_plan(1), ev_plan(2)
    g = pipe.compute(TVS, smpc, fmpc, DT)
    h = args.step - 1
    pred = g.prediction.mean
    tvs_at = lambda step: [(pred[k, 0, step, 0], pred[k, 0, step, 2], 5.0, 2.0) for k in range(2)]  # noqa: E731
    s_range = (25.0, 125.0)
    road = (2, 3.5)
    d_edges = g.smpc_strips.d_edges()

    # POG on the full window for the picture (the planner only evaluates its strips).
    from gridmpc_env.grid import probabilistic_grid, window_around

    window = window_around(EV[0], GridSettings(range_back=15.0, range_front=85.0), 7.0)
    full_pred = g.prediction._replace(mean=pred[:, :, 1 : N + 1], cov=g.prediction.cov[1 : N + 1])
    pog_full = probabilistic_grid(window, full_pred, TVS[:, 5], TVS[:, 6])
    fig, ax = plt.subplots(figsize=(10, 2.6))
    draw_cells(ax, pog_full[h], window.s_edges(), window.d_edges())
    draw_scene(ax, ev=tuple(smpc[h, :2]) + EV[2:], tvs=tvs_at(h + 1), road=road, s_range=s_range,
               title=f"POG at prediction step {h + 1} (exact mode): TVs summed, LK 0.8 / LC 0.2 weighted")  # fmt: skip
    fig.tight_layout()
    fig.savefig(out / "grid_pog.png", dpi=110)
    plt.close(fig)

    for name, grid, strips, regions, title in (
        (
            "grid_bog.png",
            g.bog,
            g.smpc_strips,
            g.smpc_regions,
            f"BOG (p >= {pipe.settings.p_threshold}) and SMPC region",
        ),
        (
            "grid_worst_case.png",
            g.worst,
            g.fmpc_strips,
            g.fmpc_regions,
            "Worst-case grid (reachable sets) and FMPC region",
        ),
    ):
        plan = smpc if strips is g.smpc_strips else fmpc
        fig, ax = plt.subplots(figsize=(10, 2.6))
        draw_cells(ax, grid[h], strips.s_edges()[h], d_edges, binary=True)
        edges = strips.s_edges()[h]
        ax.add_patch(plt.Rectangle((edges[0], 0.0), edges[-1] - edges[0], 7.0, fill=False, ls=":", ec="grey"))
        if regions.valid[h]:
            draw_region(ax, regions.vertices[h])
        step = h + 1 if strips is g.smpc_strips else h + 2
        draw_scene(ax, ev=tuple(plan[h, :2]) + EV[2:], tvs=tvs_at(step), road=road, s_range=s_range,
                   title=f"{title}, step {h + 1} ({regions.kind[h]}); dotted: the cells evaluated")  # fmt: skip
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)

    fig, ax = plt.subplots(figsize=(10, 2.6))
    for k in range(N):
        if g.smpc_regions.valid[k]:
            draw_region(ax, g.smpc_regions.vertices[k])
    for k in range(2):
        ax.plot(pred[k, 0, : N + 1, 0], pred[k, 0, : N + 1, 2], ".", color="#dc3232", ms=3)
        ax.plot(pred[k, 1, : N + 1, 0], pred[k, 1, : N + 1, 2], ".", color="#ff961e", ms=3)
    ax.plot(smpc[:, 0], smpc[:, 1], "o-", color="#2858dc", ms=3, lw=1)
    title = "SMPC regions of all 12 steps along the EV's plan; TV means per maneuver (LK red, LC orange)"
    draw_scene(ax, ev=EV, tvs=tvs_at(0), road=road, s_range=s_range, title=title)
    fig.tight_layout()
    fig.savefig(out / "grid_regions.png", dpi=110)
    plt.close(fig)
    print(f"wrote {out}/grid_pog.png, grid_bog.png, grid_worst_case.png, grid_regions.png")
    print("SMPC regions:", " ".join(map(str, g.smpc_regions.kind)))
    print("FMPC regions:", " ".join(map(str, g.fmpc_regions.kind)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
