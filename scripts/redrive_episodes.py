"""Drive again, at today's code, the episodes of a committed run that a fix can change.

A fix that acts only in some situation (an emergency step, a collision's classification)
leaves every episode without that situation as it was: the episodes are deterministic from
their seeds. This re-drives the episodes whose ``--where`` column is above zero, compares
each with its committed row, and writes ``redriven.csv`` (the new rows) and
``redriven.md`` (what changed) into ``--out``.

Usage: ``python scripts/redrive_episodes.py RUN_DIR --where emergency_steps --out DIR
[--workers 2]``. ``RUN_DIR`` holds the run's ``episodes.csv`` (or ``episodes.csv.gz``).
"""

from __future__ import annotations

import argparse
import csv
import gzip
import math
import subprocess
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents.atomic import write_text_atomic
from agents.benchmark import Job, absolute_model, parallel_map, rows_to_csv, run_job

COMPARED = ("status", "collision", "collision_at_fault", "offroad", "monitor_violations", "emergency_steps",
            "mean_speed", "rms_jerk", "intervention_rate")  # fmt: skip


def read_rows(path: Path) -> list[dict[str, Any]]:
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", newline="") as f:
        return [dict(row) for row in csv.DictReader(f)]


def _number(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _same(a: Any, b: Any) -> bool:
    x, y = _number(a), _number(b)
    if math.isnan(x) and math.isnan(y):
        return str(a) == str(b)
    return math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-12)


def selected(rows: Sequence[dict[str, Any]], where: str) -> list[dict[str, Any]]:
    if rows and where not in rows[0]:
        raise SystemExit(f"error: --where {where}: no such column (columns: {', '.join(rows[0])})")
    return [r for r in rows if _number(r.get(where)) > 0]


def _commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def report(old: Sequence[dict[str, Any]], new: Sequence[dict[str, Any]], where: str, commit: str) -> str:
    changed = [(a, b) for a, b in zip(old, new, strict=True) if not all(_same(a[c], b[c]) for c in COMPARED)]
    lines = [f"# Re-driven at `{commit}`: {len(new)} episodes with {where} > 0", "",
             f"{len(changed)} of them differ from the committed run in {', '.join(COMPARED)}.", ""]  # fmt: skip
    if changed:
        lines += ["| scenario | agent | seed | column | committed | re-driven |", "|---|---|---|---|---|---|"]
        for a, b in changed:
            for column in COMPARED:
                if not _same(a[column], b[column]):
                    where_ = f"| `{a['scenario']}` | {a['agent']} | {a['seed']}"
                    lines.append(f"{where_} | {column} | {a[column]} | {b[column]} |")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="a run's folder (with episodes.csv or episodes.csv.gz)")
    parser.add_argument("--where", required=True, help="re-drive the episodes whose column is > 0")
    parser.add_argument("--out", type=Path, required=True, help="folder for redriven.csv and redriven.md")
    parser.add_argument("--workers", type=int, default=1, help="parallel episodes (default: 1)")
    args = parser.parse_args(argv)
    source = next((p for p in (args.run / "episodes.csv", args.run / "episodes.csv.gz") if p.is_file()), None)
    if source is None:
        raise SystemExit(f"error: {args.run}: no episodes.csv or episodes.csv.gz")
    old = selected(read_rows(source), args.where)
    jobs = [Job(r["scenario"], r["agent"], int(r["episode"]), int(r["seed"]), absolute_model(r["agent"])) for r in old]
    new = parallel_map(run_job, jobs, args.workers)
    args.out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(args.out / "redriven.csv", rows_to_csv(new))
    text = report(old, new, args.where, _commit())
    write_text_atomic(args.out / "redriven.md", text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
