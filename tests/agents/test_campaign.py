"""Collision campaign on random traffic (thesis guarantee: no collision for SMPC + FMPC
while the TVs stay within their modelled bounds)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from agents import benchmark
from agents.episode import run_episode
from agents.metrics import episode_metrics

HARD_SEEDS = (2, 3, 5)
"""Seeds of random_two_lane on which the SMPC alone runs into a TV, at fault (2, 3, 5, 12, 19,
... of the first 40); seed 10 no longer does since the terminal set changed (at 4a8d66e),
seed 0 since the point mass's footprint turns with its course as the env's body does."""


@pytest.mark.parametrize("seed", HARD_SEEDS)
def test_combined_planner_is_safe_where_smpc_alone_is_not(seed: int) -> None:
    alone = run_episode("random_two_lane", "smpc", seed)
    assert alone.crashed and alone.contact["at_fault"], "premise: the SMPC alone collides, at fault"
    log = run_episode("random_two_lane", "smpc_fmpc", seed)
    assert not log.crashed and not log.offroad


@pytest.mark.parametrize("seed", (26, 139, 307, 322))  # 51, 73, 252: their TVs no longer change lane
def test_regression_cut_in_from_the_next_lane(seed: int) -> None:
    """Seeds where a slower TV in the next lane started its lane change while the EV
    approached or was beside it: the thesis' terminal set (TVs ahead in the EV's lane only)
    let 26 and 139 collide; the cut-in-aware terminal set (TVs ahead or beside that may
    reach the EV's lane) and the braking retry of the FMPC fixed them. Since the failsafe
    work the EV drives differently and the TVs of the other old seeds (51, 73, 252) no
    longer change lanes; 307 and 322 are seeds where one does now."""
    log = run_episode("random_two_lane", "smpc_fmpc", seed)
    assert episode_metrics(log)["tv_lane_changes"] >= 1, "premise: a TV changes lane"
    assert not log.crashed and not log.offroad


@pytest.mark.slow
def test_campaign_100_episodes(tmp_path: Path, capsys) -> None:
    assert benchmark.main(["--suite", "campaign", "--episodes", "100", "--out", str(tmp_path), "--no-plots"]) == 0
    rows = benchmark.read_rows(tmp_path / "episodes.csv")
    combined = [r for r in rows if r["agent"] == "smpc_fmpc"]
    alone = [r for r in rows if r["agent"] == "smpc"]
    hits = lambda rs: sum(float(r["collision"]) > 0 or float(r["offroad"]) > 0 for r in rs)  # noqa: E731
    with capsys.disabled():
        print(f"\ncollisions or off road: smpc {hits(alone)} / 100, smpc_fmpc {hits(combined)} / 100; episodes "
              f"with a TV lane change: {sum(float(r['tv_lane_changes']) > 0 for r in combined)}")  # fmt: skip
    assert {r["status"] for r in rows} == {"ok"} and len(combined) == 100
    assert hits(combined) == 0
    assert any(float(r["tv_lane_changes"]) > 0 for r in combined)


def test_regression_safety_family_braking_chain() -> None:
    """Seed 21 of the safety family: a chain of TVs braking at their bound ahead of the EV.
    The terminal speed bound alone (v_N <= v_TV now) does not cover it; the terminal set
    keeps the stopping-distance gap, and holds in the lane the FMPC's solution ends in.
    (The family's seeds 128, 155, 227, 266 and 463, TVs that ignored the EV changing into
    it from beside or behind, are retired: with responsible TVs no TV does that any more.)"""
    from gridmpc_env.families import load_family

    family = load_family("safety")
    assert family.tv_behaviour.responsible
    overrides = family.sample(21)
    alone = run_episode(family.base, "smpc", 21, env_config=overrides)
    assert alone.crashed and alone.contact["kind"] == "rear_end", "premise: the SMPC alone runs into the chain"
    log = run_episode(family.base, "smpc_fmpc", 21, env_config=overrides)
    assert not log.crashed and not log.offroad


STOPPED_AT_THE_EDGE = {
    "traffic": None, "duration": 12.0,
    "ego": {"model": "point_mass", "s": 10.0, "speed": 30.0, "d": 1.75},
    "tvs": [{"lane": "ego", "s_ahead": [103.0, 110.0], "speed": 0.0, "maneuver": "lk"}],
}  # fmt: skip
"""The case that broke the old safety evidence: a car standing in the EV's lane, first seen
at the edge of the 100 m detection range while the EV drives 30 m/s (75 m of braking)."""


@pytest.mark.parametrize("seed", (0, 1))
def test_a_stopped_car_at_the_edge_of_the_range_is_planned_for_before_it_is_seen(seed: int) -> None:
    """Without the phantom (what the thesis plans on) the failsafe is certified at every step
    but the monitor flags it from the start; with it the EV slows for what it cannot see,
    brakes in time, and nothing is flagged."""
    blind = episode_metrics(run_episode("random_two_lane", "smpc_fmpc", seed, env_config=STOPPED_AT_THE_EDGE,
                                        agent_config={"phantoms": False}))  # fmt: skip
    assert blind["uncertified_steps"] == 0.0  # a failsafe was always certified ...
    assert blind["monitor_violations"] > 0 and blind["first_violation_time"] == 0.0  # ... not against the unseen car
    assert "front unseen lane=same" in blind["first_violation"]
    log = run_episode("random_two_lane", "smpc_fmpc", seed, env_config=STOPPED_AT_THE_EDGE)
    m = episode_metrics(log)
    assert not log.crashed and m["monitor_violations"] == 0 and m["uncertified_steps"] == 0
    assert log.ego[-1][2] < 0.5  # it stands behind the car


def test_a_faster_tv_cutting_in_alongside_is_a_side_contact_not_the_evs_fault() -> None:
    """Dense family, seed 1099, TVs ignoring the EV: a TV from behind at 34 m/s passes the EV
    and moves into its lane with its centre 3 m ahead of the EV's. The turned rectangles'
    extents overlapped along and across the road before they touched, and the classification
    once took that for a rear-end; the gap across the road closed last."""
    from gridmpc_env.families import load_family

    family = load_family("dense")
    log = run_episode(family.base, "smpc", 1099, env_config=family.sample(1099, "non_reactive"))
    assert log.crashed and np.array(log.tvs)[0, log.contact["tv"], 1] > 33.0, "premise: the fast TV hits the EV"
    assert (log.contact["kind"], log.contact["at_fault"]) == ("side", False)
    assert episode_metrics(log)["monitor_violations"] == 0  # the monitor agrees: nothing the EV answers for


def test_a_lane_change_leaves_room_for_a_car_coming_unseen_from_behind() -> None:
    """Development seed 905161 of the braking family with its random TVs all starting behind
    the EV, fast (the class the campaign on seeds 3000-3999 found: the EV's body across a
    lane line, braking in an emergency, a car closing from behind in the lane it enters).
    TV 5 drives 26 m/s in the next lane and is first seen at the rear edge of the range as
    the EV, slowing behind a braking lead, starts to change into that lane. Planned on the
    cars it sees, the EV was caught across the line with no failsafe and the monitor flagged
    it; since the in-lane FMPC refuses a plan the cars behind reach before the body is in
    the lane (development seed 922003) it is no longer at fault, but TV 5 runs into it from
    behind. With the rear phantoms the lane change waits for room for what may come unseen."""
    from gridmpc_env._validation import deep_merge
    from gridmpc_env.families import load_family

    family = load_family("braking")
    fast_from_behind = {"traffic": {"count": [2, 3], "s_ahead": [-90.0, -40.0], "speed": [26.0, 32.0]}}
    overrides = deep_merge(family.sample(905161, "responsible"), fast_from_behind)
    blind = run_episode(family.base, "smpc_fmpc", 905161, env_config=overrides, agent_config={"rear_phantoms": False})
    assert blind.crashed and blind.contact is not None and blind.contact["tv"] == 5, "premise"
    log = run_episode(family.base, "smpc_fmpc", 905161, env_config=overrides)
    m = episode_metrics(log)
    assert m["monitor_violations"] == 0 and m["emergency_steps"] == 0 and not log.crashed


def test_a_lane_change_without_a_failsafe_waits_in_the_lane() -> None:
    """Development seed 907214 of the dense family, TVs ignoring the EV: the SMPC heads for
    the next lane, whose rear phantom the failsafe cannot leave room for. Given to the
    failsafe, the refused steps brake at the EV's bound every other step while the lane
    change is certified and refused by turns, until the car behind in the EV's own lane is
    too close for any failsafe (an emergency with the body across the line). With the
    lane change waiting (the SMPC re-solved in the EV's lane and certified) the EV follows
    in its lane. Found and fixed at the failsafe campaign's decisions (no infeasibility
    certificate: with it OSQP starts later solves elsewhere and the episode takes another
    path); the planner as it is now drives it without a violation too. Since the in-lane
    FMPC refuses a plan the cars behind reach before the body is in the lane (development
    seed 922003) the given-away steps no longer end at fault, but a car runs into the EV
    from behind."""
    from gridmpc_env.families import load_family

    family = load_family("dense")
    overrides = family.sample(907214, "non_reactive")
    as_found = {"solver": {"infeasibility_certificate": False}}
    no_wait = {**as_found, "wait_uncertified_lane_change": False}
    given_away = run_episode(family.base, "smpc_fmpc", 907214, env_config=overrides, agent_config=no_wait)
    assert given_away.crashed, "premise"
    for config in (as_found, None):
        log = run_episode(family.base, "smpc_fmpc", 907214, env_config=overrides, agent_config=config)
        m = episode_metrics(log)
        assert m["monitor_violations"] == 0 and m["emergency_steps"] == 0 and not log.crashed, config
