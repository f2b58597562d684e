"""Grid cost of one planner step against the number of TVs in range.

Covers the POG, BOG, worst-case grid and admissible regions of both horizons
(N_SMPC = N_FMPC = 12).

The EV drives random traffic with the env's lane-keeping demo driver; at every step the
pipeline runs on the observation with the EV's constant-speed plan along its lane (the
shape of plan the MPC warm-starts from). Timings are grouped by the TVs in range.

Usage: ``python scripts/bench_grid.py [--seeds 6] [--json out.json]``
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np

import gridmpc_env  # noqa: F401
from agents.atomic import write_text_atomic
from gridmpc_env.demo import LaneKeepingDriver
from gridmpc_env.env import unwrap
from gridmpc_env.grid.pipeline import GridPipeline
from gridmpc_env.grid.settings import RegionSettings

N = 12


def scenario(count: int) -> dict:
    return {
        "duration": 12.0,
        "ego": {"s": 60.0, "speed": 27.0},
        "observation": {"max_tvs": 8},
        "traffic": {
            "count": [count, count],
            "s_ahead": [-45.0, 95.0],
            "speed": [26.0, 28.0],
            "p_lc": [0.1, 0.4],
            "maneuver_start": [30.0, 40.0],
            "min_gap": 8.0,
        },
    }


KINDS: dict[str, int] = defaultdict(int)


def run(count: int, seeds: int) -> dict[int, list[float]]:
    env = gym.make("gridmpc-highway-v0", config=scenario(count))
    base = unwrap(env)
    pipe = GridPipeline(
        base.config.observation.grid,
        RegionSettings(),
        base.tv_dynamics,
        base.geometry.width,
        base.geometry.lane_width,
        base.geometry.lanes,
        (base.config.ego.length, base.config.ego.width),
        (N, N),
    )
    dt = base.config.dt
    times: dict[int, list[float]] = defaultdict(list)
    for seed in range(seeds):
        driver = LaneKeepingDriver(env)
        obs, _ = env.reset(seed=seed)
        done = False
        while not done:
            s, d, v_s = (float(x) for x in obs["ego"][:3])
            t = dt * np.arange(1, N + 2)
            plan = np.stack([s + v_s * t, np.full_like(t, d), np.full_like(t, v_s)], axis=-1)
            start = time.perf_counter()
            grids = pipe.compute(obs["tvs"], plan[:N], plan[1:], dt)
            times[int(obs["tvs"][:, 0].sum())].append((time.perf_counter() - start) * 1e3)
            for kind in (*grids.smpc_regions.kind, *grids.fmpc_regions.kind):
                KINDS[str(kind)] += 1
            obs, _, terminated, truncated, _ = env.step(driver(obs))
            done = terminated or truncated
    return times


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=6)
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    merged: dict[int, list[float]] = defaultdict(list)
    for count in (1, 2, 4, 8):
        for in_range, values in run(count, args.seeds).items():
            merged[in_range] += values
    table = {}
    print(f"{'TVs in range':>12} {'steps':>6} {'median ms':>10} {'p95 ms':>8} {'max ms':>8}")
    for n in sorted(merged):
        v = np.array(merged[n])
        table[n] = {"steps": len(v), "median_ms": float(np.median(v)), "p95_ms": float(np.percentile(v, 95)),
                    "max_ms": float(v.max())}  # fmt: skip
        print(
            f"{n:>12} {len(v):>6} {table[n]['median_ms']:>10.2f} {table[n]['p95_ms']:>8.2f} {table[n]['max_ms']:>8.2f}"
        )
    total = sum(KINDS.values())
    print("regions by kind:", {k: f"{v / total:.1%}" for k, v in sorted(KINDS.items())})
    if 2 in table and 8 in table:
        print(f"median ratio 8 TVs / 2 TVs: {table[8]['median_ms'] / table[2]['median_ms']:.2f}")
    if args.json:
        write_text_atomic(Path(args.json), json.dumps(table, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
