"""Per-episode metrics (DESIGN.md section 6) from an :class:`~agents.episode.EpisodeLog`."""

from __future__ import annotations

import numpy as np

from agents.episode import EpisodeLog

METRICS = (
    "collision", "rear_collision", "offroad", "distance", "mean_speed", "mean_speed_error", "tvs_overtaken",
    "tv_lane_changes", "min_gap", "min_ttc",
    "rms_accel", "rms_jerk", "rms_lateral_rate", "smpc_feasible_rate", "fmpc_feasible_rate", "failsafe_rate",
    "invariant_violations",
    "planner_ms_p50", "planner_ms_p95", "planner_ms_max",
)  # fmt: skip
"""Column names, in order; rates are fractions of the steps, NaN where not applicable."""
FALLBACKS = ("failsafe_replan", "failsafe", "terminal_law")
"""``applied`` values of a step whose SMPC input was not applied (``failsafe_rate``)."""


def episode_metrics(log: EpisodeLog) -> dict[str, float]:
    """Safety, efficiency, comfort and compute figures of one episode.

    - ``rear_collision``: the collision came from behind: the nearest TV at the last step
      is behind the EV's centre and faster (a TV ran into the EV; our TVs do not react to
      the EV, and the thesis' safe set, 3.3, bounds the EV only by TVs ahead).
    - ``min_gap``: smallest bumper-to-bumper distance to a TV that overlaps the EV laterally [m]
      (negative: the bodies overlap).
    - ``min_ttc``: smallest time to collision with such a TV ahead that the EV closes on [s].
    - ``tvs_overtaken``: TVs that started ahead of the EV's centre and ended behind it.
    - ``tv_lane_changes``: TVs whose d moved by more than 1 m (they changed, or began to change, lane).
    - ``rms_lateral_rate``: RMS rate of the second input (a_d or steering) [unit / s].
    - ``invariant_violations``: SMPC + FMPC steps without a certified failsafe (no FMPC has
      succeeded yet in the episode); NaN for other agents.
    """
    reference_speed, dt = log.reference_speed, log.dt
    ego = log.array("ego")
    tvs = np.array(log.tvs)  # (T, n_tv, 4): s, v_s, d, v_d
    inputs = log.array("inputs")
    speed = ego[:, 4]
    out: dict[str, float] = {
        "collision": float(log.crashed),
        "rear_collision": _rear_collision(log, ego, tvs),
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
        closing = ego[:, None, 2] - tvs[:, :, 1]  # > 0: the EV is faster
        ahead = lateral & (ds > 0) & (closing > 1e-6)
        ttc = np.where(ahead, np.maximum(gap, 0.0) / np.where(closing > 1e-6, closing, 1.0), np.inf)
        out["min_gap"] = float(gap[lateral].min()) if lateral.any() else float("nan")
        out["min_ttc"] = float(ttc.min()) if np.isfinite(ttc).any() else float("nan")
        out["tvs_overtaken"] = float(np.sum((ds[0] > 0) & (ds[-1] < 0)))
        out["tv_lane_changes"] = float(np.sum(np.abs(tvs[-1, :, 2] - tvs[0, :, 2]) > 1.0))
    else:
        out.update(min_gap=float("nan"), min_ttc=float("nan"), tvs_overtaken=0.0, tv_lane_changes=0.0)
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
    out.update(
        smpc_feasible_rate=float(np.mean(smpc)) if smpc else float("nan"),
        fmpc_feasible_rate=float(np.mean(fmpc)) if fmpc else float("nan"),
        failsafe_rate=float(sum(a in FALLBACKS for a in applied) / max(len(applied), 1)) if smpc else float("nan"),
        invariant_violations=float(invariant.count(False)) if invariant else float("nan"),
        planner_ms_p50=float(np.median(ms)) if ms.size else float("nan"),
        planner_ms_p95=float(np.percentile(ms, 95)) if ms.size else float("nan"),
        planner_ms_max=float(ms.max()) if ms.size else float("nan"),
    )  # fmt: skip
    return {name: out[name] for name in METRICS}


def _rear_collision(log: EpisodeLog, ego: np.ndarray, tvs: np.ndarray) -> float:
    if not log.crashed or not tvs.size:
        return 0.0
    ds = tvs[-1, :, 0] - ego[-1, 0]
    dd = tvs[-1, :, 2] - ego[-1, 1]
    nearest = int(np.argmin(np.hypot(ds, dd)))
    return float(ds[nearest] < 0 and tvs[-1, nearest, 1] > ego[-1, 2])
