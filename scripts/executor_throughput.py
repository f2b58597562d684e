"""Episodes per minute of the runner's two executors, back to back on the same episodes:
the local process pool against Ray tasks on a running cluster (issue 14's moonshot).

Runs ``gridmpc-bench --suite SUITE --episodes N --seed SEED --workers W`` with ``--executor
local`` and with ``--executor ray --ray-address ADDRESS``, ``--rounds`` times in turns
(local, Ray, then Ray, local, ...), timing each whole command (start-up included), checks
that both wrote the same episodes (every column but the timings), and writes a Markdown
table. The machine should be otherwise idle; the ratio is what to read.

Usage: ``ray start --head --num-cpus 2`` then ``python scripts/executor_throughput.py
--out results/throughput`` (defaults: the failsafe suite, 10 episodes per scenario and
agent, development seeds from 920000, 2 workers, 2 rounds).
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import time
from pathlib import Path

TIMING_COLUMNS = ("ms", "time", "wall")
"""Columns whose names contain these differ between runs by nature."""


def _episodes(path: Path) -> dict[tuple[str, str, str], dict[str, str]]:
    with path.open() as f:
        return {
            (r["scenario"], r["agent"], r["seed"]): {
                k: v for k, v in r.items() if not any(t in k for t in TIMING_COLUMNS)
            }
            for r in csv.DictReader(f)
        }


def run(executor: str, out: Path, args: argparse.Namespace) -> float:
    command = [sys.executable, "-m", "agents.benchmark", "--suite", args.suite, "--episodes", str(args.episodes),
               "--seed", str(args.seed), "--workers", str(args.workers), "--executor", executor, "--out", str(out),
               "--no-plots"]  # fmt: skip
    if executor == "ray" and args.ray_address != "none":
        command += ["--ray-address", args.ray_address]
    start = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--suite", default="failsafe", help="suite to run (default: %(default)s)")
    parser.add_argument("--episodes", type=int, default=10, help="episodes per scenario and agent (default: 10)")
    parser.add_argument("--seed", type=int, default=920_000, help="first seed, a development one (default: 920000)")
    parser.add_argument("--workers", type=int, default=2, help="parallel episodes (default: 2)")
    parser.add_argument("--rounds", type=int, default=2, help="pairs of runs, in turns (default: 2)")
    parser.add_argument("--ray-address", default="auto",
                        help="Ray cluster address; 'none' starts a Ray of its own per run (default: auto)")  # fmt: skip
    parser.add_argument("--out", type=Path, required=True, help="folder for the runs and throughput.md")
    args = parser.parse_args(argv)
    rows, reference = [], None
    for k in range(args.rounds):
        for executor in ("local", "ray") if k % 2 == 0 else ("ray", "local"):
            out = args.out / f"{executor}{k}"
            seconds = run(executor, out, args)
            episodes = _episodes(out / "episodes.csv")
            reference = reference or episodes
            same = episodes == reference
            rows.append((k + 1, executor, len(episodes), seconds, same))
            print(f"round {k + 1} {executor}: {len(episodes)} episodes in {seconds:.0f} s "
                  f"({len(episodes) / seconds * 60:.0f} per min), same episodes: {same}", flush=True)  # fmt: skip
    rate = {
        e: sum(r[2] for r in rows if r[1] == e) / sum(r[3] for r in rows if r[1] == e) * 60 for e in ("local", "ray")
    }
    lines = [f"# Executor throughput: `--suite {args.suite} --episodes {args.episodes} --seed {args.seed} "
             f"--workers {args.workers}`", "",
             "| round | executor | episodes | wall [s] | episodes per minute | same episodes as the first run |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    lines += [
        f"| {k} | {e} | {n} | {s:.0f} | {n / s * 60:.0f} | {'yes' if same else 'no'} |" for k, e, n, s, same in rows
    ]
    ratio = rate["ray"] / rate["local"]
    lines += ["", f"Overall: local {rate['local']:.0f}, Ray {rate['ray']:.0f} episodes per minute "
              f"(Ray / local {ratio:.2f}x), whole commands timed, start-up included.", ""]  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "throughput.md").write_text("\n".join(lines))
    print("\n".join(lines))
    return 0 if all(r[4] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
