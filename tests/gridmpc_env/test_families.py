"""Scenario families: deterministic per seed, inside their ranges, and always a valid env."""

from __future__ import annotations

import gymnasium as gym
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gridmpc_env import ConfigError
from gridmpc_env._validation import build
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


HARD = ("cut_in", "braking", "jam_tail", "dense", "mixed")


@pytest.mark.parametrize("name", HARD)
def test_hard_families_sweep_both_behaviours_over_both_models_and_roads(name: str) -> None:
    from gridmpc_env.families import expand_families, parse_family

    family = load_family(name)
    assert expand_families([f"family:{name}"]) == [
        f"family:{name}:tv_behaviour=responsible", f"family:{name}:tv_behaviour=non_reactive"]  # fmt: skip
    assert parse_family(f"family:{name}:tv_behaviour=non_reactive") == (name, "non_reactive", None)
    draws = [ScenarioFamily.describe(family.sample(seed)) for seed in range(60)]
    assert {d["ego_model"] for d in draws} == {"point_mass", "bicycle"}
    assert min(d["curvature"] for d in draws) < 0 < max(d["curvature"] for d in draws)
    assert max(abs(d["curvature"]) for d in draws) <= 0.004 and any(d["curvature"] == 0 for d in draws)
    assert {d["lanes"] for d in draws} == ({3, 4} if name == "dense" else {2, 3, 4})
    for behaviour, expected in (("responsible", (True, False)), ("non_reactive", (False, True))):
        section = family.sample(0, behaviour)["tv_behaviour"]
        assert (section["responsible"], section["interact"]) == expected


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), name=st.sampled_from(HARD))
def test_every_hard_draw_resets_to_a_valid_start(seed: int, name: str) -> None:
    family = load_family(name)
    env = gym.make("gridmpc-highway-v0", scenario=family.base, config=family.sample(seed, "non_reactive"))
    obs, _ = env.reset(seed=seed)
    base = env.unwrapped
    assert env.observation_space.contains(obs)
    assert base.start_is_safe()  # type: ignore[attr-defined]  # an unsafe start was redrawn
    assert len(base.tvs) >= 1  # type: ignore[attr-defined]


def test_a_tv_bound_preset_changes_the_tvs_bounds_and_nothing_else_of_a_draw() -> None:
    from gridmpc_env.families import expand_families, parse_family

    name = "family:braking:tv_bounds=realistic"
    assert parse_family(f"{name}:tv_behaviour=responsible") == ("braking", "responsible", "realistic")
    assert expand_families([name]) == [f"{name}:tv_behaviour=responsible", f"{name}:tv_behaviour=non_reactive"]
    family = load_family(name)
    plain, realistic = family.sample(7, "responsible"), family.sample(7, "responsible", "realistic")
    assert realistic["tv_model"] == {"accel": [-8.0, 2.0], "lateral_accel": [-1.0, 1.0], "lateral_speed": [-1.5, 1.5]}
    assert {k: v for k, v in realistic.items() if k != "tv_model"} == {
        k: v for k, v in plain.items() if k != "tv_model"
    }
    env = gym.make("gridmpc-highway-v0", scenario=family.base, config=realistic)
    env.reset(seed=7)
    assert tuple(env.unwrapped.tv_dynamics.u_min) == (-8.0, -1.0)  # the planner's model and ...
    assert tuple(env.unwrapped.actual_tv_dynamics.v_max[1:]) == (1.5,)  # ... the simulated TVs'
    with pytest.raises(ConfigError, match="TV bound preset"):
        parse_family("family:braking:tv_bounds=gentle")


def test_family_options_are_checked() -> None:
    with pytest.raises(ConfigError, match=r"bad family option 'speed=3'"):
        load_family("family:cut_in:speed=3")
    with pytest.raises(ConfigError, match=r"tv_behaviour: 'responsible' is not one this family sweeps"):
        load_family("family:safety:tv_behaviour=responsible")
    with pytest.raises(ConfigError, match=r"scenario: .*tvs\[0\]\.speeed"):
        build(ScenarioFamily, {"scenario": {"tvs": [{"speeed": 3.0}]}})
