"""Collision campaign on random traffic (thesis guarantee: no collision for SMPC + FMPC
while the TVs stay within their modelled bounds)."""

from __future__ import annotations

from pathlib import Path

import pytest

from agents import benchmark
from agents.episode import run_episode

HARD_SEEDS = (0, 2, 5, 10)
"""Seeds of random_two_lane on which the SMPC alone collides (campaign of 100 episodes)."""


@pytest.mark.parametrize("seed", HARD_SEEDS)
def test_combined_planner_is_safe_where_smpc_alone_is_not(seed: int) -> None:
    log = run_episode("random_two_lane", "smpc_fmpc", seed)
    assert not log.crashed and not log.offroad


@pytest.mark.parametrize("seed", (26, 51, 73, 139, 252))
def test_regression_cut_in_from_the_next_lane(seed: int) -> None:
    """Seeds where a slower TV in the next lane started its lane change while the EV
    approached or was beside it: the thesis' terminal set (TVs ahead in the EV's lane only)
    let these collide; the cut-in-aware terminal set (TVs ahead or beside that may reach
    the EV's lane) and the braking retry of the FMPC fixed them."""
    log = run_episode("random_two_lane", "smpc_fmpc", seed)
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


@pytest.mark.parametrize("seed", (21, 128, 155, 227, 266, 463))
def test_regression_safety_family_cut_ins_beside_and_behind(seed: int) -> None:
    """The five SMPC + FMPC collisions of the first 1000-episode safety campaign, when the
    TVs ignored the EV: a TV beside or just behind it changed into its lane (155, 227, 463
    alongside with 2-4 m of body overlap; 128 and 266 faster, from 6 m and 1.4 m behind).
    The safe set (3.3) assumes the vehicles behind and beside do not do that; the family's
    TVs now honour it (IDM following, MOBIL's gap check: ``tv_behaviour.responsible``).
    Seed 21 collided once they did: a chain of TVs braking at their bound, which the
    terminal speed bound alone (v_N <= v_TV now) does not cover; the terminal set now
    keeps the stopping-distance gap, and holds in the lane the FMPC's solution ends in."""
    from gridmpc_env.families import load_family

    family = load_family("safety")
    assert family.tv_behaviour.responsible
    log = run_episode(family.base, "smpc_fmpc", seed, env_config=family.sample(seed))
    assert not log.crashed and not log.offroad
