"""The failsafe campaign: the ``failsafe`` suite (the five hard families with the thesis' and
the realistic TV bounds, each with responsible and with non-reactive TVs; SMPC + FMPC, SMPC
alone and IDM / MOBIL on the same seeded episodes), reported per family, TV behaviour, bound
set and agent.

Writes the runner's files plus ``failsafe_summary.md`` and ``failsafe_totals.md`` (the
per-family table and SMPC + FMPC's totals per bound set, which the README quotes) and
``failsafe.md`` (the tables: episodes, errors, collisions at fault and not, with the 95 %
Wilson upper bound of the at-fault rate, episodes with monitor violations and their Wilson
upper bound, emergency steps, mean speed, failsafe rate, RMS jerk, smallest body distance;
the price of the realistic bounds; SMPC + FMPC's collisions by kind and by what it applied
most in the 2 s before; every remaining SMPC + FMPC collision and violation with its cause),
``failsafe.json`` and ``failsafe.png``. ``--report`` redraws them from a run.

Usage: ``python scripts/failsafe_campaign.py [--episodes 1000] [--workers 2] [--resume] --out results/failsafe``
(``--executor ray --ray-address auto`` runs the episodes as Ray tasks on a running cluster).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents import benchmark, campaign_cli, campaign_report
from agents.atomic import write_text_atomic
from agents.bench_plots import save_figure
from agents.campaign_report import cell
from agents.plot_style import agent_color
from gridmpc_env.families import expand_families, parse_family

AGENT_NAMES = campaign_report.AGENT_NAMES
COLUMNS = ("episodes", "errors", "at fault (95 % upper)", "not at fault (kind)", "flagged (95 % upper)",
           "emergency steps", "mean speed [m/s]", "failsafe rate", "RMS jerk [m/s^3]", "min distance [m]")  # fmt: skip


def group_key(scenario: str) -> tuple[str, str, str]:
    """(family, TV behaviour, bound set) of a campaign scenario name."""
    name = parse_family(scenario)
    return name.name, name.behaviour or "-", name.bounds or "scenario's"


def upper(count: float, n: int) -> float:
    """The 95 % Wilson upper bound of a rate of ``count`` in ``n``."""
    if n == 0 or not math.isfinite(count):
        return math.nan
    return benchmark.wilson_interval(count / n, n)[1]


def _pct(value: float) -> str:
    return "-" if not math.isfinite(value) else f"{100 * value:.2f} %"


def row_cells(t: dict[str, Any]) -> list[str]:
    measured = t["episodes"] - t["errors"]
    return [
        cell(t["episodes"]), cell(t["errors"]), f"{t['at_fault']} ({_pct(upper(t['at_fault'], measured))})",
        campaign_report.kinds_cell(t["not_at_fault_kinds"]),
        f"{cell(t['violation_episodes'])} ({_pct(upper(t['violation_episodes'], measured))})",
        cell(t["emergency_steps"]), cell(t["mean_speed"], 1), cell(t["failsafe_rate"], 3), cell(t["rms_jerk"], 2),
        cell(t["min_distance"]),
    ]  # fmt: skip


def summary(figures: dict[str, Any]) -> str:
    """SMPC + FMPC per family, TV behaviour and bound set, with the others' collisions beside."""
    lines = ["| family | TV behaviour | TV bounds | SMPC + FMPC: at fault / flagged / emergency steps | "
             "mean speed [m/s] | failsafe rate | SMPC: at fault | IDM / MOBIL: at fault |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for scenario, by_agent in figures.items():
        family, behaviour, bounds = group_key(scenario)
        ours = by_agent.get("smpc_fmpc")
        counts = "-" if ours is None else (f"{ours['at_fault']} / {cell(ours['violation_episodes'])} / "
                                         f"{cell(ours['emergency_steps'])}")  # fmt: skip
        speed = "-" if ours is None else cell(ours["mean_speed"], 1)
        rate = "-" if ours is None else cell(ours["failsafe_rate"], 3)
        others = [str(by_agent[a]["at_fault"]) if a in by_agent else "-" for a in ("smpc", "idm")]
        lines.append(f"| {family} | {behaviour} | {bounds} | {counts} | {speed} | {rate} | {' | '.join(others)} |")
    return "\n".join(lines)


def price(figures: dict[str, Any]) -> str:
    """What the realistic TV bounds cost against the thesis' on the same seeds: per family and
    TV behaviour, SMPC + FMPC's mean speed, failsafe rate and emergency steps under both, and
    IDM / MOBIL's mean speed (the traffic itself changes with the bounds only through the TVs'
    braking and lane changes)."""
    pairs: dict[tuple[str, str], dict[str, dict[str, Any]]] = {}
    for scenario, by_agent in figures.items():
        family, behaviour, bounds = group_key(scenario)
        pairs.setdefault((family, behaviour), {})[bounds] = by_agent
    lines = ["| family | TV behaviour | SMPC + FMPC mean speed [m/s]: thesis / realistic (change) | "
             "failsafe rate: thesis / realistic | emergency steps: thesis / realistic | "
             "IDM / MOBIL mean speed [m/s]: thesis / realistic |", "|---|---|---|---|---|---|"]  # fmt: skip
    for (family, behaviour), by_bounds in pairs.items():
        if not {"thesis", "realistic"} <= set(by_bounds):
            continue
        pair = (by_bounds["thesis"], by_bounds["realistic"])
        thesis, realistic = _both(pair, "smpc_fmpc", "mean_speed")
        change = "-" if not math.isfinite(realistic - thesis) else f"{realistic - thesis:+.1f}"
        speed = f"{_fixed(thesis, 1)} / {_fixed(realistic, 1)} ({change})"
        columns = (("smpc_fmpc", "failsafe_rate", 3), ("smpc_fmpc", "emergency_steps", 0), ("idm", "mean_speed", 1))
        rate, emergency, idm = (" / ".join(_fixed(v, n) for v in _both(pair, agent, key)) for agent, key, n in columns)
        lines.append(f"| {family} | {behaviour} | {speed} | {rate} | {emergency} | {idm} |")
    return "\n".join(lines)


def _fixed(value: float, digits: int) -> str:
    return "-" if not math.isfinite(value) else f"{value:.{digits}f}"


def _both(pair: Sequence[dict[str, Any]], agent: str, key: str) -> list[float]:
    return [float(b[agent][key]) if agent in b else math.nan for b in pair]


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


def report_data(rows: Sequence[dict[str, Any]], figures: dict[str, Any], wall: dict[str, Any], seeds: str) -> dict:
    """Everything the report shows (``failsafe.json``): the tables' figures and the lines
    of every errored episode, SMPC + FMPC collision and flagged episode."""
    ours = [r for r in rows if r["agent"] == "smpc_fmpc" and r.get("status") == "ok"]
    hits = [r for r in ours if campaign_report.number(r, "collision") > 0]
    return {
        "figures": figures, "totals": totals(figures), "wall": wall, "seeds": seeds,
        "errors": campaign_report.errors(rows),
        "collisions": [f"{r['scenario'].replace('family:', '')} seed {r['seed']} ({r.get('ego_model', '')}): "
                       f"{r.get('collision_kind', '')}, {_fault(r)}, "
                       f"{r.get('collision_cause', '') or 'no cause recorded'}" for r in hits],
        "causes": campaign_report.cause_lines(rows, "smpc_fmpc"),
        "collision_kinds": collision_kinds(hits),
    }  # fmt: skip


def collision_kinds(hits: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per scenario, SMPC + FMPC's collisions by kind and by what it applied most in the last
    2 s before the contact (read from the episode's cause, ``metrics._collision_cause``): a
    car from behind while the failsafe braked tells another story than one while the SMPC
    drove on."""
    out: dict[str, dict[str, Any]] = {}
    for r in hits:
        entry = out.setdefault(r["scenario"], {"collisions": 0, "at_fault": 0, "kinds": {}, "applied": {}})
        entry["collisions"] += 1
        entry["at_fault"] += campaign_report.number(r, "collision_at_fault") > 0
        kind = r.get("collision_kind", "") or "unknown"
        entry["kinds"][kind] = entry["kinds"].get(kind, 0) + 1
        mostly = _mostly_applied(r.get("collision_cause", ""))
        entry["applied"][mostly] = entry["applied"].get(mostly, 0) + 1
    return out


def _mostly_applied(cause: str) -> str:
    """The input source the EV applied most in its last 2 s ("applied in the last 2 s: a n, b m",
    most common first), or "unknown"."""
    _, found, applied = cause.partition("applied in the last 2 s: ")
    return applied.split(", ")[0].rsplit(" ", 1)[0] if found and applied else "unknown"


def _kinds_table(kinds: dict[str, dict[str, Any]]) -> list[str]:
    if not kinds:
        return ["None."]
    names = sorted({k for e in kinds.values() for k in e["kinds"]})
    sources = sorted({a for e in kinds.values() for a in e["applied"]})
    lines = ["| family | TV behaviour | TV bounds | collisions | at fault | "
             + " | ".join(names) + " | " + " | ".join(f"mostly {a}" for a in sources) + " |",
             "|---|---|---|---|---|" + "---|" * (len(names) + len(sources))]  # fmt: skip
    for scenario, e in kinds.items():
        cells = [str(e["kinds"].get(k, 0)) for k in names] + [str(e["applied"].get(a, 0)) for a in sources]
        lines.append(
            f"| {' | '.join(group_key(scenario))} | {e['collisions']} | {e['at_fault']} | {' | '.join(cells)} |"
        )
    return lines


def _grouped(lines: Sequence[str]) -> list[str]:
    """The collision lines ("<scenario> seed <n> (...): ...") under one heading per scenario,
    in the order of the run, so that some thousand lines stay readable."""
    groups: dict[str, list[str]] = {}
    for line in lines:
        scenario, _, rest = line.partition(" seed ")
        groups.setdefault(scenario, []).append(f"seed {rest}")
    out: list[str] = []
    for scenario, members in groups.items():
        family, behaviour, bounds = group_key(f"family:{scenario}")
        out += [f"### {family}, {behaviour} TVs, {bounds} bounds: {len(members)}", "",
                *[f"- {m}" for m in members], ""]  # fmt: skip
    return out


def totals_table(totals_by_bounds: dict[str, Any]) -> str:
    """SMPC + FMPC's :func:`totals` as a table (``failsafe_totals.md``, which the README quotes)."""
    lines = ["| TV bounds | episodes | errors | at fault (95 % upper) | not at fault | flagged (95 % upper) | "
             "emergency steps | mean speed [m/s] | failsafe rate |",
             "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for bounds, s in totals_by_bounds.items():
        lines.append(f"| {bounds} | {s['episodes']} | {s['errors']} | {s['at_fault']} ({_pct(s['at_fault_upper'])}) | "
                     f"{s['not_at_fault']} | {s['flagged']} ({_pct(s['flagged_upper'])}) | "
                     f"{s['emergency_steps']:.0f} | {s['mean_speed']:.1f} | {s['failsafe_rate']:.3f} |")  # fmt: skip
    return "\n".join(lines)


def markdown(data: dict[str, Any]) -> str:
    """``failsafe.md`` from :func:`report_data` (the committed ``failsafe.json`` gives the committed page)."""
    figures, wall = data["figures"], data["wall"]
    lines = ["| family | TV behaviour | TV bounds | agent | " + " | ".join(COLUMNS) + " |",
             "|---|---|---|---|" + "---|" * len(COLUMNS)]  # fmt: skip
    for scenario, agents in figures.items():
        family, behaviour, bounds = group_key(scenario)
        for agent, t in agents.items():
            lines.append(f"| {family} | {behaviour} | {bounds} | {AGENT_NAMES.get(agent, agent)} | "
                         + " | ".join(row_cells(t)) + " |")  # fmt: skip
    out = ["# The failsafe campaign", "",
           f"Seeds {data['seeds']}. Collisions count episodes (an episode ends at its first); flagged: episodes "
           "with a safety-monitor violation; the brackets give the 95 % Wilson upper bound of the rate.", "",
           "## SMPC + FMPC, summed per TV bound set", "", totals_table(data["totals"])]  # fmt: skip
    out += ["", "## Per family, TV behaviour and bound set", "", summary(figures), "",
            "## The price of the realistic bounds, on the same seeds", "", price(figures), "",
            "## Every agent", "", "\n".join(lines), ""]  # fmt: skip
    out += [f"**Errored episodes: {len(data['errors'])}.**", *[f"- {line}" for line in data["errors"]], ""]
    out += ["## SMPC + FMPC collisions by kind and by what the EV applied most in the last 2 s", "",
            *_kinds_table(data.get("collision_kinds", {})), ""]  # fmt: skip
    out += [f"**SMPC + FMPC collisions: {len(data['collisions'])}** (each with its cause, per scenario):", ""]
    out += _grouped(data["collisions"])
    out += [
        "",
        f"**SMPC + FMPC episodes with a monitor violation or an at-fault collision: {len(data['causes'])}**",
        "",
    ]
    out += [f"- {line}" for line in data["causes"]]
    if wall["episodes"] > 0 and math.isfinite(wall["seconds"]):
        rate = wall["episodes"] / max(wall["seconds"], 1e-9) * 60
        executor = wall.get("executor", "local")
        out += ["", f"Wall time {wall['seconds'] / 60:.1f} min for {wall['episodes']} episodes "
                f"({rate:.0f} episodes per minute, {wall['workers']} workers, executor {executor})."]  # fmt: skip
    else:
        out += ["", "Wall time not recorded: the run did not finish (stopped, or resumed to no end)."]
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
        axes[0].bar(shift, share, width, color=agent_color(agent), label=AGENT_NAMES.get(agent, agent))
        speeds = [figures[s][agent]["mean_speed"] if agent in figures[s] else np.nan for s in scenarios]
        axes[1].bar(shift, speeds, width, color=agent_color(agent))
    rates = [figures[s]["smpc_fmpc"]["failsafe_rate"] if "smpc_fmpc" in figures[s] else np.nan for s in scenarios]
    axes[2].bar(x, rates, 0.6, color=agent_color("smpc_fmpc"))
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
    figures = campaign_report.table(rows, expand_families(list(spec.scenarios)), spec.agents)
    seeds = sorted({int(r["seed"]) for r in rows}) if rows else []
    seed_text = f"{seeds[0]}-{seeds[-1]}" if seeds else "none"
    data = report_data(rows, figures, wall, seed_text)
    text = markdown(data)
    write_text_atomic(out / "failsafe.md", text)
    write_text_atomic(out / "failsafe_summary.md", summary(figures) + "\n")  # the README quotes it
    write_text_atomic(out / "failsafe_totals.md", totals_table(data["totals"]) + "\n")  # and this
    write_text_atomic(out / "failsafe.json", json.dumps(data, indent=2, allow_nan=True))
    plot(figures, out / "failsafe.png")
    return text


def main(argv: Sequence[str] | None = None) -> int:
    return campaign_cli.main(__doc__.splitlines()[0], "failsafe", "results/failsafe", write_report, argv)


if __name__ == "__main__":
    raise SystemExit(main())
