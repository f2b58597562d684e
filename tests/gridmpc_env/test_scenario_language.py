"""The scenario language: draws per episode, scripted TVs beside random traffic, relative
placement, queues, events (brake, lane change, speed), stopped cars and TVs from behind."""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest

from gridmpc_env import ConfigError, EnvConfig, load_scenario
from gridmpc_env.env import unwrap

QUIET = {"traffic": None, "duration": 20.0, "road": {"lanes": 3}}
EGO = {"model": "point_mass", "s": 100.0, "d": 5.25, "speed": 25.0, "reference_speed": 25.0}


def _env(**config):
    data = {**QUIET, "ego": EGO, **config}
    env = gym.make("gridmpc-highway-v0", config=data)
    return env, unwrap(env)


def _drive(env, steps: int):
    """Let the EV coast in its lane (no acceleration) for ``steps``; return the TV states."""
    coast = unwrap(env).actions.to_normalized(np.zeros(2)).astype(np.float32)
    states = []
    for _ in range(steps):
        env.step(coast)
        states.append(np.array([tv.state for tv in unwrap(env).tvs]))
    return np.array(states)


# --- draws -----------------------------------------------------------------------------------
def test_ranges_and_choices_are_drawn_per_episode_from_the_seed() -> None:
    env, base = _env(
        ego={**EGO, "speed": [20.0, 30.0]},
        tvs=[{"s_ahead": [30.0, 60.0], "lane": {"choice": ["ego", 0]}, "speed": {"choice": [0.0, [10.0, 12.0]]}}],
        queues=[{"lane": 0, "count": [1, 3], "s_ahead": 150.0, "speed": 10.0}],
    )
    draws = []
    for seed in range(40):
        env.reset(seed=seed)
        tv = base.config.tvs[0]
        draws.append((base.config.ego.speed, tv.s - base.config.ego.s, tv.d, tv.speed, len(base.tvs)))
        assert 20.0 <= base.config.ego.speed <= 30.0 and base.ego.state[1] == base.config.ego.speed
    _, ahead, lanes, tv_speeds, counts = (np.array(x) for x in zip(*draws, strict=True))
    assert np.all((ahead >= 30.0) & (ahead <= 60.0)) and set(lanes) == {1.75, 5.25}
    assert set(np.round(tv_speeds[tv_speeds > 0])) <= {10.0, 11.0, 12.0} and (tv_speeds == 0.0).any()
    assert set(counts) == {2, 3, 4}  # the scripted TV and 1-3 queue members, inclusive
    env.reset(seed=7)
    first = (base.config.ego.speed, base.config.tvs[0].s)
    env.reset(seed=8)
    env.reset(seed=7)
    assert (base.config.ego.speed, base.config.tvs[0].s) == first  # the seed alone decides


def test_a_config_without_draws_takes_nothing_from_the_generator() -> None:
    config = EnvConfig.from_dict(load_scenario("thesis_linear_lk"))
    rng = np.random.default_rng(3)
    assert config.episode(rng) is config and rng.random() == np.random.default_rng(3).random()


