"""Two runs of the same episodes side by side: what a planner change costs or buys.

Pairs the episodes of two benchmark runs by (scenario, agent, seed) and writes, per
scenario and agent, the counts of both (monitor violations, at-fault and other
collisions, emergency steps) and the paired differences of mean speed and failsafe rate
with their 95 % intervals (t over the paired episodes), the median planner time, and the
steps that lost the certificate after it was held (``-`` for a run from before the metric).

Usage: ``python scripts/compare_runs.py BEFORE_DIR AFTER_DIR --out FILE.md
[--labels old,new]``: BEFORE_DIR and AFTER_DIR hold an ``episodes.csv`` (or
``episodes.csv.gz``) each.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from agents import benchmark
from agents.atomic import write_text_atomic
from agents.campaign_report import finite, number

Key = tuple[str, str, str]


def paired(before: Sequence[dict[str, Any]], after: Sequence[dict[str, Any]]) -> dict[tuple[str, str], list[tuple]]:
    """(scenario, agent) -> [(before row, after row)] of the episodes both ran without error."""
    ok = lambda rows: {(r["scenario"], r["agent"], str(r["seed"])): r for r in rows if r.get("status") == "ok"}  # noqa: E731
    a, b = ok(before), ok(after)
    out: dict[tuple[str, str], list[tuple]] = {}
    for key in a.keys() & b.keys():
        out.setdefault(key[:2], []).append((a[key], b[key]))
    order = {(r["scenario"], r["agent"]): i for i, r in reversed(list(enumerate(before)))}
    return dict(sorted(out.items(), key=lambda item: order[item[0]]))


def mean_change(pairs: list[tuple], metric: str) -> tuple[float, float, float, float]:
    """(before mean, after mean, paired difference, its 95 % half-width) over finite pairs."""
    x = np.array([[number(a, metric), number(b, metric)] for a, b in pairs], dtype=float)
    x = x[np.isfinite(x).all(axis=1)]
    if len(x) == 0:
        return (math.nan,) * 4
    diff = x[:, 1] - x[:, 0]
    half = math.nan
    if len(diff) > 1:
        half = float(stats.t.ppf(0.975, len(diff) - 1) * diff.std(ddof=1) / math.sqrt(len(diff)))
    return float(x[:, 0].mean()), float(x[:, 1].mean()), float(diff.mean()), half


def count(rows: list[dict[str, Any]], metric: str) -> int:
    return sum(number(r, metric) > 0 for r in rows)


def _total(rows: list[dict[str, Any]], metric: str) -> str:
    """The metric summed over the rows that have it, '-' where none does."""
    values = finite(rows, metric)
    return f"{sum(values):.0f}" if values else "-"


def markdown(pairs: dict[tuple[str, str], list[tuple]], labels: tuple[str, str]) -> str:
    old, new = labels
    lines = [f"| scenario | agent | episodes | flagged {old} / {new} | at fault {old} / {new} | "
             f"collisions {old} / {new} | emergency steps {old} / {new} | mean speed [m/s] {old} / {new} | "
             f"change [m/s] | failsafe steps [%] {old} / {new} | change [points] | planner p50 [ms] {old} / {new} | "
             f"certificate lost [steps] {old} / {new} |", "|---" * 13 + "|"]  # fmt: skip
    for (scenario, agent), both in pairs.items():
        a, b = [p[0] for p in both], [p[1] for p in both]
        counts = [f"{count(a, m)} / {count(b, m)}" for m in ("monitor_violations", "collision_at_fault", "collision")]
        steps = [sum(number(r, "emergency_steps") for r in rows) for rows in (a, b)]
        emergency = f"{steps[0]:.0f} / {steps[1]:.0f}"
        lost = " / ".join(_total(rows, "certificate_lost_steps") for rows in (a, b))
        s0, s1, ds, hs = mean_change(both, "mean_speed")
        f0, f1, df, hf = mean_change(both, "failsafe_rate")
        p0 = np.nanmedian([number(r, "planner_ms_p50") for r in a])
        p1 = np.nanmedian([number(r, "planner_ms_p50") for r in b])
        name = scenario.replace("family:", "")
        lines.append(f"| {name} | {agent} | {len(both)} | {' | '.join(counts)} | {emergency} | "
                     f"{s0:.2f} / {s1:.2f} | {ds:+.2f} ± {hs:.2f} | {100 * f0:.1f} / {100 * f1:.1f} | "
                     f"{100 * df:+.1f} ± {100 * hf:.1f} | {p0:.2f} / {p1:.2f} | {lost} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("--out", type=Path, required=True, help="the Markdown file to write")
    parser.add_argument("--labels", default="before,after", help="two comma-separated column labels")
    args = parser.parse_args(argv)
    labels = tuple(args.labels.split(","))
    if len(labels) != 2:
        parser.error(f"--labels: give two comma-separated labels, got {args.labels!r}")
    runs = [benchmark.read_run(folder) for folder in (args.before, args.after)]
    for folder, rows in zip((args.before, args.after), runs, strict=True):
        if not rows:
            parser.error(f"{folder}: no episodes.csv or episodes.csv.gz with episodes")
    pairs = paired(*runs)
    if not pairs:
        parser.error("the runs share no episode (scenario, agent, seed)")
    text = markdown(pairs, (labels[0], labels[1]))
    write_text_atomic(args.out, text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
