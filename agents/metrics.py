"""Per-episode metrics (docs/architecture.md, Benchmark and outputs) from an :class:`~agents.episode.EpisodeLog`."""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

import numpy as np

from agents.episode import EpisodeLog

METRICS = (
    "collision", "collision_at_fault", "collision_time", "collision_delta_v", "offroad", "distance", "mean_speed",
    "mean_speed_error",
    "tvs_overtaken", "tv_lane_changes", "min_gap", "min_distance", "min_ttc",
    "rms_accel", "rms_jerk", "rms_lateral_rate", "smpc_feasible_rate", "fmpc_feasible_rate", "failsafe_rate",
    "intervention_rate", "limited_rate", "emergency_rate", "emergency_steps", "uncertified_steps", "monitor_violations",
    "certificate_lost_steps", "first_violation_time",
    "start_redraws", "placement_redraws",
    "planner_ms_p50", "planner_ms_p95", "planner_ms_max",
)  # fmt: skip
"""Numeric columns, in order; rates are fractions of the steps, NaN where not applicable."""
LABELS = ("collision_kind", "first_violation", "collision_cause")
"""Text columns: the kind of the collision (``gridmpc_env.safety.KINDS``, empty if none),
the monitor's first violation in one line, and for a collision what the monitor said
about the TV hit and what the agent applied before (empty if none)."""
FALLBACKS = ("failsafe_replan", "failsafe", "terminal_law", "emergency")
"""``applied`` values of a step whose SMPC input was not applied (``failsafe_rate``)."""


def episode_metrics(log: EpisodeLog) -> dict[str, Any]:
    """Safety, efficiency, comfort and compute figures of one episode (and its labels).

    - ``collision_at_fault``, ``collision_kind``, ``collision_time``, ``collision_delta_v``:
      the env's at-fault classification of the contact (``gridmpc_env.safety.contact``,
      after nuPlan's), when it happened [s] and nuPlan's collision energy [m/s].
    - ``min_gap``: smallest bumper-to-bumper distance to a TV that overlaps the EV laterally,
      from the centres at the decision steps [m] (negative: the bodies overlap).
    - ``min_distance``: smallest distance between the EV's and any TV's rectangle at any
      integration sub-step [m] (0: contact); ``min_ttc``: smallest time until the rectangles
      touch if every vehicle kept its velocity, from the same geometry [s].
    - ``tvs_overtaken``: TVs that started ahead of the EV's centre and ended behind it.
    - ``tv_lane_changes``: TVs whose d moved by more than 1 m (they changed, or began to change, lane).
    - ``rms_lateral_rate``: RMS rate of the second input (a_d or steering) [unit / s].
    - ``uncertified_steps``: SMPC + FMPC (and shielded) steps applied without a certified
      failsafe behind them: before the first is certified, and every ``emergency`` step
      (neither the FMPC, its re-plan nor the stored failsafe re-checked on this observation
      is valid); NaN for other agents. The planner's own verdict: the monitor checks it.
    - ``certificate_lost_steps``: those of them after the first certified step. Recursive
      feasibility (thesis 3.6) promises none: each is a step whose failsafe the world broke
      (a TV beyond its declared bounds, a car first seen too close) or a planner fault.
      The steps before the first certificate are a start the planner was handed.
    - ``monitor_violations``: steps at which the fallback the agent committed to (full
      braking in its lane for agents without one) could hit a TV it would be blamed for
      (``gridmpc_env.safety.monitor``); ``first_violation_time`` [s] of the first.
    - ``intervention_rate`` / ``limited_rate``: shielded agents' share of steps whose proposal
      the shield changed, and of those it only limited (the nearest certified input,
      ``shield_search``) instead of replacing it by the failsafe's; NaN for other agents.
    - ``emergency_rate`` / ``emergency_steps``: share and number of steps on emergency braking
      (neither the FMPC, its re-plan nor the re-checked stored failsafe was valid, so the
      planner braked in its lane at once, ``agents.failsafe``); NaN for other agents.
    - ``start_redraws`` / ``placement_redraws``: draws redone at reset (start without a safe
      fallback / invalid placement).
    """
    reference_speed, dt = log.reference_speed, log.dt
    ego = log.array("ego")
    tvs = np.array(log.tvs)  # (T, n_tv, 4): s, v_s, d, v_d
    inputs = log.array("inputs")
    speed = ego[:, 4]
    contact = log.contact or {}
    out: dict[str, Any] = {
        "collision": float(log.crashed),
        # The at-fault class needs the env's contact classification: without it (an env
        # that has none, or a crash with no TV in reach) the class is unknown.
        "collision_at_fault": float(bool(contact.get("at_fault", False)))
        if log.classified and (contact or not log.crashed)
        else math.nan,
        "collision_kind": str(contact.get("kind", "")),
        "collision_time": float(contact.get("time", math.nan)),
        "collision_delta_v": float(contact.get("delta_v", math.nan)),
        "offroad": float(log.offroad),
        "distance": float(ego[-1, 0] - ego[0, 0]),
        "mean_speed": float(speed.mean()),
        "mean_speed_error": float(np.abs(speed - reference_speed).mean()),
    }
    if tvs.size:
        sizes = log.tv_sizes
        lateral = np.abs(ego[:, None, 1] - tvs[:, :, 2]) < (log.ev_size[1] + sizes[None, :, 1]) / 2
        ds = tvs[:, :, 0] - ego[:, None, 0]
        gap = np.abs(ds) - (log.ev_size[0] + sizes[None, :, 0]) / 2
        out["min_gap"] = float(gap[lateral].min()) if lateral.any() else math.nan
        out["tvs_overtaken"] = float(np.sum((ds[0] > 0) & (ds[-1] < 0)))
        out["tv_lane_changes"] = float(np.sum(np.abs(tvs[-1, :, 2] - tvs[0, :, 2]) > 1.0))
    else:
        out.update(min_gap=math.nan, tvs_overtaken=0.0, tv_lane_changes=0.0)
    accel = inputs[:, 0]
    jerk = np.diff(accel) / dt if len(accel) > 1 else np.zeros(1)
    rate = np.diff(inputs[:, 1]) / dt if len(accel) > 1 else np.zeros(1)
    out.update(
        rms_accel=float(np.sqrt(np.mean(accel**2))),
        rms_jerk=float(np.sqrt(np.mean(jerk**2))),
        rms_lateral_rate=float(np.sqrt(np.mean(rate**2))),
    )
    steps = log.steps
    smpc = [s["smpc_feasible"] for s in steps if "smpc_feasible" in s]
    fmpc = [s["fmpc_feasible"] for s in steps if s.get("fmpc_feasible") is not None]
    applied = log.applied
    invariant = [s["invariant_holds"] for s in steps if s.get("invariant_holds") is not None]
    ms = np.array([s["total_ms"] for s in steps if "total_ms" in s])
    steps_n = max(len(applied), 1)
    shielded = [bool(s["intervened"]) for s in steps if "intervened" in s]  # shield:<agent>
    guarded = bool(smpc) or bool(shielded)  # a planner or a shield: it has a failsafe to fall back on
    out.update(
        smpc_feasible_rate=float(np.mean(smpc)) if smpc else math.nan,
        fmpc_feasible_rate=float(np.mean(fmpc)) if fmpc else math.nan,
        failsafe_rate=float(sum(a in FALLBACKS for a in applied) / steps_n) if guarded else math.nan,
        intervention_rate=float(np.mean(shielded)) if shielded else math.nan,
        limited_rate=float(applied.count("agent_limited") / steps_n) if shielded else math.nan,
        emergency_rate=float(applied.count("emergency") / steps_n) if guarded else math.nan,
        emergency_steps=float(applied.count("emergency")) if guarded else math.nan,
        uncertified_steps=float(invariant.count(False)) if invariant else math.nan,
        certificate_lost_steps=float(_after_first_certificate(invariant).count(False)) if invariant else math.nan,
        planner_ms_p50=float(np.median(ms)) if ms.size else math.nan,
        planner_ms_p95=float(np.percentile(ms, 95)) if ms.size else math.nan,
        planner_ms_max=float(ms.max()) if ms.size else math.nan,
        start_redraws=float(log.redraws.get("start", 0)),
        placement_redraws=float(log.redraws.get("placement", 0)),
    )  # fmt: skip
    out.update(_body_figures(log))
    out.update(_monitor_figures(log))
    out["collision_cause"] = _collision_cause(log)
    return {name: out[name] for name in (*METRICS, *LABELS)}


