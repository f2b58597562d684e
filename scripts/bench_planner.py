"""Planner time per env step (grid + regions + SMPC + FMPC) against the TVs in range.

The combined planner drives seeded random traffic with 1, 2, 4 and 8 TVs placed around
the EV, for the point-mass and the bicycle EV; step times are grouped by the number of
TVs actually in range and reported as median / p95 / max and as a fraction of dt, with
how often each MPC was feasible.

Thesis 4.3's compute-time analysis: ``--plot`` draws the box plot of planner time per step
against the number of TVs in range for both EV models.

Usage: ``python scripts/bench_planner.py [--seeds 4] [--json out.json] [--plot out.png]``
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from agents.atomic import write_text_atomic
from agents.episode import run_episode

COUNTS = (1, 2, 4, 8)


def traffic(count: int, model: str) -> dict:
    return {
        "duration": 12.0,
        "ego": {"model": model, "s": 60.0, "speed": 27.0},
        "observation": {"max_tvs": 8},
        "traffic": {"count": [count, count], "s_ahead": [-45.0, 95.0], "speed": [24.0, 28.0], "p_lc": [0.1, 0.4],
                    "maneuver_start": [2.0, 10.0], "min_gap": 8.0},
    }  # fmt: skip


def box_plot(samples: dict[str, dict[int, list[float]]], path: str) -> None:
    """Planner time per step against TVs in range, one panel per EV model (thesis Fig. 4.13 style)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, axes = plt.subplots(1, len(samples), figsize=(5.5 * len(samples), 3.8), sharey=True)
    for ax, (model, times) in zip(np.atleast_1d(axes), samples.items(), strict=True):
        counts = sorted(times)
        ax.boxplot([times[n] for n in counts], positions=counts, widths=0.6, showfliers=True,
                   flierprops={"markersize": 2, "alpha": 0.4})  # fmt: skip
        ax.set(xlabel="TVs in range", title=f"{model} EV", yscale="log")
        ax.yaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
        ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_yticks([2, 3, 5, 10, 20, 50])
        ax.grid(alpha=0.3, which="both")
        for n in counts:
            ax.annotate(f"n={len(times[n])}", (n, min(times[n])), textcoords="offset points", xytext=(0, -12),
                        ha="center", fontsize=7)  # fmt: skip
    np.atleast_1d(axes)[0].set_ylabel("planner time per step [ms]")
    fig.suptitle("Grid + regions + SMPC + FMPC per 200 ms step")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--json")
    parser.add_argument("--plot", help="PNG of the box plot: planner ms per step against TVs in range")
    args = parser.parse_args(argv)
    table: dict[str, dict] = {}
    samples: dict[str, dict[int, list[float]]] = {}
    for model in ("point_mass", "bicycle"):
        times: dict[int, list[float]] = defaultdict(list)
        parts: dict[str, list[float]] = defaultdict(list)
        feasible = {"smpc": [], "fmpc": []}
        for count in COUNTS:
            for seed in range(args.seeds):
                log = run_episode("random_two_lane", "smpc_fmpc", seed, env_config=traffic(count, model))
                for ego, tvs, step in zip(log.ego, log.tvs, log.steps, strict=True):
                    ds = tvs[:, 0] - ego[0]
                    in_range = int(np.sum((ds >= -50.0) & (ds <= 100.0)))  # the env's detection range
                    times[in_range].append(step["total_ms"])
                    for key in ("grid_ms", "hull_ms", "smpc_ms", "fmpc_ms"):
                        parts[key].append(step[key])
                    feasible["smpc"].append(step["smpc_feasible"])
                    if step["fmpc_feasible"] is not None:
                        feasible["fmpc"].append(step["fmpc_feasible"])
        rows = {}
        print(f"\n{model}: planner ms per step (dt = 200 ms)")
        print(f"{'TVs in range':>12} {'steps':>6} {'median':>7} {'p95':>7} {'max':>7} {'median/dt':>9}")
        for n in sorted(times):
            v = np.array(times[n])
            rows[n] = {"steps": len(v), "median_ms": float(np.median(v)), "p95_ms": float(np.percentile(v, 95)),
                       "max_ms": float(v.max())}  # fmt: skip
            print(f"{n:>12} {len(v):>6} {rows[n]['median_ms']:>7.2f} {rows[n]['p95_ms']:>7.2f} "
                  f"{rows[n]['max_ms']:>7.2f} {rows[n]['median_ms'] / 200:>9.3f}")  # fmt: skip
        split = {k: float(np.median(v)) for k, v in parts.items()}
        rates = {k: float(np.mean(v)) for k, v in feasible.items()}
        print("median split [ms]:", {k: round(v, 2) for k, v in split.items()})
        print(f"feasible: SMPC {rates['smpc']:.1%}, FMPC {rates['fmpc']:.1%} of the steps it was solved")
        table[model] = {"by_tvs_in_range": rows, "median_split_ms": split, "feasible": rates}
        samples[model] = dict(times)
    if args.plot:
        box_plot(samples, args.plot)
        print(f"box plot: {args.plot}")
    if args.json:
        write_text_atomic(Path(args.json), json.dumps(table, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
