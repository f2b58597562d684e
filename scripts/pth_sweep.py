"""Thesis 4.2: conservativeness against risk as the occupancy threshold p_th varies.

Both planners drive the same seeded episodes of a scenario for every p_th; the plot
shows mean speed, mean of the per-episode minimum bumper gap, and the collision rate
(95 % Wilson interval) against p_th. A low p_th marks more cells as occupied: the
SMPC keeps more distance and overtakes less; a high p_th lets it drive through cells
a TV may well occupy. Writes ``OUT/pth_sweep.csv``, ``.json`` and ``.png`` atomically.

Usage: ``python scripts/pth_sweep.py [--scenario random_two_lane] [--episodes 30]
[--thresholds 0.01,0.03,0.1,0.2,0.3,0.5,0.8] [--workers 2] --out results/pth``
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.atomic import write_text_atomic
from agents.bench_plots import collision_rate_errorbar, save_figure
from agents.benchmark import collision_rate, parallel_map, rows_to_csv
from agents.episode import run_episode
from agents.metrics import episode_metrics
from agents.plot_style import agent_color

AGENTS = ("smpc", "smpc_fmpc")


def one(job: tuple[str, str, float, int]) -> dict[str, Any]:
    scenario, agent, threshold, seed = job
    log = run_episode(scenario, agent, seed, agent_config={"p_threshold": threshold})
    m = episode_metrics(log)
    return {"scenario": scenario, "agent": f"{agent}@{threshold:g}", "episode": seed, "seed": seed, "status": "ok",
            "error": "", **m}  # fmt: skip


def aggregate(rows: list[dict[str, Any]], thresholds: Sequence[float]) -> dict[str, list[dict[str, float]]]:
    table: dict[str, list[dict[str, float]]] = {}
    for agent in AGENTS:
        table[agent] = []
        for p in thresholds:
            group = [r for r in rows if r["agent"] == f"{agent}@{p:g}"]
            gaps = np.array([r["min_gap"] for r in group], dtype=float)
            table[agent].append({
                "p_th": p, **collision_rate(group),
                "mean_speed": float(np.mean([r["mean_speed"] for r in group])),
                "mean_min_gap": float(np.nanmean(gaps)) if np.isfinite(gaps).any() else math.nan,
                "failsafe_rate": float(np.nanmean([r["failsafe_rate"] for r in group])),
            })  # fmt: skip
    return table


def plot(table: dict[str, list[dict[str, float]]], path: Path, scenario: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for agent, points in table.items():
        p = [x["p_th"] for x in points]
        color = agent_color(agent)
        axes[0].plot(p, [x["mean_speed"] for x in points], marker="o", label=agent, color=color)
        axes[1].plot(p, [x["mean_min_gap"] for x in points], marker="o", label=agent, color=color)
        collision_rate_errorbar(axes[2], p, points, agent, color)
    axes[0].set_ylabel("mean speed [m/s]")
    axes[1].set_ylabel("mean of min bumper gap [m]")
    axes[2].set_ylabel("collision rate [-] (95 % Wilson)")
    for ax in axes:
        ax.set_xlabel("occupancy threshold p_th [-]")
        ax.set_xscale("log")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"p_th sweep on {scenario} ({points[0]['episodes']} seeded episodes per point)")
    fig.tight_layout()
    save_figure(fig, path)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="random_two_lane")
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--thresholds", default="0.01,0.03,0.1,0.2,0.3,0.5,0.8")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    thresholds = [float(x) for x in args.thresholds.split(",")]
    if args.episodes <= 0 or not all(0 < p <= 1 for p in thresholds):
        parser.error("--episodes must be > 0 and every threshold in (0, 1]")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(args.scenario, a, p, s) for a in AGENTS for p in thresholds for s in range(args.episodes)]
    rows = parallel_map(one, jobs, args.workers)
    table = aggregate(rows, thresholds)
    write_text_atomic(out / "pth_sweep.csv", rows_to_csv(rows))
    write_text_atomic(out / "pth_sweep.json", json.dumps(table, indent=2))
    plot(table, out / "pth_sweep.png", args.scenario)
    for agent, points in table.items():
        print(agent)
        for x in points:
            print(f"  p_th {x['p_th']:<5g} speed {x['mean_speed']:5.2f}  gap {x['mean_min_gap']:6.2f}  "
                  f"collisions {x['collision_rate']:.2f} [{x['collision_low']:.2f}, {x['collision_high']:.2f}]  "
                  f"failsafe {x['failsafe_rate']:.3f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
