"""Fault injection: SMPC + FMPC with solves that fail or time out at a given rate.

For each fault rate and target (SMPC only, FMPC only, both; failures reported at once,
or timeouts whose result is discarded) the planner drives the same seeded episodes of a
scenario; the agent must keep applying certified inputs (the stored failsafe, then the
terminal law). Reports collisions, road departures, invariant violations, failsafe rate
and mean speed, and plots the collision rate (95 % Wilson) against the fault rate.

Usage: ``python scripts/fault_injection.py [--episodes 20] [--rates 0,0.05,0.2,0.5]
[--scenario random_two_lane] [--workers 2] --out results/faults``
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
from agents.benchmark import collision_rate, parallel_map, rows_to_csv
from agents.episode import run_episode
from agents.metrics import episode_metrics

CASES = (("both", "fail"), ("smpc", "fail"), ("fmpc", "fail"), ("both", "timeout"))
"""(target, kind) of the faults."""


def one(job: tuple[str, float, str, str, int]) -> dict[str, Any]:
    scenario, rate, target, kind, seed = job
    solver = {"fail_rate": rate, "fault_target": target, "fault_kind": kind}
    log = run_episode(scenario, "smpc_fmpc", seed, agent_config={"solver": solver})
    injected = sum("injected" in f"{s.get('smpc_reason', '')} {s.get('fmpc_reason', '')}" for s in log.steps)
    return {"scenario": scenario, "agent": f"{target}/{kind}@{rate:g}", "episode": seed, "seed": seed,
            "status": "ok", "error": "", **episode_metrics(log), "injected_steps": injected}  # fmt: skip


def aggregate(rows: list[dict[str, Any]], rates: Sequence[float]) -> dict[str, list[dict[str, float]]]:
    table: dict[str, list[dict[str, float]]] = {}
    for target, kind in CASES:
        points = []
        for rate in rates:
            group = [r for r in rows if r["agent"] == f"{target}/{kind}@{rate:g}"]
            points.append({
                "fault_rate": rate, **collision_rate(group),
                "offroad": int(sum(r["offroad"] for r in group)),
                "uncertified_steps": int(np.nansum([r["uncertified_steps"] for r in group])),
                "failsafe_rate": float(np.nanmean([r["failsafe_rate"] for r in group])),
                "steps_with_injected_fault": int(sum(r["injected_steps"] for r in group)),
                "mean_speed": float(np.mean([r["mean_speed"] for r in group])),
            })  # fmt: skip
        table[f"{target}/{kind}"] = points
    return table


def plot(table: dict[str, list[dict[str, float]]], path: Path, scenario: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for case, points in table.items():
        rate = np.array([p["fault_rate"] for p in points])
        collision_rate_errorbar(axes[0], rate, points, case)
        axes[1].plot(rate, [p["failsafe_rate"] for p in points], marker="o", label=case)
        axes[2].plot(rate, [p["mean_speed"] for p in points], marker="o", label=case)
    for ax, label in zip(axes, ("collision rate [-] (95 % Wilson)", "failsafe-applied rate [-]",
                                "mean speed [m/s]"), strict=True):  # fmt: skip
        ax.set(xlabel="injected fault rate [-]", ylabel=label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, title="target / kind", title_fontsize=7)
    fig.suptitle(f"SMPC + FMPC with solver faults on {scenario} ({points[0]['episodes']} episodes per point)")
    fig.tight_layout()
    save_figure(fig, path)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="random_two_lane")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--rates", default="0,0.05,0.2,0.5")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    rates = [float(x) for x in args.rates.split(",")]
    if args.episodes <= 0 or not all(0 <= r <= 1 for r in rates):
        parser.error("--episodes must be > 0 and every rate in [0, 1]")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(args.scenario, r, t, k, s) for t, k in CASES for r in rates for s in range(args.episodes)]
    rows = parallel_map(one, jobs, args.workers)
    table = aggregate(rows, rates)
    write_text_atomic(out / "faults.csv", rows_to_csv(rows))
    write_text_atomic(out / "faults.json", json.dumps(table, indent=2))
    plot(table, out / "faults.png", args.scenario)
    for case, points in table.items():
        print(case)
        for p in points:
            print(f"  rate {p['fault_rate']:<5g} collisions {p['collision_rate']:.2f} [{p['collision_low']:.2f}, "
                  f"{p['collision_high']:.2f}]  off road {p['offroad']}  invariant violations "
                  f"{p['uncertified_steps']}  failsafe {p['failsafe_rate']:.3f}  injected steps "
                  f"{p['steps_with_injected_fault']}  speed {p['mean_speed']:.2f}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
