"""The command line every campaign script shares: run (or resume) a suite through the
benchmark runner, keep its wall time, then write the script's own report.

``scripts/hard_traffic.py`` and ``scripts/failsafe_campaign.py`` differ only in their
suite, their tables and their plot; this module holds the rest once.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from agents import benchmark
from agents.atomic import write_text_atomic

Report = Callable[[Path, dict[str, Any], str], str]
"""``write_report(out, wall, suite) -> text``: a script's tables from a finished run."""


def main(description: str, suite: str, out: str, write_report: Report, argv: Sequence[str] | None = None) -> int:
    """Parse the campaign options, run the suite unless ``--report``, print the report."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--suite", default=suite, help=f"the suite to run (default: {suite})")
    parser.add_argument("--episodes", type=int, help="episodes per scenario and agent (default: the suite's)")
    parser.add_argument("--seed", type=int, help="seed of the first episode (default: the suite's declared one)")
    parser.add_argument("--workers", type=int, help="parallel episodes (default: the suite's)")
    parser.add_argument("--scenarios", help="comma-separated subset of the suite's scenarios")
    parser.add_argument("--agents", help="comma-separated subset of the suite's agents")
    parser.add_argument("--executor", default="local", help="local (process pool) or ray")
    parser.add_argument("--ray-address", help="address of a running Ray cluster (with --executor ray)")
    parser.add_argument("--resume", action="store_true", help="keep the finished episodes of an earlier run")
    parser.add_argument("--overwrite", action="store_true", help="replace the results already in --out")
    parser.add_argument("--report", action="store_true", help="only redraw the report of an existing run")
    parser.add_argument("--out", default=out)
    args = parser.parse_args(argv)
    folder = Path(args.out)
    if not args.report:
        code = run(args, folder)
        if code != 0:
            return code
    print(write_report(folder, read_wall(folder), args.suite))
    return 0


def run(args: argparse.Namespace, out: Path) -> int:
    """Run the suite with the given options; add this run's time and episodes to ``wall.json``
    (on ``--resume``, to the earlier runs' figures)."""
    options = (("episodes", args.episodes), ("seed", args.seed), ("workers", args.workers),
               ("scenarios", args.scenarios), ("agents", args.agents), ("executor", args.executor),
               ("ray-address", args.ray_address))  # fmt: skip
    extra = [f"--{k}={v}" for k, v in options if v is not None]
    before = len(benchmark.read_rows(out / "episodes.csv")) if args.resume else 0
    start = time.perf_counter()
    flags = [f"--{name}" for name in ("resume", "overwrite") if getattr(args, name)]
    code = benchmark.main(["--suite", args.suite, "--out", str(out), "--no-plots", *extra, *flags])
    if code != 0:
        return code
    rows = benchmark.read_rows(out / "episodes.csv")
    previous = read_wall(out) if args.resume and (out / "wall.json").is_file() else {}
    wall = {"seconds": previous.get("seconds", 0.0) + time.perf_counter() - start,
            "episodes": previous.get("episodes", 0) + len(rows) - before,
            "workers": args.workers or benchmark.load_suite(args.suite).workers, "executor": args.executor}  # fmt: skip
    write_text_atomic(out / "wall.json", json.dumps(wall))
    return 0


def read_wall(out: Path) -> dict[str, Any]:
    """The run's wall time and episodes (NaN seconds if it never finished)."""
    path = out / "wall.json"
    if not path.is_file():
        return {"seconds": math.nan, "episodes": 0, "workers": 0}
    wall: dict[str, Any] = json.loads(path.read_text())
    return wall
