"""Episode metrics against hand-computed values on a small constructed log."""

from __future__ import annotations

import numpy as np
import pytest

from agents.episode import EpisodeLog, run_episode
from agents.metrics import LABELS, METRICS, episode_metrics
from gridmpc_env.safety import Verdict


def _log() -> EpisodeLog:
    log = EpisodeLog("test", "smpc_fmpc", 0, tv_sizes=np.array([[5.0, 2.0]]))
    # EV at 30 m/s in lane 0, TV at 25 m/s 20 m ahead in the same lane: the EV closes at 5 m/s.
    for k in range(3):
        t = 0.2 * k
        log.time.append(t)
        log.ego.append(np.array([30.0 * t, 1.75, 30.0, 0.0, 30.0, 0.0]))
        log.tvs.append(np.array([[20.0 + 25.0 * t, 25.0, 1.75, 0.0]]))
        log.inputs.append(np.array([1.0 * k, 0.1 * k]))
        log.steps.append({"smpc_feasible": True, "fmpc_feasible": k != 1, "applied": "smpc" if k != 1 else "failsafe",
                          "total_ms": 2.0 + k, "invariant_holds": k != 2})  # fmt: skip
        log.distances.append((15.0 - k, 2.6 + k))  # body distance [m], TTC [s] of the step
        safe = k != 1
        log.monitor.append(Verdict(True) if safe else Verdict(False, 0, 1.4, "front", True, 14.0, 25.0))
    return log


def test_metrics_on_a_constructed_episode() -> None:
    m = episode_metrics(_log())
    assert list(m) == [*METRICS, *LABELS]
    assert m["distance"] == pytest.approx(12.0) and m["mean_speed"] == 30.0 and m["mean_speed_error"] == 0.0
    # bumper gap 20 - 5 = 15 at the start, shrinking by 1 m per step to 13 m
    assert m["min_gap"] == pytest.approx(13.0)
    assert (m["min_distance"], m["min_ttc"]) == (13.0, 2.6)  # the smallest over the steps
    assert m["tvs_overtaken"] == 0.0 and m["tv_lane_changes"] == 0.0
    assert m["rms_accel"] == pytest.approx(np.sqrt((0 + 1 + 4) / 3))
    assert m["rms_jerk"] == pytest.approx(5.0)  # steps of 1 m/s^2 every 0.2 s
    assert m["rms_lateral_rate"] == pytest.approx(0.5)
    assert m["smpc_feasible_rate"] == 1.0 and m["fmpc_feasible_rate"] == pytest.approx(2 / 3)
    assert m["failsafe_rate"] == pytest.approx(1 / 3)
    assert m["uncertified_steps"] == m["certificate_lost_steps"] == 1.0  # the last: certified before
    assert (m["planner_ms_p50"], m["planner_ms_max"]) == (3.0, 4.0)
    assert (m["monitor_violations"], m["first_violation_time"]) == (1.0, 0.2)
    assert (
        m["first_violation"]
        == "t=0.2s tv=0 front seen lane=same gap=14.0m v_tv=25.0m/s v_ev=30.0m/s hit_in=1.4s applied=failsafe"
    )
    assert m["collision"] == m["collision_at_fault"] == 0.0 and m["collision_kind"] == ""


def test_a_lost_certificate_is_an_uncertified_step_after_a_certified_one() -> None:
    """Recursive feasibility promises no uncertified step once a failsafe was certified; the
    steps before the first are the start the planner was handed, counted apart."""
    log = _log()
    for step, certified in zip(log.steps, (False, True, False), strict=True):
        step["invariant_holds"] = certified
    m = episode_metrics(log)
    assert (m["uncertified_steps"], m["certificate_lost_steps"]) == (2.0, 1.0)
    for step in log.steps:
        step["invariant_holds"] = False  # never certified: nothing lost
    m = episode_metrics(log)
    assert (m["uncertified_steps"], m["certificate_lost_steps"]) == (3.0, 0.0)
    for step in log.steps:
        step["invariant_holds"] = None  # no planner, no shield
    assert np.isnan(episode_metrics(log)["certificate_lost_steps"])


def test_metrics_of_a_real_episode() -> None:
    log = run_episode("thesis_linear_lk", "smpc_fmpc", 0)
    m = episode_metrics(log)
    assert m["collision"] == 0.0 and m["tvs_overtaken"] == 1.0 and m["min_gap"] > 5.0
    assert m["tv_lane_changes"] == 0.0  # the thesis TV keeps its lane
    assert m["uncertified_steps"] == 0.0  # a failsafe existed at every step
    assert 28.0 < m["mean_speed"] < 30.5 and m["planner_ms_p95"] >= m["planner_ms_p50"] > 0


def test_the_at_fault_class_is_unknown_without_a_classified_contact() -> None:
    crashed, unclassified = _log(), _log()
    crashed.crashed = True  # a crash the env found no TV for (contact None)
    unclassified.classified = False  # an env without contact classification
    assert np.isnan(episode_metrics(crashed)["collision_at_fault"])
    assert np.isnan(episode_metrics(unclassified)["collision_at_fault"])
    assert episode_metrics(_log())["collision_at_fault"] == 0.0  # classified, no contact


def test_tv_lane_changes_counts_a_lane_change() -> None:
    log = run_episode("thesis_bicycle_lc", "idm", 0)  # the TV changes to the left lane
    assert episode_metrics(log)["tv_lane_changes"] == 1.0


def test_the_contact_becomes_the_collision_columns() -> None:
    log = _log()
    log.crashed = True
    log.contact = {"tv": 0, "time": 0.4, "kind": "from_behind", "at_fault": False, "delta_v": 2.5}
    m = episode_metrics(log)
    assert (m["collision"], m["collision_at_fault"], m["collision_kind"], m["collision_delta_v"]) == (
        1.0, 0.0, "from_behind", 2.5)  # fmt: skip
    assert m["collision_cause"] == (
        "hit tv=0: first flagged t=0.2s tv=0 front seen lane=same gap=14.0m v_tv=25.0m/s v_ev=30.0m/s hit_in=1.4s "
        "applied=failsafe; applied in the last 2 s: smpc 2, failsafe 1"
    )
