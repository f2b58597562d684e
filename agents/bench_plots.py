"""Comparison plots of a benchmark summary: bar charts with 95 % CIs, speed vs collision rate."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from agents.atomic import atomic_path

BAR_METRICS = (
    ("collision", "collision rate [-]"),
    ("mean_speed", "mean speed [m/s]"),
    ("min_gap", "min bumper gap [m]"),
    ("rms_jerk", "RMS jerk [m/s^3]"),
    ("failsafe_rate", "failsafe-applied rate [-]"),
    ("planner_ms_p50", "policy time per step, median [ms]"),
)


def _split(summary: dict[str, Any]) -> tuple[list[str], list[str]]:
    scenarios = sorted({k.split("/", 1)[0] for k in summary})
    agents: list[str] = []
    for key in summary:
        agent = key.split("/", 1)[1]
        if agent not in agents:
            agents.append(agent)
    return scenarios, agents


def _interval(m: dict[str, float]) -> tuple[float, float, float]:
    """Mean and the distances down / up to the interval ends (0 where unknown)."""
    mean = m["mean"]
    low, high = m.get("low", math.nan), m.get("high", math.nan)
    down = mean - low if math.isfinite(low) else 0.0
    up = high - mean if math.isfinite(high) else 0.0
    return mean, max(down, 0.0), max(up, 0.0)


def collision_rate_errorbar(ax: Any, x: Any, points: list[dict[str, float]], label: str) -> None:
    """Collision rate against ``x`` with its Wilson interval (``collision_rate`` / ``_low`` / ``_high``)."""
    rate = np.array([p["collision_rate"] for p in points])
    low = np.array([p["collision_low"] for p in points])
    high = np.array([p["collision_high"] for p in points])
    ax.errorbar(x, rate, yerr=[rate - low, high - rate], marker="o", capsize=3, label=label)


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
    fig, axes = plt.subplots(2, 3, figsize=(15, 7.5))
    width = 0.8 / max(len(agents), 1)
    x = np.arange(len(scenarios))
    for ax, (metric, label) in zip(axes.ravel(), BAR_METRICS, strict=True):
        for j, agent in enumerate(agents):
            means: list[float] = []
            errs: list[list[float]] = [[], []]
            for scenario in scenarios:
                m = summary.get(f"{scenario}/{agent}", {}).get(metric)
                mean, down, up = _interval(m) if m and math.isfinite(m["mean"]) else (math.nan, 0.0, 0.0)
                means.append(mean)
                errs[0].append(down)
                errs[1].append(up)
            ax.bar(x + (j - (len(agents) - 1) / 2) * width, means, width, yerr=errs, capsize=2, label=agent)
        ax.set_xticks(x, [s.replace("_", "\n", 1) for s in scenarios], fontsize=8)
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Per scenario and agent: mean and 95 % interval (rates: Wilson; others: t)")
    fig.tight_layout()
    save_figure(fig, path)


def speed_vs_collision(summary: dict[str, Any], path: Path) -> None:
    """One panel per scenario: each agent's mean speed against its collision rate, with intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenarios, agents = _split(summary)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    cols = min(len(scenarios), 4)
    rows = -(-len(scenarios) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.6 * rows), squeeze=False)
    for ax, scenario in zip(axes.ravel(), scenarios, strict=False):
        for j, agent in enumerate(agents):
            entry = summary.get(f"{scenario}/{agent}")
            if not entry or not math.isfinite(entry["mean_speed"]["mean"]):
                continue
            c, cd, cu = _interval(entry["collision"])
            v, vd, vu = _interval(entry["mean_speed"])
            color = colors[j % len(colors)]
            ax.errorbar(c, v, xerr=[[cd], [cu]], yerr=[[vd], [vu]], fmt="o", color=color, capsize=2, label=agent)
            ax.annotate(agent, (c, v), textcoords="offset points", xytext=(5, 4), fontsize=7, color=color)
        n = max(summary[k]["episodes"] for k in summary if k.startswith(f"{scenario}/"))
        # stock ids carry their overrides after colons: one per line keeps the titles apart
        ax.set_title(f"{scenario.replace(':', chr(10))} ({n} episodes)", fontsize=9)
        ax.set(xlabel="collision rate [-]", ylabel="mean speed [m/s]")
        ax.set_xlim(-0.03, max(ax.get_xlim()[1], 0.1))
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(scenarios) :]:
        ax.set_visible(False)
    fig.suptitle("Speed against safety (up and left is better; bars: 95 % intervals, Wilson for the rate)")
    fig.tight_layout()
    save_figure(fig, path)


def write_plots(summary: dict[str, Any], folder: Path) -> list[Path]:
    """``bars.png`` and ``speed_vs_collision.png`` in ``folder``; returns their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / "bars.png", folder / "speed_vs_collision.png"]
    bar_charts(summary, paths[0])
    speed_vs_collision(summary, paths[1])
    return paths