def _after_first_certificate(certified: list[bool]) -> list[bool]:
    """The steps from the first certified one on (none if no step was certified)."""
    return certified[certified.index(True) :] if True in certified else []


def _body_figures(log: EpisodeLog) -> dict[str, float]:
    """Smallest body distance and TTC over the episode (NaN if no TV ever came near)."""
    if not log.distances:
        return {"min_distance": math.nan, "min_ttc": math.nan}
    distance, ttc = (float(np.min(column)) for column in zip(*log.distances, strict=True))
    return {"min_distance": distance if math.isfinite(distance) else math.nan,
            "min_ttc": ttc if math.isfinite(ttc) else math.nan}  # fmt: skip


def _monitor_figures(log: EpisodeLog) -> dict[str, Any]:
    """Steps with a monitor violation, the time of the first and its one-line description."""
    if not log.monitor:
        return {"monitor_violations": math.nan, "first_violation_time": math.nan, "first_violation": ""}
    bad = [k for k, verdict in enumerate(log.monitor) if not verdict.safe]
    if not bad:
        return {"monitor_violations": 0.0, "first_violation_time": math.nan, "first_violation": ""}
    k = bad[0]
    return {"monitor_violations": float(len(bad)), "first_violation_time": float(log.time[k]),
            "first_violation": _verdict_text(log, k)}  # fmt: skip


def _verdict_text(log: EpisodeLog, k: int) -> str:
    """The monitor's verdict of step k in one line: when, which TV, where it was, what the
    agent applied."""
    v = log.monitor[k]
    applied = log.steps[k].get("applied", "") if k < len(log.steps) else ""
    lane_width = log.road[1]
    offset = abs(int(log.tvs[k][v.tv][2] // lane_width) - int(log.ego[k][1] // lane_width))
    lane = ("same", "next")[offset] if offset < 2 else "far"
    return (f"t={log.time[k]:.1f}s tv={v.tv} {v.kind} {'seen' if v.seen else 'unseen'} lane={lane} gap={v.gap:.1f}m "
            f"v_tv={v.tv_speed:.1f}m/s v_ev={log.ego[k][4]:.1f}m/s hit_in={v.time:.1f}s applied={applied}")  # fmt: skip


def _collision_cause(log: EpisodeLog) -> str:
    """For a collision: the first verdict that named the TV hit (or that none did), and
    what the agent applied in the last 2 s before the contact."""
    if not log.contact:
        return ""
    hit = int(log.contact["tv"])
    named = [k for k, v in enumerate(log.monitor) if not v.safe and v.tv == hit]
    said = f"first flagged {_verdict_text(log, named[0])}" if named else "the monitor never named it"
    recent = Counter(log.applied[-10:])
    applied = ", ".join(f"{name or 'idm/rl'} {n}" for name, n in recent.most_common())
    return f"hit tv={hit}: {said}; applied in the last 2 s: {applied}"
