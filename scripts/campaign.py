"""Collision campaign on random traffic: seeded episodes of ``random_two_lane`` (TVs
sometimes take their low-probability lane change) for the SMPC alone and SMPC + FMPC.

Usage: ``python scripts/campaign.py --episodes 100 --workers 2 --json results/campaign.json``
"""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from agents import metrics
from agents.episode import run_episode


def episode_metrics(args: tuple[str, str, int]) -> dict:
    """Metrics of one (scenario, agent, seed) episode, plus whether a TV changed lane."""
    scenario, agent, seed = args
    log = run_episode(scenario, agent, seed)
    tvs = np.array(log.tvs)
    row = {"agent": agent, "seed": seed, **metrics.episode_metrics(log)}
    row["crashed"], row["offroad"] = log.crashed, log.offroad
    row["tv_lane_change"] = bool(np.any(np.abs(tvs[-1, :, 2] - tvs[0, :, 2]) > 1.0)) if tvs.size else False
    return row


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--scenario", default="random_two_lane")
    parser.add_argument("--agents", default="smpc,smpc_fmpc")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--json", help="write every episode's metrics here")
    args = parser.parse_args(argv)
    jobs = [(args.scenario, agent, seed) for agent in args.agents.split(",") for seed in range(args.episodes)]
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(episode_metrics, jobs, chunksize=4))
    print(f"{len(rows)} episodes in {time.perf_counter() - start:.0f} s")
    header = ["agent", "episodes", "collisions", "offroad", "with TV LC", "coll. w/ LC", "failsafe %",
              "SMPC feas %", "FMPC feas %", "mean v", "min gap"]  # fmt: skip
    print(" ".join(f"{h:>11s}" for h in header))
    for agent in args.agents.split(","):
        mine = [r for r in rows if r["agent"] == agent]
        crashes = [r for r in mine if r["crashed"]]
        with_lc = [r for r in mine if r["tv_lane_change"]]
        values = [
            agent, len(mine), len(crashes), sum(r["offroad"] for r in mine), len(with_lc),
            sum(r["crashed"] for r in with_lc), 100 * np.mean([r["failsafe_rate"] for r in mine]),
            100 * np.mean([r["smpc_feasible_rate"] for r in mine]),
            100 * np.mean([r["fmpc_feasible_rate"] for r in mine if r["fmpc_feasible_rate"] == r["fmpc_feasible_rate"]]
                          or [np.nan]),
            np.mean([r["mean_speed"] for r in mine]), np.nanmin([r["min_gap"] for r in mine]),
        ]  # fmt: skip
        print(" ".join(f"{v:>11.2f}" if isinstance(v, float) else f"{v!s:>11s}" for v in values))
        if crashes:
            print(f"  collisions ({agent}): seeds {[r['seed'] for r in crashes]}")
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(rows, indent=1))
        tmp.replace(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
