"""Collision campaign on random traffic (thesis guarantee: no collision for SMPC + FMPC
while the TVs stay within their modelled bounds)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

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


def _campaign_module():
    path = Path(__file__).resolve().parents[2] / "scripts" / "campaign.py"
    spec = importlib.util.spec_from_file_location("campaign", path)
    module = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_campaign_100_episodes(capsys) -> None:
    campaign = _campaign_module()
    rows = [campaign.episode_metrics(("random_two_lane", agent, seed)) for agent in ("smpc", "smpc_fmpc")
            for seed in range(100)]  # fmt: skip
    combined = [r for r in rows if r["agent"] == "smpc_fmpc"]
    alone = [r for r in rows if r["agent"] == "smpc"]
    with capsys.disabled():
        print(f"\ncollisions: smpc {sum(r['crashed'] for r in alone)} / 100, "
              f"smpc_fmpc {sum(r['crashed'] for r in combined)} / 100; "
              f"episodes with a TV lane change: {sum(r['tv_lane_change'] for r in combined)}")  # fmt: skip
    assert sum(r["crashed"] or r["offroad"] for r in combined) == 0
    assert any(r["tv_lane_change"] for r in combined)
