"""The stock highway-env adapter (issue 7): frames, observation, estimator, actions, runner."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents import benchmark
from agents.ev_model import make_model
from gridmpc_env import ConfigError, make_env
from gridmpc_env.env import unwrap
from gridmpc_env.observation import TV_FEATURES, validate_observation
from gridmpc_env.stock import (
    LANE_WIDTH,
    EstimatorSettings,
    ManeuverEstimator,
    StockHighwayEnv,
    parse_stock,
    to_highway_frame,
    to_road_frame,
)

FAST = "highway-fast-v0:lanes_count=3:vehicles_count=8"
COL = {name: i for i, name in enumerate(TV_FEATURES)}


@settings(max_examples=50, deadline=None)
@given(
    x=st.floats(0.0, 1e4), y=st.floats(-2.0, 14.0), heading=st.floats(-1.0, 1.0), lanes=st.integers(1, 6)
)  # fmt: skip
def test_frame_conversion_round_trips(x: float, y: float, heading: float, lanes: int) -> None:
    back = to_highway_frame(*to_road_frame(x, y, heading, lanes), lanes)
    np.testing.assert_allclose(back, (x, y, heading), atol=1e-9)


@pytest.mark.parametrize("lanes", [2, 3, 4])
def test_a_vehicle_on_highway_lane_k_is_at_our_lane_centre(lanes: int) -> None:
    env = make_env(f"highway-fast-v0:lanes_count={lanes}:vehicles_count={lanes}")
    base = unwrap(env)
    env.reset(seed=0)
    ego = base.ego
    for k, vehicle in enumerate(base.tvs):  # put TV k on highway-env lane k, 20 m ahead per lane
        vehicle.position = np.array([ego.position[0] + 20.0 * (k + 1), LANE_WIDTH * k])
        vehicle.heading = 0.0
    obs = base._observe()
    rows = obs["tvs"][obs["tvs"][:, COL["presence"]] > 0]
    by_s = rows[np.argsort(rows[:, COL["s"]])]
    expected = [
        (lanes - 1 - k) * LANE_WIDTH + LANE_WIDTH / 2 for k in range(lanes)
    ]  # lane 0 of highway-env is our leftmost
    np.testing.assert_allclose(by_s[:, COL["d"]], expected, atol=1e-6)
    assert obs["ego"][1] == pytest.approx(to_road_frame(*ego.position, ego.heading, lanes)[1])


def test_the_adapters_observation_passes_our_envs_checks() -> None:
    env = make_env(FAST)
    obs, info = env.reset(seed=3)
    for _ in range(15):
        assert env.observation_space.contains(obs)
        validate_observation(obs, env.observation_space)
        present = obs["tvs"][:, COL["presence"]] > 0
        assert present.any()
        rows = obs["tvs"][present]
        np.testing.assert_allclose(rows[:, COL["p_lk"]] + rows[:, COL["p_lc"]], 1.0, atol=1e-6)
        lane_of = np.clip(np.floor(rows[:, COL["d"]] / LANE_WIDTH), 0, 2)
        target = np.floor(rows[:, COL["lc_d"]] / LANE_WIDTH)
        assert np.all(np.abs(target - lane_of) <= 1)  # the LC target is an adjacent lane (or none)
        obs, _, terminated, truncated, info = env.step(np.zeros(2))
        assert set(info) >= {"time", "crashed", "offroad", "tv_true_states", "ego_state"}
        if terminated or truncated:
            break


def test_the_estimator_reads_lane_changes_from_lateral_motion() -> None:
    settings_ = EstimatorSettings()
    estimator = ManeuverEstimator(settings_, lanes=3, lane_width=4.0)
    assert estimator.update(0, 6.0, 0.0) == (1 - settings_.prior, settings_.prior, 2)  # still: prior, to the left
    assert estimator.update(1, 10.0, 0.0)[2] == 1  # the leftmost lane: to the right
    for _ in range(3):
        p_lk, p_lc, lane = estimator.update(2, 6.5, 4.0)
    assert p_lk == pytest.approx(1 - p_lc)  # drifting left at 4 m/s
    assert lane == 2 and p_lc == pytest.approx(settings_.max_p_lc)
    for _ in range(3):
        _, p_lc, lane = estimator.update(3, 5.8, -0.2)  # slowly right: projected 0.4 m from the centre
    assert p_lc == settings_.prior


def test_our_steering_left_moves_the_highway_ego_left_as_our_bicycle_predicts() -> None:
    env = make_env(FAST)
    base = unwrap(env)
    obs, _ = env.reset(seed=0)
    model = make_model(base, 0.1)
    x = model.state_from_obs(obs["ego"])
    u = np.array([1.0, 0.02])  # accelerate and steer left (positive in our frame)
    for _ in range(5):
        obs, *_ = env.step(base.actions.to_normalized(u))
        x = model.step(x, u)
    measured = model.state_from_obs(obs["ego"])
    assert measured[2] > base.geometry.lane_centre(base.geometry.lane_index(float(x[2]))) - 2.0
    # Assumption 4: the planner's bicycle is highway-env's kinematic Vehicle, integrated at 15 Hz.
    np.testing.assert_allclose(measured, x, atol=0.05)


@pytest.mark.parametrize(
    ("name", "message"),
    [
        ("merge-v0", "unknown stock env 'merge-v0'"),
        ("highway-v0:lanes=3", "bad override 'lanes=3'"),
        ("highway-v0:lanes_count=three", "lanes_count must be a number"),
        ("highway-v0:vehicles_density=-1", "must be a finite number >= 0"),
    ],
)
def test_bad_stock_names_are_refused(name: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        parse_stock(name)


def test_bad_adapter_settings_are_refused() -> None:
    with pytest.raises(ConfigError, match="unknown stock adapter key"):
        StockHighwayEnv("highway-fast-v0", settings={"hihgway": {}})
    with pytest.raises(ConfigError, match="acceleration_range"):
        StockHighwayEnv("highway-fast-v0", settings={"highway": {"action": {"acceleration_range": [-5, 5]}}})
    with pytest.raises(ConfigError, match="tv_model"):
        StockHighwayEnv("highway-fast-v0", settings={"env": {"tv_model": {"accel": [1.0, 2.0]}}})


def test_the_runner_drives_stock_scenarios(tmp_path: Path) -> None:
    argv = ["--scenarios", f"{FAST},highway-fast-v0:lanes_count=2:vehicles_count=4", "--agents", "idm,smpc_fmpc",
            "--episodes", "1", "--out", str(tmp_path), "--no-plots", "--workers", "1"]  # fmt: skip
    assert benchmark.main(argv) == 0
    rows = benchmark.read_rows(tmp_path / "episodes.csv")
    assert {r["status"] for r in rows} == {"ok"} and len(rows) == 4
    assert {r["lanes"] for r in rows} == {"3", "2"} and {r["ego_model"] for r in rows} == {"bicycle"}
    assert all(float(r["mean_speed"]) > 10 for r in rows)
    assert {r["collision_at_fault"] for r in rows} <= {"0.0", "1.0"}  # contacts are classified here too
    assert all(float(r["min_distance"]) >= 0.0 for r in rows if r["min_distance"] != "nan")


def test_the_adapter_pays_our_reward_and_keeps_highway_envs_in_the_info() -> None:
    env = make_env(FAST)
    base = unwrap(env)
    env.reset(seed=0)
    _, reward, _, _, info = env.step(np.zeros(2))
    tracking = 1.0 - abs(float(base.ego.speed) - 30.0) / 30.0
    assert info["rewards"]["speed"] == pytest.approx(base.config.reward.speed * tracking)
    assert reward == pytest.approx(sum(info["rewards"].values()))
    assert 0.0 <= info["stock_reward"] <= 1.0  # highway-env's normalized reward
    assert info["v_s"] == pytest.approx(float(base.ego.speed), rel=1e-3)  # straight, no steering


def _staged(
    offset: float, tv_speed: float, ev_speed: float, tv_y: float, stock_id: str = "highway-fast-v0"
) -> tuple[object, StockHighwayEnv]:
    """``stock_id`` with 3 lanes and one TV, the EV in the middle lane (highway-env's y = 4)
    at ``ev_speed``, the TV ``offset`` ahead at highway-env's ``tv_y``, driving at
    ``tv_speed`` (its IDM target too)."""
    env = make_env(f"{stock_id}:lanes_count=3:vehicles_count=1")
    base = unwrap(env)
    env.reset(seed=0)
    network, ego, tv = base.road.network, base.ego, base.tvs[0]
    ego.position, ego.speed = np.array([ego.position[0], 4.0]), ev_speed
    tv.position = np.array([ego.position[0] + offset, tv_y])
    tv.heading, tv.speed, tv.target_speed = ego.heading, tv_speed, tv_speed
    for vehicle in (ego, tv):
        vehicle.lane_index = network.get_closest_lane_index(vehicle.position, vehicle.heading)
        vehicle.lane = network.get_lane(vehicle.lane_index)
    tv.target_lane_index = tv.lane_index
    return env, base


@pytest.mark.parametrize(
    ("offset", "tv_speed", "ev_speed", "tv_y", "action", "kind", "at_fault"),
    [
        (15.0, 5.0, 25.0, 4.0, [1.0, 0.0], "rear_end", True),  # full throttle into a slow car ahead
        (-8.0, 25.0, 0.0, 4.0, [-1.0, 0.0], "from_behind", False),  # stopped, a fast car 3 m behind
        (0.0, 25.0, 25.0, 8.0, [0.0, -1.0], "side", True),  # steering right into the car beside
        (0.0, 25.0, 25.0, 0.0, [0.0, 1.0], "side", True),  # ... and left
    ],
    ids=["rear_end", "from_behind", "side_right", "side_left"],
)  # fmt: skip
def test_the_evs_first_contact_in_highway_envs_traffic_is_classified(
    offset: float, tv_speed: float, ev_speed: float, tv_y: float, action: list[float], kind: str, at_fault: bool
) -> None:  # fmt: skip
    """The adapter classifies the EV's first contact at highway-env's sub-steps as our env
    does; that there was one, and with which car, is highway-env's own crash flag."""
    env, base = _staged(offset, tv_speed, ev_speed, tv_y)
    for _ in range(20):
        *_, terminated, _, info = env.step(np.array(action))  # type: ignore[attr-defined]
        if terminated:
            break
    assert info["crashed"] and base.ego.crashed and base.tvs[0].crashed
    contact = info["contact"]
    assert (contact["tv"], contact["kind"], contact["at_fault"]) == (0, kind, at_fault)
    assert info["min_distance"] == 0.0


@pytest.mark.parametrize("stock_id", ["highway-fast-v0", "highway-v0"])
def test_a_braked_ev_stops_and_does_not_roll_backwards(stock_id: str) -> None:
    """highway-env's speed clip alone lets a car braked at a standstill reverse (to -1.2 m/s
    at highway-fast-v0's 5 Hz); the EV's speed bounds are [0, 40] m/s."""
    env = make_env(f"{stock_id}:lanes_count=3:vehicles_count=1")
    base = unwrap(env)
    env.reset(seed=0)
    base.ego.speed = 2.0
    x = [float(base.ego.position[0])]
    for _ in range(10):
        env.step(np.array([-1.0, 0.0]))  # full braking: 8 m/s^2
        x.append(float(base.ego.position[0]))
        assert float(base.ego.speed) >= 0.0
    assert float(base.ego.speed) == 0.0 and np.all(np.diff(x) >= 0.0)
    sub_step = 1.0 / base.config.simulation_frequency  # highway-env's explicit Euler: one sub-step's travel off
    assert x[-1] - x[0] == pytest.approx(2.0**2 / (2 * 8.0), abs=2.0 * sub_step)  # v^2 / 2a


def _impact_staged() -> tuple[object, StockHighwayEnv]:
    """highway-v0: the EV at 28.9 m/s, turned 0.05 rad, 0.3 m behind a 19.7 m/s car a
    sub-step from now (the pose of a crash of the declared stock run, seed 20000)."""
    env, base = _staged(0.0, 19.68, 28.9, 4.0, "highway-v0")
    ego, tv = base.ego, base.tvs[0]
    x, sub_step = float(ego.position[0]), 1.0 / base.config.simulation_frequency
    ego.position, ego.heading = np.array([x - 28.9 * sub_step, 4.0]), -0.05
    tv.position = np.array([x + 5.3 - 19.68 * sub_step, 4.0])
    return env, base


def test_a_crash_highway_env_flags_by_its_push_apart_is_classified(monkeypatch: pytest.MonkeyPatch) -> None:
    """highway-env flags a crash when two rectangles would meet within a sub-step at constant
    velocity: it pushes the two apart and sets the flag a sub-step later, so the bodies may
    not overlap when the flag is set. The adapter then takes the car from highway-env's own
    test on the sub-step before (36 of the 162 collisions of the declared stock run on seeds
    20000-20019 had no class before)."""
    from gridmpc_env import stock

    with monkeypatch.context() as patch:  # the premise: without it, no car is found
        patch.setattr(stock, "impact", lambda *_: None)
        env, base = _impact_staged()
        *_, terminated, _, info = env.step(np.array([0.0, 0.0]))  # type: ignore[attr-defined]
        assert terminated and base.ego.crashed and info["contact"] is None
    env, base = _impact_staged()
    *_, terminated, _, info = env.step(np.array([0.0, 0.0]))  # type: ignore[attr-defined]
    assert terminated and info["crashed"] and base.ego.crashed
    contact = info["contact"]
    assert (contact["tv"], contact["kind"], contact["at_fault"]) == (0, "rear_end", True)
