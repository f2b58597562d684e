"""The Markdown tables and plots of a benchmark run, from its ``summary.json``.

``gridmpc-bench report RESULTS_DIR`` writes them; the runner writes ``summary.md`` with the
same code at the end of a run, and the README's and the docs' result tables are this
module's output for committed ``summary.json`` files (``tests/agents/test_report.py``
checks that they agree). Nothing here is typed by hand.

Conventions: units in the headers; rates of episodes or steps in per cent; a mean with its
95 % half-width is rounded to the half-width's second significant digit; an undefined
value (no episode had it, NaN) is ``-``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents.atomic import write_text_atomic

Column = tuple[str, str, str]
"""(header, metric, kind): kind ``episodes`` (a count of episodes with the event, its rate
and Wilson interval), ``share`` (a rate per step, in %), ``estimate`` (mean +- half-width)
or ``median`` (the mean of per-episode medians, no interval)."""

SUMMARY_COLUMNS: tuple[Column, ...] = (
    ("collisions", "collision", "episodes"),
    ("at fault", "collision_at_fault", "episodes"),
    ("flagged", "flagged", "episodes"),
    ("off road", "offroad", "episodes"),
    ("mean speed [m/s]", "mean_speed", "estimate"),
    ("min gap [m]", "min_gap", "estimate"),
    ("min TTC [s]", "min_ttc", "estimate"),
    ("RMS jerk [m/s^3]", "rms_jerk", "estimate"),
    ("failsafe steps [%]", "failsafe_rate", "share"),
    ("shield took over [%]", "intervention_rate", "share"),
    ("emergency steps [%]", "emergency_rate", "share"),
    ("planner p50 [ms]", "planner_ms_p50", "estimate"),
)
"""``summary.md``: every agent of every scenario, intervals included."""

RESULTS_COLUMNS: tuple[Column, ...] = (
    ("collisions", "collision", "count"),
    ("at fault", "collision_at_fault", "count"),
    ("flagged", "flagged", "count"),
    ("off road", "offroad", "count"),
    ("mean speed [m/s]", "mean_speed", "estimate"),
    ("min gap [m]", "min_gap", "estimate"),
    ("RMS jerk [m/s^3]", "rms_jerk", "estimate"),
    ("failsafe steps [%]", "failsafe_rate", "share"),
    ("shield took over [%]", "intervention_rate", "share"),
    ("emergency steps [%]", "emergency_rate", "share"),
    ("ms / step (p50)", "planner_ms_p50", "median"),
)
"""``results.md``: the README's table, counts without their intervals."""


MAX_DIGITS = 5
"""Significant digits of a mean at most (a spread of 1e-7 m/s is the noise of a preset)."""


def estimate(mean: float, half: float) -> str:
    """``mean ± half`` rounded to the half-width's second significant digit; the mean to
    three significant digits where the spread is nil or unknown."""
    if not math.isfinite(mean):
        return "-"
    if not math.isfinite(half) or half <= 1e-9 * max(abs(mean), 1.0):
        return _significant(mean, 3)
    digits = 1 - math.floor(math.log10(half))  # decimals that keep two digits of the half-width
    if digits <= 0:
        scale = 10.0**-digits
        return f"{round(mean / scale) * scale:.0f} ± {round(half / scale) * scale:.0f}"
    # No more than five significant digits of the mean: a spread below them is shown as a bound.
    cap = max(MAX_DIGITS - 1 - math.floor(math.log10(abs(mean))), 0) if mean else digits
    if digits > cap:
        return f"{mean:.{cap}f} ± <{10.0**-cap:.{cap}f}"
    return f"{mean:.{digits}f} ± {half:.{digits}f}"


def _significant(value: float, digits: int) -> str:
    if value == 0:
        return "0"
    decimals = max(digits - 1 - math.floor(math.log10(abs(value))), 0)
    return f"{value:.{decimals}f}"


def percent(rate: float) -> str:
    """A rate in per cent, to a tenth (two significant digits below 1 %)."""
    if not math.isfinite(rate):
        return "-"
    value = 100.0 * rate
    return f"{value:.1f} %" if value == 0 or value >= 1 else f"{_significant(value, 2)} %"


def cell(stats: dict[str, Any] | None, kind: str) -> str:
    """One table cell of a metric's summary entry (``summarize``'s mean, ci95, low, high, n)."""
    if not stats or not math.isfinite(stats.get("mean", math.nan)) or not stats.get("n", 0):
        return "-"
    mean, n = float(stats["mean"]), int(stats["n"])
    if kind == "count":
        return f"{round(mean * n)}/{n}"
    if kind == "episodes":
        low, high = (100.0 * float(stats[k]) for k in ("low", "high"))
        return f"{round(mean * n)}/{n} ({percent(mean)}; {low:.1f}-{high:.1f} %)"
    if kind == "share":
        return percent(mean)
    if kind == "median":
        return _significant(mean, 3)
    return estimate(mean, float(stats.get("ci95", math.nan)))