def test_specs_round_trip_and_are_validated_at_both_ends() -> None:
    data = load_scenario("thesis_linear_lk", {"tvs": [{"s": [40.0, 60.0], "speed": {"choice": [20.0, 25.0]}}]})
    assert data["tvs"][0]["s"] == [40.0, 60.0] and data["tvs"][0]["speed"] == {"choice": [20.0, 25.0]}
    assert EnvConfig.from_dict(data).to_dict() == data


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"ego": {"length": [4.0, 5.0]}}, "ego.length: cannot be drawn per episode"),
        ({"ego": {"speed": [20.0, 45.0]}}, "ego.speed: must lie in speed_bounds"),
        ({"tvs": [{"s": [60.0, 40.0]}]}, "tvs[0].s: a range needs lo <= hi"),
        ({"tvs": [{"s": [40.0, 50.0, 60.0]}]}, "tvs[0].s: a range must be [lo, hi]"),
        ({"tvs": [{"maneuver": ["lk", "lc"]}]}, "tvs[0].maneuver: a list is a range [lo, hi] of numbers; for a choice"),
        ({"tvs": [{"lane": ["ego", 0]}]}, "tvs[0].lane: a range must be [lo, hi] of two numbers"),
        ({"tvs": [{"speed": {"choice": []}}]}, "tvs[0].speed: choice needs a non-empty list"),
        ({"tvs": [{"lane": "behind_ego"}]}, "tvs[0].lane"),
        ({"tvs": [{"events": [{"kind": "brake", "speed": 0.0}]}]}, "tvs[0].events[0].at: give exactly one trigger"),
        ({"tvs": [{"events": [{"kind": "brake", "at": 1.0}]}]}, "tvs[0].events[0].speed: brake needs a speed"),
        ({"tvs": [{"events": [{"kind": "brake", "at": 1.0, "speed": 0.0, "decel": 5.0}]}]},
         "tvs[0].events[0].decel: must be within the TV model's bound (3.0 m/s^2)"),
        ({"tvs": [{"events": [{"kind": "lane_change", "at": 1.0}]}]}, "tvs[0].events[0].to: lane_change needs"),
        ({"tvs": [{"events": [{"kind": "lane_change", "at": 1.0, "lane": 4}]}]}, "tvs[0].events[0].lane: must be <"),
        ({"queues": [{"count": -1}]}, "queues[0].count: must be >= 0"),
        ({"queues": [{"lane": 3}]}, "queues[0].lane: must be < lanes"),
        ({"queues": [{"count": [1, 10]}]}, "observation.max_tvs: must be >= the number of TVs"),
    ],
)  # fmt: skip
def test_bad_scenario_language_names_the_key(override, message: str) -> None:
    with pytest.raises(ConfigError) as err:
        load_scenario("thesis_linear_lk", override)
    assert message in str(err.value)


def test_an_unplaceable_draw_is_redrawn_and_an_impossible_one_named() -> None:
    tvs = [{"lane": "ego", "s_ahead": [20.0, 40.0]}, {"lane": "ego", "s_ahead": [20.0, 40.0]}]
    env, base = _env(tvs=tvs)
    redraws = []
    for seed in range(20):
        redraws.append(env.reset(seed=seed)[1]["redraws"]["placement"])
        assert abs(base.tvs[0].s - base.tvs[1].s) >= 5.0  # never on top of each other
    assert max(redraws) > 0
    env, _ = _env(ego={**EGO, "d": 8.75}, tvs=[{"lane": "left_of_ego", "s_ahead": 40.0}])
    with pytest.raises(ConfigError, match=r"tvs\[0\].lane: no lane 'left_of_ego' with the EV in lane 2 of 3"):
        env.reset(seed=0)


# --- placement, traffic ------------------------------------------------------------------------
def test_scripted_tvs_and_random_traffic_share_one_scenario() -> None:
    traffic = {"count": [4, 4], "s_ahead": [-40.0, 150.0], "min_gap": 10.0, "reject_meeting": False}
    env, base = _env(tvs=[{"lane": "beside_ego", "s_ahead": 50.0, "speed": 20.0}], traffic=traffic)
    sides, behind = set(), 0
    for seed in range(10):
        env.reset(seed=seed)
        assert len(base.tvs) == 5 and base.tvs[0].config.speed == 20.0  # scripted first, then random
        sides.add(base.tvs[0].start_lane)
        for other in base.tvs[1:]:
            if other.start_lane == base.tvs[0].start_lane:  # random TVs keep the gap to the scripted one
                assert abs(other.s - base.tvs[0].s) >= 10.0 + 5.0
        behind += sum(tv.s < base.ego.s for tv in base.tvs)
    assert behind > 0  # traffic behind the EV, too
    assert sides == {0, 2}  # beside_ego: either neighbour of the EV's middle lane


