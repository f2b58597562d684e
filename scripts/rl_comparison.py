"""Learned against planned driving, one table over several suites (the README's comparison).

Per suite and agent, pooled over the suite's scenarios from the run's ``summary.json``
(written by ``gridmpc-bench``): episodes, collisions and those at fault, episodes the
safety monitor flagged, mean speed, RMS jerk, the share of steps the shield took over
(``shield:<agent>``), and the planner time per step. Counts are summed; the other figures
are means over the episodes (each scenario's mean weighted by its episodes). A figure a
suite cannot give (highway-env's traffic has no monitor and no fault) is "-".

Usage: ``python scripts/rl_comparison.py default=docs/results/runs/default
stock=docs/results/runs/stock [--agents ppo,shield:ppo,...] --markdown FILE.md
[--by-family FILE.md]``. A suite named twice pools the cells of both runs (agents run later
on the same seeds); a cell in both is refused. ``--by-family`` writes a second table: per
suite and agent, the at-fault and flagged episodes of each family (its TV behaviours and
options pooled; a scenario that is not a family is its own column) and, summed over the
suite, the episodes off the road, the emergency steps and the steps that lost the
certificate (``-``: a run from before the metric, or an agent without a planner).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents.atomic import write_text_atomic
from agents.report import split_key
from gridmpc_env.families import is_family, parse_family

MEANS = ("mean_speed", "rms_jerk", "intervention_rate", "planner_ms_p50")
COUNTS = ("collision", "collision_at_fault", "flagged")
SUITE_COUNTS = ("offroad", "emergency_steps", "certificate_lost_steps")  # the by-family table's last columns


def pooled(summary: dict[str, Any], agent: str) -> dict[str, Any] | None:
    """One agent's figures over every scenario of a run (None if it did not run there)."""
    cells = [cell for key, cell in summary.items() if split_key(key, cell)[1] == agent]
    if not cells:
        return None
    out: dict[str, Any] = {"episodes": sum(c["episodes"] for c in cells), "errors": sum(c["errors"] for c in cells)}
    for metric in COUNTS:
        total = _total(cells, metric)
        out[metric] = None if total is None else (total, sum(c[metric]["n"] for c in cells))
    for metric in MEANS:
        parts = [c[metric] for c in cells if c[metric]["n"] and math.isfinite(c[metric]["mean"])]
        n = sum(p["n"] for p in parts)
        out[metric] = sum(p["mean"] * p["n"] for p in parts) / n if n else None
    return out


def _count(value: tuple[int, int] | None) -> str:
    return "-" if value is None else f"{value[0]}/{value[1]}"


def _mean(value: float | None, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def table(runs: dict[str, dict[str, Any]], agents: Sequence[str]) -> str:
    lines = ["| suite | agent | episodes | errors | collisions | at fault | flagged | mean speed [m/s] | "
             "RMS jerk [m/s^3] | shield took over [%] | ms / step (p50) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for suite, summary in runs.items():
        first = True
        for agent in agents:
            figures = pooled(summary, agent)
            if figures is None:
                continue
            share = figures["intervention_rate"]
            lines.append(
                f"| {suite if first else ''} | {agent} | {figures['episodes']} | {figures['errors']} | "
                f"{_count(figures['collision'])} | {_count(figures['collision_at_fault'])} | "
                f"{_count(figures['flagged'])} | {_mean(figures['mean_speed'], 2)} | {_mean(figures['rms_jerk'], 2)} | "
                f"{'-' if share is None else f'{100 * share:.1f}'} | {_mean(figures['planner_ms_p50'], 2)} |"
            )
            first = False
    return "\n".join(lines) + "\n"


def family(scenario: str) -> str:
    """The family a scenario draws from (``family:cut_in:tv_behaviour=responsible`` ->
    ``cut_in``), or the scenario itself."""
    return parse_family(scenario).name if is_family(scenario) else scenario


def _total(cells: Sequence[dict[str, Any]], metric: str) -> int | None:
    """A per-episode metric summed over the cells' episodes (None where no cell has it: a
    run from before the metric, or an agent without a planner)."""
    parts = [c[metric] for c in cells if metric in c and c[metric]["n"]]
    return round(sum(p["mean"] * p["n"] for p in parts)) if parts else None


def family_table(runs: dict[str, dict[str, Any]], agents: Sequence[str]) -> str:
    """Per suite and agent: at fault / flagged episodes of each family; over the suite, the
    episodes off the road, the emergency steps and the steps that lost the failsafe
    certificate after the first (thesis 3.6 promises none)."""
    lines = []
    for suite, summary in runs.items():
        cells = [(family(scenario), agent, c) for scenario, agent, c in
                 ((*split_key(key, c), c) for key, c in summary.items())]  # fmt: skip
        families = list(dict.fromkeys(f for f, _, _ in cells))
        columns = [f"`{f}`" for f in families] + ["off road", "emergency steps", "certificate lost [steps]"]
        lines += [f"| {suite}: agent | " + " | ".join(columns) + " |",
                  "|---|" + "---|" * len(columns)]  # fmt: skip
        for agent in agents:
            mine = [(f, c) for f, a, c in cells if a == agent]
            if not mine:
                continue
            row = []
            for name in families:
                part = [c for f, c in mine if f == name]
                episodes = sum(c["episodes"] for c in part)
                row.append(f"{_count_or_dash(_total(part, 'collision_at_fault'))} / "
                           f"{_count_or_dash(_total(part, 'flagged'))} of {episodes}")  # fmt: skip
            everywhere = [c for _, c in mine]
            suite_wide = [_count_or_dash(_total(everywhere, metric)) for metric in SUITE_COUNTS]
            lines.append(f"| {agent} | " + " | ".join(row + suite_wide) + " |")
        lines.append("")
    return "Per family: at-fault / flagged episodes of the family's episodes.\n\n" + "\n".join(lines)


def _count_or_dash(value: int | None) -> str:
    return "-" if value is None else str(value)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "runs",
        nargs="+",
        help="SUITE=RUN_DIR (a folder with summary.json), in table order; a SUITE again adds its cells",
    )
    parser.add_argument("--agents", help="comma-separated, in table order (default: every agent of the runs)")
    parser.add_argument("--markdown", type=Path, required=True)
    parser.add_argument("--by-family", type=Path, help="also write the per-family table here")
    args = parser.parse_args(argv)
    runs: dict[str, dict[str, Any]] = {}
    for spec in args.runs:
        suite, sep, folder = spec.partition("=")
        path = Path(folder) / "summary.json"
        if not sep or not suite:
            parser.error(f"'{spec}': expected SUITE=RUN_DIR")
        if not path.is_file():
            parser.error(f"'{spec}': no summary.json in {folder}")
        summary = json.loads(path.read_text())
        shared = sorted(set(summary) & set(runs.get(suite, {})))
        if shared:
            parser.error(f"'{spec}': {shared[0]} is in an earlier run of suite '{suite}' too")
        runs[suite] = {**runs.get(suite, {}), **summary}  # a suite named twice: its runs' cells together
    agents = (
        args.agents.split(",")
        if args.agents
        else list(dict.fromkeys(split_key(k, c)[1] for summary in runs.values() for k, c in summary.items()))
    )
    text = table(runs, agents)
    write_text_atomic(args.markdown, text)
    print(text)
    if args.by_family:
        by_family = family_table(runs, agents)
        write_text_atomic(args.by_family, by_family)
        print(by_family)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
