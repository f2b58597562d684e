"""Campaign tables from ``episodes.csv`` rows: what every safety campaign reports.

Per group of rows (a scenario, a part of a family): episodes and errors, collisions at
fault and not by kind (``gridmpc_env.safety.contact``), the safety monitor's violations
(episodes, steps), speed, the smallest body distance and the redraws at reset; the errored
episodes listed one per line, and one line per monitor violation or at-fault collision
saying what the monitor saw first.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from collections.abc import Sequence
from typing import Any

from gridmpc_env.safety import KINDS

SHORT = {"rear_end": "rear-end", "cut_in": "cut-in", "side": "side", "from_behind": "from behind"}
AGENT_NAMES = {"smpc": "SMPC", "smpc_fmpc": "SMPC + FMPC", "idm": "IDM / MOBIL"}


def ordered(present: Sequence[str], order: Sequence[str]) -> list[str]:
    """``present`` in ``order`` first, the rest as they come."""
    return [*(s for s in order if s in present), *(s for s in present if s not in order)]


def table(rows: Sequence[dict[str, Any]], order: Sequence[str] = (), agents: Sequence[str] = ()
          ) -> dict[str, dict[str, dict[str, Any]]]:  # fmt: skip
    """``{scenario: {agent: tally}}`` over the rows, scenarios and agents in the suite's order."""
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for scenario in ordered(list(dict.fromkeys(r["scenario"] for r in rows)), order):
        out[scenario] = {}
        for agent in ordered(list(dict.fromkeys(r["agent"] for r in rows if r["scenario"] == scenario)), agents):
            mine = [r for r in rows if r["scenario"] == scenario and r["agent"] == agent]
            out[scenario][agent] = tally(mine)
    return out


def cell(value: Any, digits: int = 2) -> str:
    """A table cell: '-' for NaN, whole numbers without decimals."""
    if isinstance(value, float):
        return "-" if not math.isfinite(value) else (f"{value:.{digits}f}" if value % 1 else f"{value:.0f}")
    return str(value)


def number(row: dict[str, Any], key: str) -> float:
    """A CSV cell (or a metric) as a number; empty or missing: NaN."""
    value = row.get(key, "")
    return float(value) if value not in ("", None) else math.nan


def finite(rows: Sequence[dict[str, Any]], key: str) -> list[float]:
    """The rows' values of ``key`` that are numbers (a run before the column, or an agent
    the metric does not apply to, gives none)."""
    return [v for v in (number(r, key) for r in rows) if math.isfinite(v)]


def ok_rows(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in rows if r.get("status") == "ok"]


