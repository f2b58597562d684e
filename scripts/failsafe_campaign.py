"""The failsafe campaign: the ``failsafe`` suite (the five hard families with the thesis' and
the realistic TV bounds, each with responsible and with non-reactive TVs; SMPC + FMPC, SMPC
alone and IDM / MOBIL on the same seeded episodes), reported per family, TV behaviour, bound
set and agent.

Writes the runner's files plus ``failsafe.md`` (the tables: episodes, errors, collisions at
fault and not, with the 95 % Wilson upper bound of the at-fault rate, episodes with monitor
violations and their Wilson upper bound, emergency steps, mean speed, failsafe rate, RMS
jerk, smallest body distance; every remaining SMPC + FMPC collision and violation with its
cause), ``failsafe.json`` and ``failsafe.png``. ``--report`` redraws them from a run.

Usage: ``python scripts/failsafe_campaign.py [--episodes 1000] [--workers 2] [--resume] --out results/failsafe``
(``--executor ray --ray-address auto`` runs the episodes as Ray tasks on a running cluster).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents import benchmark, campaign_report
from agents.atomic import write_text_atomic
from agents.bench_plots import save_figure
from gridmpc_env.families import expand_families, parse_family

AGENT_NAMES = {"smpc": "SMPC", "smpc_fmpc": "SMPC + FMPC", "idm": "IDM / MOBIL"}
COLUMNS = ("episodes", "errors", "at fault (95 % upper)", "not at fault (kind)", "flagged (95 % upper)",
           "emergency steps", "mean speed [m/s]", "failsafe rate", "RMS jerk [m/s^3]", "min distance [m]")  # fmt: skip


def group_key(scenario: str) -> tuple[str, str, str]:
    """(family, TV behaviour, bound set) of a campaign scenario name."""
    name = parse_family(scenario)
    return name.name, name.behaviour or "-", name.bounds or "scenario's"


def table(rows: Sequence[dict[str, Any]], order: Sequence[str], agents: Sequence[str]) -> dict[str, Any]:
    """``{scenario: {agent: tally}}`` in the suite's order."""
    out: dict[str, Any] = {}
    present = list(dict.fromkeys(r["scenario"] for r in rows))
    for scenario in [*(s for s in order if s in present), *(s for s in present if s not in order)]:
        mine = [r for r in rows if r["scenario"] == scenario]
        names = list(dict.fromkeys(r["agent"] for r in mine))
        ordered = [*(a for a in agents if a in names), *(a for a in names if a not in agents)]
        out[scenario] = {a: campaign_report.tally([r for r in mine if r["agent"] == a]) for a in ordered}
    return out


def upper(count: float, n: int) -> float:
    """The 95 % Wilson upper bound of a rate of ``count`` in ``n``."""
    if n == 0 or not math.isfinite(count):
        return math.nan
    return benchmark.wilson_interval(count / n, n)[1]


def _num(value: Any, digits: int = 2) -> str:
    if isinstance(value, float):
        return "-" if not math.isfinite(value) else (f"{value:.{digits}f}" if value % 1 else f"{value:.0f}")
    return str(value)


def _pct(value: float) -> str:
    return "-" if not math.isfinite(value) else f"{100 * value:.2f} %"


def row_cells(t: dict[str, Any]) -> list[str]:
    measured = t["episodes"] - t["errors"]
    return [
        _num(t["episodes"]), _num(t["errors"]), f"{t['at_fault']} ({_pct(upper(t['at_fault'], measured))})",
        campaign_report.kinds_cell(t["not_at_fault_kinds"]),
        f"{_num(t['violation_episodes'])} ({_pct(upper(t['violation_episodes'], measured))})",
        _num(t["emergency_steps"]), _num(t["mean_speed"], 1), _num(t["failsafe_rate"], 3), _num(t["rms_jerk"], 2),
        _num(t["min_distance"]),
    ]  # fmt: skip


