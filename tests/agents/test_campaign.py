"""Collision campaign on random traffic (thesis guarantee: no collision for SMPC + FMPC
while the TVs stay within their modelled bounds)."""

from __future__ import annotations

from pathlib import Path

import pytest

from agents import benchmark
from agents.episode import run_episode
from agents.metrics import episode_metrics

HARD_SEEDS = (0, 2, 5)
"""Seeds of random_two_lane on which the SMPC alone runs into a TV (campaign of 100
episodes); seed 10 no longer does since the terminal set changed (at 4a8d66e) and is retired."""


@pytest.mark.parametrize("seed", HARD_SEEDS)
def test_combined_planner_is_safe_where_smpc_alone_is_not(seed: int) -> None:
    alone = run_episode("random_two_lane", "smpc", seed)
    assert alone.crashed and alone.contact["at_fault"], "premise: the SMPC alone collides, at fault"
    log = run_episode("random_two_lane", "smpc_fmpc", seed)
    assert not log.crashed and not log.offroad


@pytest.mark.parametrize("seed", (26, 51, 73, 139, 252))
def test_regression_cut_in_from_the_next_lane(seed: int) -> None:
    """Seeds where a slower TV in the next lane started its lane change while the EV
    approached or was beside it: the thesis' terminal set (TVs ahead in the EV's lane only)
    let these collide; the cut-in-aware terminal set (TVs ahead or beside that may reach
    the EV's lane) and the braking retry of the FMPC fixed them."""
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
