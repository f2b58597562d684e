"""Failure replays: an episode of a benchmark run re-driven from its seed and drawn as a GIF
(the vehicles, the SMPC plan, the failsafe plan and the SMPC's regions, frame by frame).

``gridmpc-bench --record failures`` writes one for every episode with a collision or a
safety-monitor violation into ``RESULTS_DIR/replays/`` while it runs: the seconds that lead
to the first failure (``LEAD_S`` before it to ``AFTER_S`` after), not the whole episode, so
that a suite where raw policies fail in most episodes records in minutes, not hours.
``gridmpc-replay RESULTS_DIR --episode K`` re-renders any episode of a finished run (the same
window of a failed one, ``--whole`` for all of it). An episode is deterministic in its seed,
so the replay is the episode the row describes.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

REPLAYS = "replays"
"""Sub-folder of a run's --out that holds its replays."""
RECORD_MODES = ("none", "failures")
LEAD_S = 8.0
"""Seconds a failure's replay shows before it: the approach and the decisions that led there."""
AFTER_S = 2.0
"""Seconds it shows after."""


def replay_name(scenario: str, agent: str, episode: int) -> str:
    """The file name of an episode's replay (no characters a file system or a URL minds)."""
    safe = re.sub(r"[^A-Za-z0-9._=-]+", "_", f"{scenario}__{agent}__{episode}")
    return f"{safe}.gif"


def is_failure(row: dict[str, Any]) -> bool:
    """A collision or a safety-monitor violation (an ``error`` row is not replayed: it has no log)."""
    return row.get("status") == "ok" and (_positive(row.get("collision")) or _positive(row.get("monitor_violations")))


def failure_window(row: dict[str, Any]) -> tuple[float, float] | None:
    """``(start, end)`` [s] of a failed episode's replay around its first collision or
    monitor violation; None for an episode without one (drawn whole)."""
    from agents.campaign_report import number

    times = [number(row, key) for key in ("collision_time", "first_violation_time")]
    times = [t for t in times if math.isfinite(t)]
    if not is_failure(row) or not times:
        return None
    first = min(times)
    return max(0.0, first - LEAD_S), first + AFTER_S


def draw(log: Any, folder: Path, scenario: str, agent: str, episode: int,
         window: tuple[float, float] | None = None) -> Path:  # fmt: skip
    """Write the GIF of an episode's log into ``folder`` (only ``window`` [s] of it if given)."""
    from agents.figures import animation

    return animation(log, folder / replay_name(scenario, agent, episode), window=window)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="gridmpc-replay", description="Re-render episodes of a benchmark run from their seeds as GIFs."
    )
    parser.add_argument("run", help="a benchmark output folder (with episodes.csv)")
    parser.add_argument("--episode", type=int, required=True, help="the episode number (the CSV's 'episode')")
    parser.add_argument("--scenario", help="only this scenario (default: every scenario with that episode)")
    parser.add_argument("--agent", help="only this agent (default: every agent)")
    parser.add_argument("--out", help=f"folder of the GIFs (default: RUN/{REPLAYS})")
    parser.add_argument(
        "--whole",
        action="store_true",
        help="the whole episode (default for a failed one: the seconds around the failure)",
    )
    args = parser.parse_args(argv)
    from agents import benchmark

    run = Path(args.run)
    csv_path = run / "episodes.csv"
    if not csv_path.is_file():
        print(f"error: '{run}' has no episodes.csv: is it a benchmark run's --out?", file=sys.stderr)
        return 2
    rows = [r for r in benchmark.read_rows(csv_path) if int(r["episode"]) == args.episode
            and args.scenario in (None, r["scenario"]) and args.agent in (None, r["agent"])]  # fmt: skip
    if not rows:
        print(f"error: no episode {args.episode} in {csv_path} with those filters", file=sys.stderr)
        return 2
    folder = Path(args.out) if args.out else run / REPLAYS
    for row in rows:
        job = benchmark.Job(row["scenario"], row["agent"], int(row["episode"]), int(row["seed"]),
                            benchmark.absolute_model(row["agent"]))  # fmt: skip
        log = benchmark.episode_log(job)
        window = None if args.whole else failure_window(row)
        print(draw(log, folder, job.scenario, job.agent, job.episode, window))
    return 0


def _positive(value: Any) -> bool:
    try:
        return float(value) > 0
    except (TypeError, ValueError):
        return False