def summary(figures: dict[str, Any]) -> str:
    """SMPC + FMPC per family, TV behaviour and bound set, with the others' collisions beside."""
    lines = ["| family | TV behaviour | TV bounds | SMPC + FMPC: at fault / flagged / emergency steps | "
             "mean speed [m/s] | failsafe rate | SMPC: at fault | IDM / MOBIL: at fault |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for scenario, by_agent in figures.items():
        family, behaviour, bounds = group_key(scenario)
        ours = by_agent.get("smpc_fmpc")
        cell = "-" if ours is None else (f"{ours['at_fault']} / {_num(ours['violation_episodes'])} / "
                                         f"{_num(ours['emergency_steps'])}")  # fmt: skip
        speed = "-" if ours is None else _num(ours["mean_speed"], 1)
        rate = "-" if ours is None else _num(ours["failsafe_rate"], 3)
        others = [str(by_agent[a]["at_fault"]) if a in by_agent else "-" for a in ("smpc", "idm")]
        lines.append(f"| {family} | {behaviour} | {bounds} | {cell} | {speed} | {rate} | {' | '.join(others)} |")
    return "\n".join(lines)


def totals(figures: dict[str, Any], agent: str = "smpc_fmpc") -> dict[str, Any]:
    """One agent's figures summed over every family and behaviour, per bound set."""
    out: dict[str, Any] = {}
    for scenario, by_agent in figures.items():
        t = by_agent.get(agent)
        if t is None:
            continue
        bounds = group_key(scenario)[2]
        s = out.setdefault(bounds, {"episodes": 0, "errors": 0, "at_fault": 0, "not_at_fault": 0, "flagged": 0,
                                    "emergency_steps": 0.0, "speed_sum": 0.0, "failsafe_sum": 0.0})  # fmt: skip
        measured = t["episodes"] - t["errors"]
        s["episodes"] += t["episodes"]
        s["errors"] += t["errors"]
        s["at_fault"] += t["at_fault"]
        s["not_at_fault"] += t["not_at_fault"]
        s["flagged"] += 0 if not math.isfinite(t["violation_episodes"]) else t["violation_episodes"]
        s["emergency_steps"] += 0.0 if not math.isfinite(t["emergency_steps"]) else t["emergency_steps"]
        s["speed_sum"] += t["mean_speed"] * measured
        s["failsafe_sum"] += t["failsafe_rate"] * measured
    for s in out.values():
        measured = max(s["episodes"] - s["errors"], 1)
        s["mean_speed"] = s.pop("speed_sum") / measured
        s["failsafe_rate"] = s.pop("failsafe_sum") / measured
        s["at_fault_upper"] = upper(s["at_fault"], measured)
        s["flagged_upper"] = upper(s["flagged"], measured)
    return out


def markdown(rows: Sequence[dict[str, Any]], figures: dict[str, Any], wall: dict[str, float], seeds: str) -> str:
    lines = ["| family | TV behaviour | TV bounds | agent | " + " | ".join(COLUMNS) + " |",
             "|---|---|---|---|" + "---|" * len(COLUMNS)]  # fmt: skip
    for scenario, agents in figures.items():
        family, behaviour, bounds = group_key(scenario)
        for agent, t in agents.items():
            lines.append(f"| {family} | {behaviour} | {bounds} | {AGENT_NAMES.get(agent, agent)} | "
                         + " | ".join(row_cells(t)) + " |")  # fmt: skip
    out = ["# The failsafe campaign", "",
           f"Seeds {seeds}. Collisions count episodes (an episode ends at its first); flagged: episodes with a "
           "safety-monitor violation; the brackets give the 95 % Wilson upper bound of the rate.", "",
           "## SMPC + FMPC, summed per TV bound set", "",
           "| TV bounds | episodes | errors | at fault (95 % upper) | not at fault | flagged (95 % upper) | "
           "emergency steps | mean speed [m/s] | failsafe rate |", "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for bounds, s in totals(figures).items():
        out.append(f"| {bounds} | {s['episodes']} | {s['errors']} | {s['at_fault']} ({_pct(s['at_fault_upper'])}) | "
                   f"{s['not_at_fault']} | {s['flagged']} ({_pct(s['flagged_upper'])}) | {s['emergency_steps']:.0f} | "
                   f"{s['mean_speed']:.1f} | {s['failsafe_rate']:.3f} |")  # fmt: skip
    out += ["", "## Per family, TV behaviour and bound set", "", summary(figures), "",
            "## Every agent", "", "\n".join(lines), ""]  # fmt: skip
    errored = campaign_report.errors(rows)
    out += [f"**Errored episodes: {len(errored)}.**", *[f"- {line}" for line in errored], ""]
    ours = [r for r in rows if r["agent"] == "smpc_fmpc" and r.get("status") == "ok"]
    hits = [r for r in ours if campaign_report.number(r, "collision") > 0]
    out += [f"**SMPC + FMPC collisions: {len(hits)}** (each with its cause):", ""]
    out += [f"- {r['scenario'].replace('family:', '')} seed {r['seed']} ({r.get('ego_model', '')}): "
            f"{r.get('collision_kind', '')}, {_fault(r)}, {r.get('collision_cause', '') or 'no cause recorded'}"
            for r in hits]  # fmt: skip
    lines = campaign_report.cause_lines(rows, "smpc_fmpc")
    out += ["", f"**SMPC + FMPC episodes with a monitor violation or an at-fault collision: {len(lines)}**", ""]
    out += [f"- {line}" for line in lines]
    rate = wall["episodes"] / max(wall["seconds"], 1e-9) * 60
    executor = wall.get("executor", "local")
    out += ["", f"Wall time {wall['seconds'] / 60:.1f} min for {wall['episodes']} episodes "
            f"({rate:.0f} episodes per minute, {wall['workers']} workers, executor {executor})."]  # fmt: skip
    return "\n".join(out) + "\n"


def _fault(row: dict[str, Any]) -> str:
    return "at fault" if campaign_report.number(row, "collision_at_fault") > 0 else "not at fault"


def plot(figures: dict[str, Any], path: Path) -> None:
    """Per scenario: SMPC + FMPC's mean speed and failsafe rate, and every agent's at-fault
    collision share."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    scenarios = list(figures)
    labels = [", ".join(group_key(s)) for s in scenarios]
    agents = list(dict.fromkeys(a for s in figures.values() for a in s))
    x = np.arange(len(scenarios))
    fig, axes = plt.subplots(1, 3, figsize=(18, 5.2), sharex=True)
    width = 0.8 / max(len(agents), 1)
    for j, agent in enumerate(agents):
        shift = x + (j - (len(agents) - 1) / 2) * width
        share = [figures[s][agent]["at_fault"] / max(figures[s][agent]["episodes"], 1) if agent in figures[s] else 0.0
                 for s in scenarios]  # fmt: skip
        axes[0].bar(shift, share, width, color=f"C{j}", label=AGENT_NAMES.get(agent, agent))
        speeds = [figures[s][agent]["mean_speed"] if agent in figures[s] else np.nan for s in scenarios]
        axes[1].bar(shift, speeds, width, color=f"C{j}")
    rates = [figures[s]["smpc_fmpc"]["failsafe_rate"] if "smpc_fmpc" in figures[s] else np.nan for s in scenarios]
    axes[2].bar(x, rates, 0.6, color="C0")
    axes[0].set(ylabel="share of episodes [-]", title="at-fault collisions")
    axes[1].set(ylabel="[m/s]", title="mean speed")
    axes[2].set(ylabel="share of steps [-]", title="SMPC + FMPC: failsafe rate")
    for ax in axes:
        ax.set_xticks(x, labels, rotation=60, ha="right", fontsize=7)
        ax.grid(alpha=0.3, axis="y")
    fig.legend(*axes[0].get_legend_handles_labels(), loc="lower center", ncol=len(agents), frameon=False)
    fig.tight_layout(rect=(0.0, 0.05, 1.0, 1.0))
    save_figure(fig, path)


def write_report(out: Path, wall: dict[str, Any], suite: str = "failsafe") -> str:
    rows = benchmark.read_rows(out / "episodes.csv")
    spec = benchmark.load_suite(suite)
    figures = table(rows, expand_families(list(spec.scenarios)), spec.agents)
    seeds = sorted({int(r["seed"]) for r in rows}) if rows else []
    seed_text = f"{seeds[0]}-{seeds[-1]}" if seeds else "none"
    text = markdown(rows, figures, wall, seed_text)
    write_text_atomic(out / "failsafe.md", text)
    summary_data = {"figures": figures, "totals": totals(figures), "wall": wall, "seeds": seed_text,
                    "errors": campaign_report.errors(rows)}  # fmt: skip
    write_text_atomic(out / "failsafe.json", json.dumps(summary_data, indent=2, allow_nan=True))
    plot(figures, out / "failsafe.png")
    return text


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", default="failsafe", help="the suite to run (default: failsafe)")
    parser.add_argument("--episodes", type=int, help="episodes per scenario and agent (the suite's 1000)")
    parser.add_argument("--seed", type=int, help="seed of the first episode (the suite's declared 2000)")
    parser.add_argument("--workers", type=int, help="parallel episodes (the suite's 2)")
    parser.add_argument("--scenarios", help="comma-separated subset of the suite's scenarios")
    parser.add_argument("--agents", help="comma-separated subset of the suite's agents")
    parser.add_argument("--executor", default="local", help="local (process pool) or ray")
    parser.add_argument("--ray-address", help="address of a running Ray cluster (with --executor ray)")
    parser.add_argument("--resume", action="store_true", help="keep the finished episodes of an earlier run")
    parser.add_argument("--report", action="store_true", help="only redraw the report of an existing run")
    parser.add_argument("--out", default="results/failsafe")
    args = parser.parse_args(argv)
    out = Path(args.out)
    wall_path = out / "wall.json"
    if not args.report:
        options = (("episodes", args.episodes), ("seed", args.seed), ("workers", args.workers),
                   ("scenarios", args.scenarios), ("agents", args.agents), ("executor", args.executor),
                   ("ray-address", args.ray_address))  # fmt: skip
        extra = [f"--{k}={v}" for k, v in options if v is not None]
        before = len(benchmark.read_rows(out / "episodes.csv")) if args.resume else 0
        start = time.perf_counter()
        code = benchmark.main(["--suite", args.suite, "--out", str(out), "--no-plots", *extra,
                               *(["--resume"] if args.resume else [])])  # fmt: skip
        if code != 0:
            return code
        rows = benchmark.read_rows(out / "episodes.csv")
        suite = benchmark.load_suite(args.suite)
        previous = json.loads(wall_path.read_text()) if args.resume and wall_path.is_file() else {}
        wall = {"seconds": previous.get("seconds", 0.0) + time.perf_counter() - start,
                "episodes": previous.get("episodes", 0) + len(rows) - before,
                "workers": args.workers or suite.workers, "executor": args.executor}  # fmt: skip
        write_text_atomic(wall_path, json.dumps(wall))
    wall = json.loads(wall_path.read_text()) if wall_path.is_file() else {"seconds": math.nan, "episodes": 0,
                                                                          "workers": 0}  # fmt: skip
    print(write_report(out, wall, args.suite))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
