"""The README's results table, from a benchmark run's ``summary.json`` (never typed by hand).

Usage: ``python scripts/readme_table.py results/default [--agents smpc,smpc_fmpc,idm,ppo,sac] [--bold smpc_fmpc]``
prints the Markdown table: collisions and road departures as counts over the episodes,
the other columns as mean +- 95 % t half-width.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

COLUMNS = (
    ("collisions", "collision", "count"),
    ("off road", "offroad", "count"),
    ("mean speed [m/s]", "mean_speed", "2"),
    ("min gap [m]", "min_gap", "1"),
    ("RMS jerk [m/s^3]", "rms_jerk", "1"),
    ("failsafe steps", "failsafe_rate", "percent"),
    ("emergency steps", "emergency_rate", "percent"),
    ("ms / step (p50)", "planner_ms_p50", "mean2"),
)


def cell(stats: dict[str, Any] | None, kind: str, episodes: int) -> str:
    if not stats or not math.isfinite(stats.get("mean", math.nan)):
        return "-"
    mean = stats["mean"]
    if kind == "count":
        return f"{round(mean * stats.get('n', episodes))}/{stats.get('n', episodes)}"
    if kind == "percent":
        return f"{100 * mean:.1f} %"
    if kind == "mean2":
        return f"{mean:.2f}"
    digits = int(kind)
    return f"{mean:.{digits}f} ± {stats.get('ci95', math.nan):.{digits}f}"


def table(summary: dict[str, Any], agents: Sequence[str] | None = None, bold: str = "smpc_fmpc") -> str:
    lines = ["| scenario | agent | " + " | ".join(c[0] for c in COLUMNS) + " |", "|---|---|" + "---|" * len(COLUMNS)]
    scenarios = list(dict.fromkeys(key.rsplit("/", 1)[0] for key in summary))
    for scenario in scenarios:
        present = [key.rsplit("/", 1)[1] for key in summary if key.rsplit("/", 1)[0] == scenario]
        order = [a for a in (agents or present) if a in present]
        for i, agent in enumerate(order):
            stats = summary[f"{scenario}/{agent}"]
            name = f"**{agent}**" if agent == bold else agent
            cells = [cell(stats.get(metric), kind, stats["episodes"]) for _, metric, kind in COLUMNS]
            lines.append(f"| {f'`{scenario}`' if i == 0 else ''} | {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", help="a benchmark output folder (with summary.json)")
    parser.add_argument("--agents", help="comma-separated agent order (default: as in the run)")
    parser.add_argument("--bold", default="smpc_fmpc")
    args = parser.parse_args(argv)
    summary = json.loads((Path(args.run) / "summary.json").read_text())
    print(table(summary, args.agents.split(",") if args.agents else None, args.bold))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
