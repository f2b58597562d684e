"""Comparison plots of a benchmark summary: bar charts with 95 % CIs, speed vs collision rate."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from agents.atomic import atomic_path
from agents.plot_style import agent_color, agent_hatch, agent_label, agent_marker
from agents.report import split_key

BAR_METRICS = (
    ("collision", "episodes with a collision [%]", 100.0),
    ("mean_speed", "mean speed [m/s]", 1.0),
    ("min_gap", "min bumper gap [m]", 1.0),
    ("rms_jerk", "RMS jerk [m/s^3]", 1.0),
    ("failsafe_rate", "steps on the failsafe [%]", 100.0),
    ("planner_ms_p50", "policy time per step, median [ms]", 1.0),
)
"""(metric, axis label with unit, scale from the summary's unit)."""


def _split(summary: dict[str, Any]) -> tuple[list[str], list[str]]:
    """Scenarios and agents in the run's order."""
    keys = [split_key(key, entry) for key, entry in summary.items()]
    return list(dict.fromkeys(k[0] for k in keys)), list(dict.fromkeys(k[1] for k in keys))


LEGEND_COLUMNS = 6
"""Most legend entries per row: a row of 11 agents' names is wider than the figure."""


def _legend(fig: Any, handles: list[Any], labels: list[str]) -> float:
    """The figure's legend below the panels, as many entries a row as fit its width (about
    0.08 in per character at matplotlib's default 10 pt, 0.6 in for the marker and the gap);
    returns the share of the figure's height its rows need."""
    entry = 0.6 + 0.08 * max((len(label) for label in labels), default=1)
    ncol = max(1, min(len(labels), LEGEND_COLUMNS, int(fig.get_figwidth() // entry)))
    fig.legend(handles, labels, loc="lower center", ncol=ncol, frameon=False)
    rows = -(-max(len(labels), 1) // ncol)
    return min(0.4, rows * 0.3 / fig.get_figheight())


def _wrap(scenario: str, width: int = 18) -> str:
    """A scenario name on short lines, so that neighbouring labels do not run into each
    other: a line per colon (stock ids and families carry their options after them), long
    parts broken after an underscore or an option's ``=`` (not before a short value)."""
    lines = []
    for part in scenario.split(":"):
        line = ""
        for word in re.findall(r"[^_=]+[_=]?", part):
            if line and len(line) + len(word) > width and len(word) > 3:  # "count=3" stays whole
                lines.append(line)
                line = word
            else:
                line += word
        lines.append(line)
    return "\n".join(lines)


def _tick_labels(scenarios: list[str], width: int) -> list[str]:
    """Wrapped scenario names without the parts every one of them starts with (``family:``)."""
    parts = [s.split(":") for s in scenarios]
    common = 0
    while len(scenarios) > 1 and all(len(p) > common + 1 and p[common] == parts[0][common] for p in parts):
        common += 1
    return [_wrap(":".join(p[common:]), width) for p in parts]


def _interval(m: dict[str, float]) -> tuple[float, float, float]:
    """Mean and the distances down / up to the interval ends (0 where unknown)."""
    mean = m["mean"]
    low, high = m.get("low", math.nan), m.get("high", math.nan)
    down = mean - low if math.isfinite(low) else 0.0
    up = high - mean if math.isfinite(high) else 0.0
    return mean, max(down, 0.0), max(up, 0.0)


def collision_rate_errorbar(ax: Any, x: Any, points: list[dict[str, float]], label: str, color: str | None = None
                            ) -> None:  # fmt: skip
    """Collision rate against ``x`` with its Wilson interval (``collision_rate`` / ``_low`` / ``_high``)."""
    rate = np.array([p["collision_rate"] for p in points])
    low = np.array([p["collision_low"] for p in points])
    high = np.array([p["collision_high"] for p in points])
    ax.errorbar(x, rate, yerr=[rate - low, high - rate], marker="o", capsize=3, label=label, color=color)


def save_figure(fig: Any, path: Path, dpi: int = 110) -> None:
    """Save a matplotlib figure atomically (a reader never sees half a PNG) and close it."""
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi)
    plt.close(fig)


def bar_charts(summary: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenarios, agents = _split(summary)
    # Wider with many scenarios: each group of bars keeps room for its label.
    fig, axes = plt.subplots(2, 3, figsize=(max(15.0, 2.4 * len(scenarios)), 7.5))
    width = 0.8 / max(len(agents), 1)
    x = np.arange(len(scenarios))
    for ax, (metric, label, scale) in zip(axes.ravel(), BAR_METRICS, strict=True):
        for j, agent in enumerate(agents):
            means: list[float] = []
            errs: list[list[float]] = [[], []]
            for scenario in scenarios:
                m = summary.get(f"{scenario}/{agent}", {}).get(metric)
                mean, down, up = _interval(m) if m and math.isfinite(m["mean"]) else (math.nan, 0.0, 0.0)
                means.append(mean * scale)
                errs[0].append(down * scale)
                errs[1].append(up * scale)
            ax.bar(x + (j - (len(agents) - 1) / 2) * width, means, width, yerr=errs, capsize=2,
                   color=agent_color(agent), hatch=agent_hatch(agent), edgecolor="white", linewidth=0,
                   label=agent_label(agent))  # fmt: skip
        ax.set_xticks(x, _tick_labels(scenarios, 12), fontsize=7)
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    bottom = _legend(fig, *axes[0, 0].get_legend_handles_labels())
    fig.suptitle("Per scenario and agent: mean and 95 % interval (rates: Wilson; others: t)")
    fig.tight_layout(rect=(0.0, bottom, 1.0, 1.0))
    save_figure(fig, path)


def speed_vs_collision(summary: dict[str, Any], path: Path) -> None:
    """One panel per scenario: each agent's mean speed against its collision rate, with intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenarios, agents = _split(summary)
    cols = min(len(scenarios), 4)
    rows = -(-len(scenarios) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.6 * rows), squeeze=False)
    handles: dict[str, Any] = {}
    for ax, scenario in zip(axes.ravel(), scenarios, strict=False):
        for agent in agents:
            entry = summary.get(f"{scenario}/{agent}")
            if not entry or not math.isfinite(entry["mean_speed"]["mean"]):
                continue
            c, cd, cu = (100.0 * value for value in _interval(entry["collision"]))
            v, vd, vu = _interval(entry["mean_speed"])
            handles[agent] = ax.errorbar(c, v, xerr=[[cd], [cu]], yerr=[[vd], [vu]], fmt=agent_marker(agent),
                                         capsize=2, color=agent_color(agent), label=agent_label(agent))  # fmt: skip
        n = max(summary[k]["episodes"] for k in summary if k.startswith(f"{scenario}/"))
        ax.set_title(f"{_wrap(scenario, 28)}\n({n} episodes)", fontsize=8)
        ax.set(xlabel="episodes with a collision [%]", ylabel="mean speed [m/s]")
        ax.set_xlim(-3.0, max(ax.get_xlim()[1], 10.0))
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(scenarios) :]:
        ax.set_visible(False)
    # One legend for the figure: labels beside the points overlapped where agents were close.
    bottom = _legend(fig, list(handles.values()), [agent_label(a) for a in handles])
    fig.suptitle("Speed against safety (up and left is better; bars: 95 % intervals, Wilson for the rate)")
    fig.tight_layout(rect=(0.0, bottom, 1.0, 1.0))
    save_figure(fig, path)


def write_plots(summary: dict[str, Any], folder: Path) -> list[Path]:
    """``bars.png`` and ``speed_vs_collision.png`` in ``folder``; returns their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / "bars.png", folder / "speed_vs_collision.png"]
    bar_charts(summary, paths[0])
    speed_vs_collision(summary, paths[1])
    return paths
