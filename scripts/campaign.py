"""Collision campaign on random traffic: the ``campaign`` suite of the benchmark runner
(``random_two_lane``, SMPC alone and SMPC + FMPC on the same seeds), plus the seeds that
collided and how many of those episodes had a TV lane change.

Usage: ``python scripts/campaign.py [--episodes 300] [--workers 2] --out results/campaign``
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from agents import benchmark


def report(rows: Sequence[dict]) -> str:
    lines = [f"{'agent':>10} {'episodes':>8} {'collisions':>10} {'off road':>8} {'w/ TV LC':>8} {'mean v':>7}"]
    for agent in sorted({r["agent"] for r in rows}):
        mine = [r for r in rows if r["agent"] == agent and r["status"] == "ok"]
        hit = [r for r in mine if float(r["collision"]) or float(r["offroad"])]
        lc = sum(float(r["tv_lane_changes"]) > 0 for r in hit)
        speed = sum(float(r["mean_speed"]) for r in mine) / max(len(mine), 1)
        collisions = sum(float(r["collision"]) > 0 for r in mine)
        offroad = sum(float(r["offroad"]) > 0 for r in mine)
        lines.append(f"{agent:>10} {len(mine):>8} {collisions:>10} {offroad:>8} {lc:>8} {speed:>7.2f}")
        if hit:
            lines.append(f"{'':>10} seeds: {[int(r['seed']) for r in hit]}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, help="episodes per agent (the suite's 300 by default)")
    parser.add_argument("--workers", type=int, help="parallel episodes (the suite's 2 by default)")
    parser.add_argument("--out", default="results/campaign")
    parser.add_argument("--resume", action="store_true", help="keep the finished episodes of an earlier run")
    parser.add_argument("--overwrite", action="store_true", help="replace the results already in --out")
    args = parser.parse_args(argv)
    extra = [f"--{k}={v}" for k, v in (("episodes", args.episodes), ("workers", args.workers)) if v is not None]
    extra += [f"--{k}" for k in ("resume", "overwrite") if getattr(args, k)]
    code = benchmark.main(["--suite", "campaign", "--out", args.out, *extra])
    if code == 0:
        print(report(benchmark.read_rows(Path(args.out) / "episodes.csv")))
    return code


if __name__ == "__main__":
    raise SystemExit(main())
