"""Hard traffic, honestly measured: the ``hard`` suite (five hard families, each with
responsible and with non-reactive TVs; SMPC alone, SMPC + FMPC and IDM on the same seeds),
reported per family, TV behaviour and agent.

Writes the runner's files plus ``hard.md`` (the table: episodes, errors, collisions at
fault and not by kind, monitor violations, speed, smallest body distance, redraws; the
errored episodes; the share of SMPC-alone at-fault collisions the monitor flagged before
the contact; the first causes of SMPC + FMPC's violations), ``causes.md`` (one line per
SMPC + FMPC episode with a violation or an at-fault collision), ``hard.json`` and
``hard.png``. ``--report`` redraws them from an existing run.

Usage: ``python scripts/hard_traffic.py [--episodes 200] [--workers 2] [--resume] --out results/hard``
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents import benchmark, campaign_cli, campaign_report
from agents.atomic import write_text_atomic
from agents.bench_plots import save_figure
from agents.campaign_report import cell
from agents.plot_style import agent_color
from gridmpc_env.families import expand_families

COLUMNS = ("episodes", "errors", "collisions at fault (kind)", "not at fault (kind)", "episodes with violations",
           "violation steps", "mean speed [m/s]", "min distance [m]", "start redraws")  # fmt: skip


def _short(scenario: str) -> str:
    return scenario.replace("family:", "").replace(":tv_behaviour=", ", ")


AGENT_NAMES = campaign_report.AGENT_NAMES


def summary(figures: dict[str, Any]) -> str:
    """One row per family and TV behaviour, one column group per agent: collisions at fault /
    not at fault / episodes with monitor violations, and the mean speed."""
    agents = list(dict.fromkeys(a for s in figures.values() for a in s))
    head = " | ".join(f"{AGENT_NAMES.get(a, a)}: at fault / not / flagged" for a in agents)
    speeds = " / ".join(AGENT_NAMES.get(a, a) for a in agents)
    lines = [f"| family, TV behaviour | {head} | mean speed [m/s], {speeds} |", "|---|" + "---|" * (len(agents) + 1)]
    for scenario, by_agent in figures.items():
        cells = [f"{t['at_fault']} / {t['not_at_fault']} / {cell(t['violation_episodes'])}" if t else "-"
                 for t in (by_agent.get(a) for a in agents)]  # fmt: skip
        speed = " / ".join(cell(by_agent[a]["mean_speed"], 1) if a in by_agent else "-" for a in agents)
        lines.append(f"| {_short(scenario)} | " + " | ".join(cells) + f" | {speed} |")
    return "\n".join(lines)


def markdown(rows: Sequence[dict[str, Any]], figures: dict[str, Any], wall: dict[str, float]) -> str:
    lines = ["| family, TV behaviour | agent | " + " | ".join(COLUMNS) + " |", "|---|---|" + "---|" * len(COLUMNS)]
    for scenario, agents in figures.items():
        for agent, t in agents.items():
            cells = [t["episodes"], t["errors"], campaign_report.kinds_cell(t["at_fault_kinds"]),
                     campaign_report.kinds_cell(t["not_at_fault_kinds"]), t["violation_episodes"], t["violation_steps"],
                     t["mean_speed"], t["min_distance"], t["start_redraws"]]  # fmt: skip
            lines.append(f"| {_short(scenario)} | {agent} | " + " | ".join(cell(c) for c in cells) + " |")
    episodes = max((t["episodes"] for s in figures.values() for t in s.values()), default=0)
    out = ["# Hard traffic", "", f"{episodes} episodes per family, TV behaviour and agent. Collisions count episodes "
           "(an episode ends at its first); flagged: episodes with a safety-monitor violation.", "",
           summary(figures), "", "## Per family, TV behaviour and agent", "", "\n".join(lines), ""]  # fmt: skip
    errored = campaign_report.errors(rows)
    out += [f"**Errored episodes: {len(errored)}.**", *[f"- {line}" for line in errored], ""]
    early, total = campaign_report.flagged_before_contact([r for r in rows if r["agent"] == "smpc"])
    share = f"{early}/{total} ({100 * early / total:.0f} %)" if total else "0/0"
    out += [f"**SMPC-alone at-fault collisions with a monitor violation before the contact: {share}.**", ""]
    counts = campaign_report.cause_counts(rows, "smpc_fmpc")
    out += ["**SMPC + FMPC: what the monitor saw first, per episode with violations** (all lines in `causes.md`):", ""]
    out += [f"- {n} x {text}" for text, n in counts.most_common()]
    rate = wall["episodes"] / max(wall["seconds"], 1e-9) * 60
    out += ["", f"Wall time {wall['seconds'] / 60:.1f} min for {wall['episodes']} episodes "
            f"({rate:.0f} episodes per minute, {wall['workers']} workers)."]  # fmt: skip
    return "\n".join(out) + "\n"


def plot(figures: dict[str, Any], path: Path) -> None:
    """Per family and TV behaviour, for each agent: at-fault and other collisions, and the
    episodes with monitor violations, as shares of the episodes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    scenarios = list(figures)
    agents = list(dict.fromkeys(a for s in figures.values() for a in s))
    fig, axes = plt.subplots(1, 2, figsize=(15, 4.8), sharex=True)
    width = 0.8 / max(len(agents), 1)
    x = np.arange(len(scenarios))
    for j, agent in enumerate(agents):
        colour = agent_color(agent)
        shift = x + (j - (len(agents) - 1) / 2) * width

        def share(key: str, agent: str = agent) -> list[float]:
            return [figures[s][agent][key] / max(figures[s][agent]["episodes"], 1) if agent in figures[s] else 0.0
                    for s in scenarios]  # fmt: skip

        axes[0].bar(shift, share("at_fault"), width, color=colour, label=f"{agent}: at fault")
        axes[0].bar(shift, share("not_at_fault"), width, bottom=share("at_fault"), color=colour, alpha=0.35,
                    hatch="//", label=f"{agent}: not at fault")  # fmt: skip
        axes[1].bar(shift, [np.nan_to_num(v) for v in share("violation_episodes")], width, color=colour, label=agent)
    axes[0].set(
        ylabel="share of episodes with a collision [-]", title="collisions (at fault solid, not at fault hatched)"
    )
    axes[1].set(ylabel="share of episodes [-]", title="episodes with a safety-monitor violation")
    for ax in axes:
        ax.set_xticks(x, [_short(s) for s in scenarios], rotation=35, ha="right", fontsize=8)
        ax.set_ylim(0.0, 1.05)
        ax.grid(alpha=0.3, axis="y")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0.0, 0.07, 1.0, 1.0))
    save_figure(fig, path)


