"""Run thesis presets with the planners and write the thesis-style figures.

For each scenario, SMPC and SMPC + FMPC (or the agents given) drive the same seeded
episode; the figures put them side by side (thesis Fig. 4.1-4.12) and a GIF shows the
SMPC + FMPC episode with its plans.

Run: ``gridmpc-demo --out results/demo`` (all three thesis presets) or
``gridmpc-demo --scenario thesis_bicycle_lc --agents smpc,smpc_fmpc,idm --out DIR``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents import AGENT_NAMES
from agents import figures as fig
from agents.atomic import write_text_atomic
from agents.episode import EpisodeLog, run_episode
from agents.metrics import FALLBACKS
from agents.provenance import git_state

THESIS = ("thesis_linear_lk", "thesis_bicycle_lc", "thesis_curved_two_tv")
SNAPSHOTS = {
    "thesis_linear_lk": (2.0, 6.0, 10.0, 16.0, 20.0, 24.0),
    "thesis_bicycle_lc": (1.0, 3.0, 6.0, 12.0, 17.0, 20.0),
    "thesis_curved_two_tv": (3.0, 7.0, 11.0, 16.0, 24.0, 32.0),
}


def lane_change_time(log: EpisodeLog) -> float | None:
    """Duration of the first lane change [s]: from leaving the start lane centre by 0.1 m
    to within 0.1 m of the other lane centre."""
    d = log.array("ego")[:, 1]
    width = log.road[1]
    start = d[0]
    target = start + width if start < width else start - width
    left = np.flatnonzero(np.abs(d - start) > 0.1)
    if left.size == 0:
        return None
    arrive = np.flatnonzero(np.abs(d[left[0] :] - target) < 0.1)
    return None if arrive.size == 0 else float(arrive[0] * 0.2)


@dataclass(frozen=True)
class Figures:
    """What one demo episode shows: the failsafe steps, the smallest bumper gap to a TV
    overlapping the EV laterally, the first lane change's duration, the planner's time."""

    scenario: str
    agent: str
    crashed: bool
    failsafe_steps: int
    min_gap: float
    lane_change: float | None
    planner_ms: float


def figures_of(log: EpisodeLog) -> Figures:
    gaps = []
    ego = log.array("ego")
    for k, tvs in enumerate(log.tvs):
        for i, tv in enumerate(tvs):
            lateral = abs(ego[k, 1] - tv[2]) < (log.ev_size[1] + log.tv_sizes[i][1]) / 2
            if lateral:
                gaps.append(abs(ego[k, 0] - tv[0]) - (log.ev_size[0] + log.tv_sizes[i][0]) / 2)
    ms = [s.get("total_ms", np.nan) for s in log.steps]
    return Figures(log.scenario, log.agent, bool(log.crashed), sum(a in FALLBACKS for a in log.applied),
                   min(gaps) if gaps else float("nan"), lane_change_time(log), float(np.nanmedian(ms)))  # fmt: skip


def summary(log: EpisodeLog) -> str:
    f = figures_of(log)
    return (
        f"{f.scenario:22s} {f.agent:10s} crashed={f.crashed!s:5s} failsafe steps={f.failsafe_steps:3d} "
        f"min same-lane gap={f.min_gap:6.1f} m "
        f"first LC={'-' if f.lane_change is None else f'{f.lane_change:.1f} s':>6s} "
        f"planner ms median={f.planner_ms:5.1f}"
    )


def markdown(rows: Sequence[Figures], command: str, git: dict[str, Any] | None) -> str:
    """The demo's figures as a table (``--markdown``), headed by the command that wrote it
    and the checkout it ran (``git``: :func:`agents.provenance.git_state` before the run,
    whose figures the run itself rewrites)."""
    if git is None:
        where = "outside a git checkout"
    else:
        dirty = git["uncommitted_changes"]
        where = f"at `{git['commit'][:7]}`" + (f" with {dirty} uncommitted files" if dirty else "")
    lines = [f"`{command}` {where}:", "",
             "| scenario | agent | collided | steps on the failsafe | min same-lane bumper gap [m] | "
             "first lane change [s] | planner ms per step (p50) |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for f in rows:
        lc = "-" if f.lane_change is None else f"{f.lane_change:.1f}"
        lines.append(f"| `{f.scenario}` | {f.agent} | {'yes' if f.crashed else 'no'} | {f.failsafe_steps} | "
                     f"{f.min_gap:.1f} | {lc} | {f.planner_ms:.1f} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def run(scenario: str, agents: Sequence[str], out: Path, seed: int, gif: bool) -> list[EpisodeLog]:
    logs = [run_episode(scenario, name, seed) for name in agents]
    times = SNAPSHOTS.get(scenario, tuple(np.linspace(0, logs[0].time[-1], 6)))
    fig.frames(logs, out / f"{scenario}_frames.png", times)
    fig.distances(logs, out / f"{scenario}_distances.png")
    fig.controls(logs, out / f"{scenario}_controls.png")
    fig.velocities(logs, out / f"{scenario}_velocities.png")
    if gif:
        chosen = next((log for log in logs if log.agent == "smpc_fmpc"), logs[0])
        fig.animation(chosen, out / f"{scenario}_{chosen.agent}.gif")
    for log in logs:
        print(summary(log))
    return logs


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Run thesis presets with the planners and write the figures.")
    parser.add_argument("--scenario", default="thesis", help="preset name, or 'thesis' for the three (default)")
    parser.add_argument("--agents", default="smpc,smpc_fmpc", help="comma-separated (default smpc,smpc_fmpc)")
    parser.add_argument("--out", default="results/demo", help="output folder (default results/demo)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-gif", action="store_true", help="skip the animated GIF")
    parser.add_argument("--markdown", help="also write the figures as a markdown table to this file")
    args = parser.parse_args(argv)
    agents = [a.strip() for a in args.agents.split(",") if a.strip()]
    unknown = [a for a in agents if a not in AGENT_NAMES]
    if unknown or not agents:
        print(f"error: unknown agent(s) {unknown} (available: {', '.join(AGENT_NAMES)})", file=sys.stderr)
        return 2
    scenarios = THESIS if args.scenario == "thesis" else (args.scenario,)
    git = git_state()
    try:
        out = Path(args.out)
        logs = [log for scenario in scenarios for log in run(scenario, agents, out, args.seed, not args.no_gif)]
        if args.markdown:
            command = "gridmpc-demo " + " ".join(argv if argv is not None else sys.argv[1:])
            write_text_atomic(Path(args.markdown), markdown([figures_of(log) for log in logs], command, git))
    except (ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"figures in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
