"""Planner time per env step (grid + regions + SMPC + FMPC) against the TVs in range.

The combined planner drives seeded random traffic with 1, 2, 4 and 8 TVs placed around
the EV, for the point-mass and the bicycle EV; step times are grouped by the number of
TVs actually in range and reported as median / p95 / max and as a fraction of dt, with
how often each MPC was feasible.

Usage: ``python scripts/bench_planner.py [--seeds 4] [--json out.json]``
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from collections.abc import Sequence

import numpy as np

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


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    table: dict[str, dict] = {}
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
    if args.json:
        with open(args.json, "w") as f:
            json.dump(table, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
