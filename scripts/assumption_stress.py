"""Assumption stress: the safety campaign with TVs and sensors beyond the modelled bounds.

Theorem 1 holds while the TV model over-approximates the real TVs (Assumption 5) and the
measurement error stays within its bound (eq. 3.15). Here the planner keeps planning with
the nominal model while the simulated world breaks it by a factor f:

- ``tv``: the TVs' acceleration noise std and their acceleration and lateral-speed
  bounds are f times the modelled ones (``tv_behaviour.violation``);
- ``measurement``: the TVs are measured with bounded noise whose std is f times the one
  whose bound the planner assumes (``tv_behaviour.observation_violation``).

Both agents drive the same seeded episodes of the family at every factor. Reports the
collision rate (95 % Wilson), collisions from behind, road departures, failsafe rate and
mean speed, and plots the collision rate against the factor.

Usage: ``python scripts/assumption_stress.py [--episodes 200] [--factors 1,1.5,2,3]
[--family safety] [--workers 2] --out results/stress``
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.atomic import write_text_atomic
from agents.bench_plots import collision_rate_errorbar, save_figure
from agents.benchmark import collision_rate, parallel_map, read_rows, rows_to_csv
from agents.campaign_report import number
from agents.episode import run_episode
from agents.metrics import episode_metrics
from agents.plot_style import AGENT_LABELS, agent_color
from gridmpc_env._validation import deep_merge
from gridmpc_env.families import ScenarioFamily, load_family

AGENTS = ("smpc", "smpc_fmpc")
KINDS = {
    "tv": ("TV noise and acceleration bounds", lambda f: {"tv_behaviour": {"violation": f}}),
    "measurement": (
        "measurement noise",
        lambda f: {"tv_model": {"observation_noise": True}, "tv_behaviour": {"observation_violation": f}},
    ),
}
"""Stress kind -> (plot title, env overrides at factor f)."""


def one(job: tuple[str, str, float, str, int]) -> dict[str, Any]:
    family_name, kind, factor, agent, seed = job
    family = load_family(family_name)
    config = deep_merge(family.sample(seed), KINDS[kind][1](factor))
    log = run_episode(family.base, agent, seed, env_config=config)
    return {"scenario": f"{kind}@{factor:g}", "agent": agent, "episode": seed, "seed": seed,
            "status": "ok", "error": "", **ScenarioFamily.describe(config), **episode_metrics(log)}  # fmt: skip


def aggregate(rows: list[dict[str, Any]], factors: Sequence[float]) -> dict[str, dict[str, list[dict[str, float]]]]:
    table: dict[str, dict[str, list[dict[str, float]]]] = {}
    for kind in KINDS:
        table[kind] = {}
        for agent in AGENTS:
            points = []
            for factor in factors:
                group = [r for r in rows if r["scenario"] == f"{kind}@{factor:g}" and r["agent"] == agent]
                if not group:
                    continue
                points.append({
                    "factor": factor, **collision_rate(group),
                    "collisions": int(sum(number(r, "collision") > 0 for r in group)),
                    "from_behind": int(sum(r["collision_kind"] == "from_behind" for r in group)),
                    "offroad": int(sum(number(r, "offroad") > 0 for r in group)),
                    "failsafe_rate": float(np.nanmean([number(r, "failsafe_rate") for r in group])),
                    "mean_speed": float(np.mean([number(r, "mean_speed") for r in group])),
                    "flagged": int(sum(number(r, "monitor_violations") > 0 for r in group)),
                })  # fmt: skip
            table[kind][agent] = points
    return table


def markdown(table: dict[str, dict[str, list[dict[str, float]]]]) -> str:
    """The safety page's table: per stress kind and agent, collisions (and episodes the
    monitor flags) and mean speed at every factor."""
    factors = sorted({p["factor"] for kinds in table.values() for points in kinds.values() for p in points})
    lines = ["| stress, agent | " + " | ".join(f"f = {f:g}" for f in factors) + " |",
             "|---|" + "---|" * len(factors)]  # fmt: skip
    for kind, agents in table.items():
        for agent, points in agents.items():
            at = {p["factor"]: p for p in points}
            name = f"{KINDS[kind][0]}, {AGENT_LABELS.get(agent, agent)}"
            lines.append(f"| {name}: collisions / flagged | " + " | ".join(
                f"{at[f]['collisions']} / {at[f].get('flagged', '-')} of {at[f]['episodes']}" if f in at else "-"
                for f in factors) + " |")  # fmt: skip
            speeds = [f"{at[f]['mean_speed']:.2f}" if f in at else "-" for f in factors]
            lines.append(f"| {name}: mean speed [m/s] | " + " | ".join(speeds) + " |")
    return "\n".join(lines) + "\n"


def plot(table: dict[str, dict[str, list[dict[str, float]]]], path: Path, family: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(table) + 1, figsize=(4.4 * (len(table) + 1), 3.6))
    episodes = 0
    styles = ("-", "--", ":")
    for k, (ax, (kind, agents)) in enumerate(zip(axes, table.items(), strict=False)):
        for agent, points in agents.items():
            factor = np.array([p["factor"] for p in points])
            label = AGENT_LABELS.get(agent, agent)
            collision_rate_errorbar(ax, factor, points, label, agent_color(agent))
            axes[-1].plot(factor, [p["mean_speed"] for p in points], marker="o", color=agent_color(agent),
                          ls=styles[k % len(styles)], label=f"{label}, {KINDS[kind][0]}")  # fmt: skip
            episodes = max(episodes, *(p["episodes"] for p in points))
        ax.axvline(1.0, color="grey", lw=0.8, ls=":")
        ax.set(title=KINDS[kind][0], xlabel="factor over the modelled bound [-]",
               ylabel="collision rate [-] (95 % Wilson)")  # fmt: skip
    axes[-1].set(title="mean speed", xlabel="factor over the modelled bound [-]", ylabel="mean speed [m/s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"Beyond the guarantee: family '{family}', {episodes} episodes per point and agent")
    fig.tight_layout()
    save_figure(fig, path)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--family", default="safety")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--factors", default="1,1.5,2,3")
    parser.add_argument("--kinds", default=",".join(KINDS), help=f"comma-separated, from {', '.join(KINDS)}")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", required=True)
    parser.add_argument("--report", action="store_true", help="only redraw the files from --out's stress.csv")
    args = parser.parse_args(argv)
    try:
        factors = [float(x) for x in args.factors.split(",")]
    except ValueError:
        parser.error(f"--factors must be comma-separated numbers, got {args.factors!r}")
    kinds = args.kinds.split(",")
    if args.episodes <= 0 or not all(f >= 1 for f in factors):
        parser.error("--episodes must be > 0 and every factor >= 1 (1 = the modelled bounds)")
    if unknown := [k for k in kinds if k not in KINDS]:
        parser.error(f"unknown --kinds {unknown} (choose from {', '.join(KINDS)})")
    load_family(args.family)  # a bad family fails here, before any episode
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.report:
        rows = read_rows(out / "stress.csv")
        factors = sorted({float(r["scenario"].split("@")[1]) for r in rows})
        kinds = list(dict.fromkeys(r["scenario"].split("@")[0] for r in rows))
    else:
        jobs = [(args.family, k, f, a, s) for k in kinds for f in factors for a in AGENTS for s in range(args.episodes)]
        rows = parallel_map(one, jobs, args.workers)
        write_text_atomic(out / "stress.csv", rows_to_csv(rows))
    table = {k: v for k, v in aggregate(rows, factors).items() if k in kinds}
    write_text_atomic(out / "stress.json", json.dumps(table, indent=2))
    write_text_atomic(out / "stress.md", markdown(table))
    plot({k: table[k] for k in kinds}, out / "stress.png", args.family)
    for kind in kinds:
        for agent, points in table[kind].items():
            print(f"{kind} / {agent}")
            for p in points:
                print(f"  x{p['factor']:<4g} collisions {p['collisions']}/{p['episodes']} [{p['collision_low']:.3f}, "
                      f"{p['collision_high']:.3f}]  from behind {p['from_behind']}  off road {p['offroad']}  "
                      f"failsafe {p['failsafe_rate']:.3f}  speed {p['mean_speed']:.2f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