def test_a_queue_follows_its_braking_lead_and_a_stopped_car_beyond_the_range_is_unseen() -> None:
    queue = {"lane": 0, "count": 4, "s_ahead": 40.0, "speed": 20.0,
             "lead_events": [{"kind": "brake", "at": 1.0, "speed": 0.0}]}  # fmt: skip
    stopped = {"lane": 2, "s_ahead": 140.0, "speed": 0.0, "maneuver": "lk"}
    env, base = _env(tvs=[stopped], queues=[queue], tv_behaviour={"responsible": False})
    obs, _ = env.reset(seed=0)
    tvs = base.tvs
    assert [round(b.s - a.s, 6) for a, b in itertools.pairwise(tvs[1:])] == [5.0 + 20.0 * 1.5 + 5.0] * 3  # s* + length
    assert obs["tvs"][0, 0] == 0.0  # 140 m ahead: beyond the 100 m detection range
    early = _drive(env, 15)
    assert base.observer.in_range(base.ego, early[-1][:1])[0]  # 65 m ahead after 3 s: now seen
    states = np.concatenate([early, _drive(env, 75)])
    lead, follower = states[:, 4], states[:, 1]
    assert lead[-1, 1] < 0.2 and follower[-1, 1] < 0.5  # the queue came to a stop behind its lead
    assert np.min(np.diff(states[:, 1:, 0], axis=1)) > 5.0  # and no TV ran into the one ahead
    t_stop = np.argmax(lead[:, 1] < 0.1) * 0.2
    assert t_stop == pytest.approx(1.0 + 20.0 / 3.0, abs=0.5)  # braking at the model's bound, 3 m/s^2
    assert not base._crashed  # the EV coasted past the stopped car beside it


def test_lane_change_events_fire_on_distance_and_come_back() -> None:
    cut_in = {"lane": 2, "s_ahead": 40.0, "speed": 15.0, "maneuver": "lk",
              "events": [{"kind": "lane_change", "to": "ego", "within": 25.0},
                         {"kind": "lane_change", "to": "start", "after": 6.0}]}  # fmt: skip
    ego = {**EGO, "speed": 18.0, "reference_speed": 18.0}  # closes in at 3 m/s, never catches it
    env, _ = _env(ego=ego, tvs=[cut_in], tv_behaviour={"responsible": False})
    env.reset(seed=0)
    states = _drive(env, 100)
    d = states[:, 0, 2]
    gap = states[:, 0, 0] - (100.0 + 18.0 * 0.2 * np.arange(1, 101)) - 5.0
    start = int(np.argmax(np.abs(d - 8.75) > 0.2))
    assert gap[start - 1] <= 25.0 + 2.0 and gap[max(start - 3, 0)] > 25.0 - 10.0  # it moved once within 25 m
    assert d.min() < 7.0 - 1.0  # its whole body into the EV's lane ...
    assert d[-1] == pytest.approx(8.75, abs=0.3)  # ... and back to its start lane
    assert np.abs(np.diff(d) / 0.2).max() <= 1.0 + 1e-6  # within the lateral-speed bound


def test_speed_events_and_a_faster_tv_from_behind() -> None:
    fast = {"lane": 0, "s_ahead": -40.0, "speed": 33.0, "maneuver": "lk",
            "events": [{"kind": "speed", "at": 4.0, "speed": 20.0}]}  # fmt: skip
    env, _ = _env(tvs=[fast], tv_behaviour={"responsible": False})
    env.reset(seed=0)
    states = _drive(env, 60)
    v, ahead = states[:, 0, 1], states[:, 0, 0] - (100.0 + 25.0 * 0.2 * np.arange(1, 61))
    assert v[:19].min() > 32.0 and v[-1] == pytest.approx(20.0, abs=0.5)  # it tracks the new reference
    assert ahead[0] < 0 < ahead.max()  # it came from behind and passed the EV


def test_a_lane_index_places_a_tv_on_that_lane() -> None:
    env, base = _env(tvs=[{"lane": 2, "s": 150.0, "speed": 20.0}])
    env.reset(seed=0)
    assert (base.tvs[0].s, base.tvs[0].d) == (150.0, 8.75)
    with pytest.raises(ConfigError, match=r"tvs\[0\].lane: must be < lanes \(3\), got 3"):
        _env(tvs=[{"lane": 3, "s": 150.0}])
