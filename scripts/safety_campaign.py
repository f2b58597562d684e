"""Safety campaign: the ``safety`` suite (SMPC alone and SMPC + FMPC on seeded episodes of
the ``safety`` family), reported per part of the family.

Per agent and per road kind (straight / curved), lane count and EV model: episodes and
errors (listed), collisions (at fault, from behind), road departures, near misses (the
bodies closer than NEAR_GAP or a TTC below NEAR_TTC), episodes with failsafe activations,
SMPC and FMPC feasibility, SMPC + FMPC steps before any certified failsafe, and episodes
with safety-monitor violations. Writes the runner's files plus ``campaign.md`` / ``.json``
/ ``.png``.

Also ``campaign_summary.md``: the table cut to each agent's row over the whole family (the
safety page quotes it). ``--report`` redraws the files from a run's ``episodes.csv``.

Usage: ``python scripts/safety_campaign.py [--episodes 1000] [--workers 2] --out results/safety``
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents import benchmark, campaign_report
from agents.atomic import write_text_atomic
from agents.bench_plots import save_figure
from agents.campaign_report import number
from agents.plot_style import agent_color

NEAR_GAP = 2.0
"""Near miss: the smallest distance between the bodies below this [m]."""
NEAR_TTC = 1.5
"""Near miss: smallest time-to-collision below this [s]."""


def group_of(row: dict[str, Any]) -> str:
    road = "curved" if abs(number(row, "curvature")) > 0 else "straight"
    return f"{road}, {row['lanes']} lanes, {row['ego_model']}"


def tally(rows: Sequence[dict[str, Any]]) -> dict[str, float]:
    t = campaign_report.tally(rows)
    ok = campaign_report.ok_rows(rows)
    mean = lambda key: sum(number(r, key) for r in ok) / len(ok) if ok else math.nan  # noqa: E731
    fmpc = campaign_report.finite(ok, "fmpc_feasible_rate")
    uncertified = campaign_report.finite(ok, "uncertified_steps")
    lost = campaign_report.finite(ok, "certificate_lost_steps")
    return {
        "episodes": t["episodes"],
        "errors": t["errors"],
        "collisions": t["collisions"],
        "at_fault": t["at_fault"],
        "from_behind": t["kinds"]["from_behind"],
        "offroad": t["offroad"],
        "near_misses": sum(number(r, "min_distance") < NEAR_GAP or number(r, "min_ttc") < NEAR_TTC for r in ok),
        "failsafe_episodes": sum(number(r, "failsafe_rate") > 0 for r in ok),
        "failsafe_rate": mean("failsafe_rate"),
        "smpc_feasible_rate": mean("smpc_feasible_rate"),
        "fmpc_feasible_rate": sum(fmpc) / len(fmpc) if fmpc else math.nan,
        "uncertified_steps": sum(uncertified) if uncertified else math.nan,
        "certificate_lost_steps": sum(lost) if lost else math.nan,
        "violation_episodes": t["violation_episodes"],
        "mean_speed": mean("mean_speed"),
    }


def report(rows: Sequence[dict[str, Any]]) -> tuple[str, dict[str, Any]]:
    table: dict[str, Any] = {}
    for agent in sorted({r["agent"] for r in rows}):
        mine = [r for r in rows if r["agent"] == agent]
        table[agent] = {"all": tally(mine)}
        for group in sorted({group_of(r) for r in mine}):
            table[agent][group] = tally([r for r in mine if group_of(r) == group])
    cols = ("episodes", "errors", "collisions", "at_fault", "from_behind", "offroad", "near_misses",
            "failsafe_episodes", "smpc_feasible_rate", "fmpc_feasible_rate", "uncertified_steps",
            "certificate_lost_steps", "violation_episodes", "mean_speed")  # fmt: skip
    lines = ["| agent | part of the family | " + " | ".join(cols) + " |", "|---|---|" + "---|" * len(cols)]
    for agent, groups in table.items():
        for group, t in groups.items():
            cells = [f"{t[c]:.3f}" if isinstance(t[c], float) else str(t[c]) for c in cols]
            name = f"**{group}**" if group == "all" else group
            lines.append(f"| {agent} | {name} | " + " | ".join(cells).replace("nan", "-") + " |")
    legend = ("at_fault: collisions the EV is to blame for (nuPlan's rule, gridmpc_env.safety.contact); "
              "from_behind: a TV ran into the EV's rear. "
              f"Near miss: the bodies came closer than {NEAR_GAP} m or the TTC fell below {NEAR_TTC} s. Rates are "
              "means over episodes of per-step fractions; uncertified_steps counts SMPC + FMPC steps with no "
              "certified failsafe behind them (before the first, and emergencies), certificate_lost_steps those "
              "after the first certified step, which recursive feasibility promises none of (a late-seen car or a "
              "TV beyond its bounds can break it); violation_episodes, episodes with a safety-monitor "
              "violation.")  # fmt: skip
    errored = campaign_report.errors(rows)
    listing = f"\n\nErrored episodes: {len(errored)}.\n" + "".join(f"- {line}\n" for line in errored)
    return legend + "\n\n" + "\n".join(lines) + "\n" + listing, table


def summary_rows(text: str) -> str:
    """The table of :func:`report` cut to each agent's row over the whole family."""
    lines = [line for line in text.splitlines() if line.startswith("|")]
    return "\n".join([*lines[:2], *(line for line in lines[2:] if "| **all** |" in line)]) + "\n"