def split_key(key: str, entry: dict[str, Any] | None = None) -> tuple[str, str]:
    """'scenario/agent' -> (scenario, agent): the names the entry records (both may hold '/':
    a scenario's YAML path, ``sb3:models/x.zip``); for a summary from before they were
    recorded, the key split at its last '/'."""
    if entry is not None and "scenario" in entry and "agent" in entry:
        return str(entry["scenario"]), str(entry["agent"])
    scenario, agent = key.rsplit("/", 1)
    return scenario, agent


def summary_markdown(summary: dict[str, dict[str, Any]]) -> str:
    """``summary.md``: per scenario (in the run's order) and agent, every column of
    :data:`SUMMARY_COLUMNS`."""
    legend = (
        "Mean ± 95 % t half-width over the episodes. Collisions, at fault, flagged (a safety-monitor "
        "violation) and off road count episodes with the event: count/episodes (rate; 95 % Wilson interval). "
        "Failsafe and emergency steps: share of the steps. `-`: not defined (no episode had the value)."
    )
    return legend + "\n\n" + _table(summary, SUMMARY_COLUMNS) + "\n"


def results_table(summary: dict[str, dict[str, Any]], agents: Sequence[str] | None = None,
                  bold: str = "smpc_fmpc") -> str:  # fmt: skip
    """The README's table: :data:`RESULTS_COLUMNS`, agents in ``agents``' order."""
    return _table(summary, RESULTS_COLUMNS, agents, bold)


def _table(summary: dict[str, dict[str, Any]], columns: Sequence[Column], agents: Sequence[str] | None = None,
           bold: str | None = None) -> str:  # fmt: skip
    lines = ["| scenario | agent | episodes | errors | " + " | ".join(c[0] for c in columns) + " |",
             "|---|---|---|---|" + "---|" * len(columns)]  # fmt: skip
    names = [split_key(key, entry) for key, entry in summary.items()]
    for scenario in dict.fromkeys(s for s, _ in names):
        present = [a for s, a in names if s == scenario]
        order = [a for a in (agents or present) if a in present]
        for i, agent in enumerate(order):
            entry = summary[f"{scenario}/{agent}"]
            name = f"**{agent}**" if agent == bold else agent
            cells = [cell(entry.get(metric), kind) for _, metric, kind in columns]
            first = f"`{scenario}`" if i == 0 else ""
            lines.append(f"| {first} | {name} | {entry['episodes']} | {entry['errors']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def replays_section(folder: Path) -> str:
    """Links to the run's failure replays (``--record failures``), if it has any."""
    gifs = sorted((folder / "replays").glob("*.gif"))
    if not gifs:
        return ""
    lines = ["", "## Failure replays", "",
             "Every episode with a collision or a safety-monitor violation (`--record failures`; "
             "`gridmpc-replay RUN --episode K` redraws any episode):", ""]  # fmt: skip
    lines += [f"- [{gif.stem.replace('__', ' / ')}](replays/{gif.name})" for gif in gifs]
    return "\n".join(lines) + "\n"


def write_report(folder: Path, agents: Sequence[str] | None = None, bold: str = "smpc_fmpc",
                 plots: bool = True) -> list[Path]:  # fmt: skip
    """``summary.md``, ``results.md`` and (with ``plots``) ``plots/`` of the run in ``folder``,
    from its ``summary.json``; returns the paths written."""
    source = folder / "summary.json"
    if not source.is_file():
        raise FileNotFoundError(f"'{folder}' has no summary.json: is it a benchmark run's --out?")
    summary = json.loads(source.read_text())
    written = [folder / "summary.md", folder / "results.md"]
    write_text_atomic(written[0], summary_markdown(summary) + replays_section(folder))
    write_text_atomic(written[1], results_table(summary, agents, bold) + "\n")
    if plots:
        from agents.bench_plots import write_plots

        written += write_plots(summary, folder / "plots")
    return written


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="gridmpc-bench report",
        description="Write the Markdown tables (summary.md, results.md) and plots of a benchmark run from its "
        "summary.json.",
    )  # fmt: skip
    parser.add_argument("run", help="a benchmark output folder (with summary.json)")
    parser.add_argument("--agents", help="comma-separated agent order of results.md (default: as in the run)")
    parser.add_argument("--bold", default="smpc_fmpc", help="the agent set in bold (default: %(default)s)")
    parser.add_argument("--no-plots", action="store_true", help="skip the plots")
    args = parser.parse_args(argv)
    agents = [a.strip() for a in args.agents.split(",")] if args.agents else None
    try:
        written = write_report(Path(args.run), agents, args.bold, plots=not args.no_plots)
    except FileNotFoundError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print("wrote " + ", ".join(str(p) for p in written))
    return 0