def write_report(out: Path, wall: dict[str, float], suite: str = "hard") -> str:
    rows = benchmark.read_rows(out / "episodes.csv")
    spec = benchmark.load_suite(suite)
    figures = campaign_report.table(rows, expand_families(list(spec.scenarios)), spec.agents)
    text = markdown(rows, figures, wall)
    write_text_atomic(out / "hard.md", text)
    causes = campaign_report.cause_lines(rows, "smpc_fmpc")
    write_text_atomic(out / "causes.md", "# SMPC + FMPC: violations and at-fault collisions\n\n"
                      + "".join(f"- {line}\n" for line in causes))  # fmt: skip
    early, total = campaign_report.flagged_before_contact([r for r in rows if r["agent"] == "smpc"])
    summary = {"figures": figures, "wall": wall, "errors": campaign_report.errors(rows),
               "smpc_at_fault_flagged_before_contact": [early, total]}  # fmt: skip
    write_text_atomic(out / "hard.json", json.dumps(summary, indent=2, allow_nan=True))
    plot(figures, out / "hard.png")
    return text


def main(argv: Sequence[str] | None = None) -> int:
    return campaign_cli.main(__doc__.splitlines()[0], "hard", "results/hard", write_report, argv)


if __name__ == "__main__":
    raise SystemExit(main())
