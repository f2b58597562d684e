"""Re-drive at this checkout the episodes of a run that a metric picks: what a planner change
does to exactly those episodes (episodes are deterministic: same seed, same trajectory).

Picks the episodes of RUN_DIR that ran without error and whose ``--where`` metric is above 0
(for example ``certificate_lost_steps`` or ``emergency_steps``), runs each again from its
seed, and writes their rows as the bench writes them to OUT_DIR/episodes.csv, with
OUT_DIR/run.json naming the run they came from, the metric and this checkout's git state.
``python scripts/compare_runs.py RUN_DIR OUT_DIR --out FILE.md`` then pairs them.

Usage: ``python scripts/redrive.py RUN_DIR --where METRIC --out OUT_DIR [--workers 2]``
(RUN_DIR holds ``episodes.csv`` or ``episodes.csv.gz``; OUT_DIR must not hold a run yet).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

from agents import benchmark
from agents.atomic import write_text_atomic
from agents.campaign_report import number
from agents.provenance import git_state


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a benchmark output folder (with episodes.csv or episodes.csv.gz)")
    parser.add_argument("--where", required=True, help="re-drive the episodes whose METRIC is above 0")
    parser.add_argument("--out", type=Path, required=True, help="a new folder for the re-driven episodes")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    rows = benchmark.read_run(args.run)
    if not rows:
        parser.error(f"{args.run}: no episodes.csv or episodes.csv.gz with episodes")
    if args.where not in rows[0]:
        parser.error(f"--where: the run's episodes have no column {args.where!r}")
    if (args.out / "episodes.csv").exists():
        parser.error(f"--out: {args.out} already holds a run (episodes.csv); give a new folder")
    if args.workers < 1:
        parser.error(f"--workers: must be >= 1, got {args.workers}")
    chosen = [r for r in rows if r.get("status") == "ok" and number(r, args.where) > 0]
    jobs = [benchmark.Job(r["scenario"], r["agent"], int(r["episode"]), int(r["seed"]),
                          benchmark.absolute_model(r["agent"])) for r in chosen]  # fmt: skip
    found = benchmark.parallel_map(benchmark.run_job, jobs, args.workers)
    args.out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.out / "episodes.csv", benchmark.rows_to_csv(found))
    provenance = {"from": str(args.run), "where": f"{args.where} > 0", "episodes": len(found), "git": git_state()}
    write_text_atomic(args.out / "run.json", json.dumps(provenance, indent=2) + "\n")
    errors = sum(r.get("status") != "ok" for r in found)
    print(f"{len(found)} episodes of {args.run} with {args.where} > 0 re-driven into {args.out} ({errors} errors)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