def tally(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The campaign figures of a group of rows (errored episodes counted, not measured)."""
    ok = ok_rows(rows)
    crashed = [r for r in ok if number(r, "collision") > 0]
    kinds = Counter(r.get("collision_kind", "") for r in crashed)
    at_fault = [r for r in crashed if number(r, "collision_at_fault") > 0]
    violations = [number(r, "monitor_violations") for r in ok]
    monitored = [v for v in violations if math.isfinite(v)]
    distances = sorted(d for d in (number(r, "min_distance") for r in ok) if math.isfinite(d))
    speeds = [number(r, "mean_speed") for r in ok]
    emergency, lost = finite(ok, "emergency_steps"), finite(ok, "certificate_lost_steps")
    return {
        "episodes": len(rows),
        "errors": len(rows) - len(ok),
        "collisions": len(crashed),
        "at_fault": len(at_fault),
        "not_at_fault": len(crashed) - len(at_fault),
        "kinds": {kind: kinds.get(kind, 0) for kind in KINDS},
        "at_fault_kinds": dict(Counter(r.get("collision_kind", "") for r in at_fault)),
        "not_at_fault_kinds": dict(Counter(r.get("collision_kind", "") for r in crashed if r not in at_fault)),
        "violation_episodes": sum(v > 0 for v in monitored) if monitored else math.nan,
        "violation_steps": sum(monitored) if monitored else math.nan,
        "offroad": sum(number(r, "offroad") > 0 for r in ok),
        "mean_speed": sum(speeds) / len(speeds) if speeds else math.nan,
        "min_distance": distances[0] if distances else math.nan,
        "median_min_distance": distances[len(distances) // 2] if distances else math.nan,
        "emergency_episodes": sum(e > 0 for e in emergency) if emergency else math.nan,
        "emergency_steps": sum(emergency) if emergency else math.nan,
        "certificate_lost_episodes": sum(e > 0 for e in lost) if lost else math.nan,
        "failsafe_rate": _mean([number(r, "failsafe_rate") for r in ok]),
        "rms_jerk": _mean([number(r, "rms_jerk") for r in ok]),
        "start_redraws": sum(number(r, "start_redraws") for r in ok),
        "placement_redraws": sum(number(r, "placement_redraws") for r in ok),
    }


def _mean(values: Sequence[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return sum(finite) / len(finite) if finite else math.nan


def kinds_cell(counts: dict[str, int]) -> str:
    """``"3 (2 rear-end, 1 cut-in)"``, or ``"0"``."""
    shown = [f"{counts[k]} {SHORT[k]}" for k in KINDS if counts.get(k)]
    total = sum(counts.values())
    return f"{total} ({', '.join(shown)})" if shown else str(total)


def errors(rows: Sequence[dict[str, Any]]) -> list[str]:
    """One line per errored episode: where, which seed, the message."""
    return [f"{r['scenario']} / {r['agent']} seed {r['seed']}: {r.get('error', '')}" for r in rows
            if r.get("status") != "ok"]  # fmt: skip


def flagged_before_contact(rows: Sequence[dict[str, Any]]) -> tuple[int, int]:
    """(at-fault collisions with a monitor violation before the contact, at-fault collisions)."""
    at_fault = [r for r in ok_rows(rows) if number(r, "collision_at_fault") > 0]
    early = [r for r in at_fault if number(r, "first_violation_time") < number(r, "collision_time")]
    return len(early), len(at_fault)


def cause(row: dict[str, Any]) -> str:
    """What the monitor saw first, in words, from the episode's ``first_violation`` label."""
    label = row.get("first_violation", "")
    if not label:
        return "no monitor violation"
    fields = dict(item.split("=", 1) for item in label.split() if "=" in item)
    words = label.split()
    kind, seen = words[2], words[3] == "seen"
    gap, v_tv = float(fields["gap"].rstrip("m")), float(fields["v_tv"].rstrip("m/s"))
    lane = fields["lane"]
    if kind == "side":
        what = f"its fallback crosses a lane line with a car {lane_words(lane)} within reach"
    elif not seen:
        what = f"a {'stopped ' if v_tv < 1.0 else ''}car beyond the detection range ({gap:.0f} m ahead)"
    elif gap > 0 and lane == "same":
        what = f"a car {gap:.0f} m ahead in its lane at {v_tv:.0f} m/s that may brake"
    elif gap > 0:
        what = f"a car {gap:.0f} m ahead {lane_words(lane)} at {v_tv:.0f} m/s that may cut in"
    else:
        what = f"a car beside or behind {lane_words(lane)} at {v_tv:.0f} m/s that may pass and cut in"
    return f"{what}; applied: {fields.get('applied', '?')}"


def lane_words(lane: str) -> str:
    return {"same": "in its lane", "next": "in the next lane", "far": "two lanes over"}.get(lane, lane)


def cause_lines(rows: Sequence[dict[str, Any]], agent: str) -> list[str]:
    """One line per episode of ``agent`` with an at-fault collision or a monitor violation."""
    lines = []
    for r in ok_rows(rows):
        if r["agent"] != agent:
            continue
        collided = number(r, "collision_at_fault") > 0
        if not collided and not number(r, "monitor_violations") > 0:
            continue
        crash = ""
        if collided:
            when = number(r, "collision_time")
            crash = f"at-fault {r['collision_kind']} collision at {when:.1f} s ({r.get('collision_cause', '')}); "
        first, steps = number(r, "first_violation_time"), int(number(r, "monitor_violations"))
        where = f"{r['scenario']} seed {r['seed']} ({r['ego_model']}, {r['lanes']} lanes)"
        lines.append(f"{where}: {crash}{steps} violation steps, first at {first:.1f} s: {cause(r)}")
    return lines


def cause_counts(rows: Sequence[dict[str, Any]], agent: str) -> Counter[str]:
    """How often each first cause (without its numbers) opens an episode's violations."""
    counts: Counter[str] = Counter()
    for r in ok_rows(rows):
        if r["agent"] == agent and number(r, "monitor_violations") > 0:
            text = cause(r)
            counts[_generic(text)] += 1
    return counts


def _generic(text: str) -> str:
    """A cause without its distances and speeds (for counting)."""
    return re.sub(r" \(?\d+ m(/s)?( ahead)?\)?", "", re.sub(r" at \d+ m/s", "", text))