def plot(rows: Sequence[dict[str, Any]], path: Path, title: str) -> None:
    """Collision rate (95 % Wilson) per part of the family, and the distributions of the
    per-episode smallest bumper gap and TTC with the near-miss thresholds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    ok = [r for r in rows if r["status"] == "ok"]
    agents = sorted({r["agent"] for r in ok})
    groups = sorted({group_of(r) for r in ok})
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.4), gridspec_kw={"width_ratios": [2.2, 1, 1]})
    width = 0.8 / max(len(agents), 1)
    for j, agent in enumerate(agents):
        rates, lows, highs = [], [], []
        for group in groups:
            mine = [r for r in ok if r["agent"] == agent and group_of(r) == group]
            point = benchmark.collision_rate(mine) if mine else {"collision_rate": 0.0, "collision_low": 0.0,
                                                                  "collision_high": 0.0}  # fmt: skip
            rate = point["collision_rate"]
            rates.append(rate)
            lows.append(rate - point["collision_low"])
            highs.append(point["collision_high"] - rate)
        x = np.arange(len(groups)) + (j - (len(agents) - 1) / 2) * width
        axes[0].bar(x, rates, width, yerr=[lows, highs], capsize=2, label=agent, color=agent_color(agent))
        for key, ax, limit in (("min_distance", axes[1], NEAR_GAP), ("min_ttc", axes[2], NEAR_TTC)):
            values = np.sort([number(r, key) for r in ok if r["agent"] == agent and math.isfinite(number(r, key))])
            if values.size:
                ax.step(values, np.arange(1, values.size + 1) / values.size, where="post", label=agent,
                        color=agent_color(agent))  # fmt: skip
            ax.axvline(limit, color="grey", ls=":", lw=1)
    axes[0].set_xticks(np.arange(len(groups)), groups, rotation=60, ha="right", fontsize=7)
    axes[0].set(ylabel="collision rate [-] (95 % Wilson)", title="collisions per part of the family")
    axes[1].set_xlim(left=0.0)  # contact (a gap <= 0) sits at 0
    axes[1].set(
        xscale="symlog",
        xlabel="smallest distance between the bodies in the episode [m]",
        ylabel="share of episodes",
        title=f"near misses: distance < {NEAR_GAP} m",
    )
    axes[2].set(
        xscale="log",
        xlabel="smallest TTC in the episode [s]",
        ylabel="share of episodes",
        title=f"near misses: TTC < {NEAR_TTC} s",
    )
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, help="episodes per agent (the suite's 1000 by default)")
    parser.add_argument("--workers", type=int, help="parallel episodes (the suite's 2 by default)")
    parser.add_argument("--suite", default="safety", help="the suite to run (default: safety)")
    parser.add_argument("--out", default="results/safety")
    parser.add_argument("--resume", action="store_true", help="keep the finished episodes of an earlier run")
    parser.add_argument("--overwrite", action="store_true", help="replace the results already in --out")
    parser.add_argument("--report", action="store_true", help="only redraw the report of the run in --out")
    args = parser.parse_args(argv)
    extra = [f"--{k}={v}" for k, v in (("episodes", args.episodes), ("workers", args.workers)) if v is not None]
    extra += [f"--{k}" for k in ("resume", "overwrite") if getattr(args, k)]
    if not args.report:
        code = benchmark.main(["--suite", args.suite, "--out", args.out, "--no-plots", *extra])
        if code != 0:
            return code
    out = Path(args.out)
    rows = benchmark.read_rows(out / "episodes.csv")
    text, table = report(rows)
    write_text_atomic(out / "campaign.md", text)
    write_text_atomic(out / "campaign_summary.md", summary_rows(text))  # the safety page quotes it
    write_text_atomic(out / "campaign.json", json.dumps(table, indent=2))
    episodes = max(t["all"]["episodes"] for t in table.values())
    plot(rows, out / "campaign.png", f"Safety campaign: suite '{args.suite}', {episodes} episodes per agent")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
