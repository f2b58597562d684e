"""The shield under two or more guard settings, on the same development episodes.

Each episode (a hard family's cell and seed) is driven once per setting, alternating in one
process, so that machine load falls on every setting alike. Per setting: at-fault
collisions, flagged episodes (the safety monitor), mean speed, RMS jerk, the share of
steps the shield changed the proposal on (intervened) and limited it rather than replaced
it, and the planner's time per step.

Usage: ``python scripts/shield_ab.py --agent shield:ppo --seed 919000 --episodes 6
--variants shield_search=0 shield_search=2 --markdown FILE.md`` (a variant is one or more
``KEY=VALUE`` planner settings, comma-separated; use development seeds, never the suites').
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from agents import benchmark
from agents.atomic import write_text_atomic
from agents.episode import run_episode
from agents.metrics import episode_metrics

CELLS = tuple(f"family:{family}:tv_behaviour={behaviour}" for family, behaviour in (
    ("cut_in", "non_reactive"), ("braking", "responsible"), ("jam_tail", "responsible"),
    ("dense", "responsible"), ("mixed", "non_reactive")))  # fmt: skip
"""One cell per hard family, the TV behaviour that makes it harder where it matters."""


def parse_variant(text: str) -> dict[str, Any]:
    """``a=1,b=true`` -> {"a": 1, "b": True} (values read as YAML)."""
    out = {}
    for item in text.split(","):
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"error: variant item {item!r} is not KEY=VALUE")
        out[key.strip()] = yaml.safe_load(value)
    return out


def episode(agent: str, cell: str, seed: int, settings: dict[str, Any]) -> dict[str, float]:
    scenario, overrides, _ = benchmark.episode_setup(benchmark.Job(cell, agent, 0, seed))
    log = run_episode(scenario, agent, seed, agent_config=settings, env_config=overrides)
    m = episode_metrics(log)
    return {
        "at_fault": m["collision_at_fault"], "flagged": float(m["monitor_violations"] > 0), "offroad": m["offroad"],
        "speed": m["mean_speed"], "jerk": m["rms_jerk"], "intervened": m["intervention_rate"],
        "limited": m["limited_rate"],
        "ms": float(np.mean([s["total_ms"] for s in log.steps])),
    }  # fmt: skip


def table(results: dict[str, list[dict[str, float]]]) -> str:
    lines = ["| setting | episodes | at fault | flagged | off road | mean speed [m/s] | RMS jerk [m/s^3] "
             "| intervened [%] | limited [%] | ms / step (mean) |", "|---" * 10 + "|"]  # fmt: skip
    for name, rows in results.items():
        col = {k: np.array([r[k] for r in rows]) for k in rows[0]}
        lines.append(
            f"| `{name}` | {len(rows)} | {int(col['at_fault'].sum())} | {int(col['flagged'].sum())} "
            f"| {int(col['offroad'].sum())} | {col['speed'].mean():.2f} | {col['jerk'].mean():.2f} "
            f"| {100 * col['intervened'].mean():.1f} | {100 * col['limited'].mean():.1f} | {col['ms'].mean():.2f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agent", default="shield:ppo")
    parser.add_argument("--seed", type=int, required=True, help="first development seed")
    parser.add_argument("--episodes", type=int, default=6, help="seeds per cell")
    parser.add_argument("--variants", nargs="+", required=True, help="KEY=VALUE[,KEY=VALUE] per setting")
    parser.add_argument("--cells", default=",".join(CELLS), help="comma-separated family cells")
    parser.add_argument("--markdown", required=True)
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    if not args.agent.startswith("shield:"):
        parser.error(f"--agent must be a shield:<agent>, got {args.agent!r}")
    variants = {name: parse_variant(name) for name in args.variants}
    results: dict[str, list[dict[str, float]]] = {name: [] for name in variants}
    cells = args.cells.split(",")
    for cell in cells:
        for seed in range(args.seed, args.seed + args.episodes):
            for name, settings in variants.items():
                results[name].append(episode(args.agent, cell, seed, settings))
            print(cell, seed, {n: round(r[-1]["jerk"], 1) for n, r in results.items()}, flush=True)
    header = (f"`{args.agent}` on {args.episodes} development seeds from {args.seed} in each of "
              + ", ".join(f"`{c}`" for c in cells) + " (`python scripts/shield_ab.py`, one process, "
              "settings alternating per episode).\n\n")  # fmt: skip
    write_text_atomic(Path(args.markdown), header + table(results))
    if args.json:
        write_text_atomic(Path(args.json), json.dumps(results, indent=1))
    print(table(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
