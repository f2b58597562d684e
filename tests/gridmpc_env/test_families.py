"""Scenario families: deterministic per seed, inside their ranges, and always a valid env."""

from __future__ import annotations

import gymnasium as gym
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gridmpc_env._validation import ConfigError, build
from gridmpc_env.families import ARC_SWEEP, ScenarioFamily, load_family


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_every_draw_is_a_valid_env_within_the_ranges(seed: int) -> None:
    family = load_family("safety")
    overrides = family.sample(seed)
    assert overrides == family.sample(seed)  # the seed alone decides
    road = overrides["road"]
    assert family.lanes[0] <= road["lanes"] <= family.lanes[1]
    if road["curvature"]:
        assert family.curvature[0] <= abs(road["curvature"]) <= family.curvature[1]
        assert abs(road["curvature"]) * (road["length"] - road["curve_start"]) == pytest.approx(ARC_SWEEP)
    assert 0 < overrides["ego"]["d"] < road["lanes"] * 3.5
    env = gym.make("gridmpc-highway-v0", scenario=family.base, config=overrides)
    env.reset(seed=seed)
    assert len(env.unwrapped.tvs) == overrides["traffic"]["count"][0]  # type: ignore[attr-defined]
    assert family.tvs[0] <= len(env.unwrapped.tvs) <= family.tvs[1]  # type: ignore[attr-defined]


def test_draws_cover_the_family() -> None:
    family = load_family("family:safety")
    draws = [ScenarioFamily.describe(family.sample(seed)) for seed in range(200)]
    assert {d["lanes"] for d in draws} == {2, 3, 4}
    assert {d["ego_model"] for d in draws} == {"point_mass", "bicycle"}
    curvatures = [d["curvature"] for d in draws]
    assert min(curvatures) < 0 < max(curvatures) and 0.3 < sum(k == 0 for k in curvatures) / 200 < 0.7


def test_bad_families_are_refused(tmp_path) -> None:
    with pytest.raises(ConfigError, match="lanes"):
        build(ScenarioFamily, {"lanes": [3, 2]})
    with pytest.raises(ConfigError, match=r"unknown config key 'f\.curve'"):
        build(ScenarioFamily, {"curve": 0.1}, "f")
    with pytest.raises(ConfigError, match=r"ego_models.*'truck'"):
        build(ScenarioFamily, {"ego_models": ["truck"]})
    with pytest.raises(ConfigError, match="unknown family 'nosuch'"):
        load_family("nosuch")
