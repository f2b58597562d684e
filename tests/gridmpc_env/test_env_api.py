"""The Gymnasium / SB3 contract of gridmpc-highway-v0: checkers, spaces, determinism, info."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import gridmpc_env
from gridmpc_env.demo import LaneKeepingDriver
from gridmpc_env.env import unwrap

PRESETS = gridmpc_env.available_scenarios()

# Warnings the checkers may raise that are expected for this env, with the reason.
ALLOWED_WARNINGS = (
    # SB3: the 2-D Boxes 'tvs' (slots x features) and 'occupancy' (grid) are neither
    # images nor vectors. The Dict observation is the planner's, in physical units;
    # RL policies train through gridmpc_env.wrappers.RLObservation (checked flat below).
    "Your observation tvs has an unconventional shape",
    "Your observation occupancy has an unconventional shape",
)


def _check_warnings(caught: list[warnings.WarningMessage]) -> None:
    unexpected = [str(w.message) for w in caught if not any(a in str(w.message) for a in ALLOWED_WARNINGS)]
    assert not unexpected, unexpected


def test_presets_are_shipped() -> None:
    assert {"thesis_linear_lk", "thesis_bicycle_lc", "thesis_curved_two_tv", "random_two_lane"} <= set(PRESETS)


@pytest.mark.parametrize("scenario", PRESETS)
def test_gymnasium_check_env(scenario: str) -> None:
    env = gym.make("gridmpc-highway-v0", scenario=scenario)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped, skip_render_check=True)
    _check_warnings(caught)


@pytest.mark.parametrize("scenario", PRESETS)
def test_sb3_check_env(scenario: str) -> None:
    env = gym.make("gridmpc-highway-v0", scenario=scenario)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env.unwrapped, warn=True)
    _check_warnings(caught)


def _rollout(env: gym.Env, seed: int, steps: int = 100) -> list[dict[str, np.ndarray]]:
    driver = LaneKeepingDriver(env)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(1234)  # the same action perturbations for both rollouts
    trace = [obs]
    for _ in range(steps):
        action = np.clip(driver(obs) + rng.normal(0.0, 0.05, size=2), -1, 1)
        obs, _, terminated, truncated, _ = env.step(action)
        trace.append(obs)
        if terminated or truncated:
            break
    return trace


@pytest.mark.parametrize("scenario", ["random_two_lane", "thesis_curved_two_tv"])
def test_same_seed_same_observations(make_env, scenario: str) -> None:
    first = _rollout(make_env(scenario), seed=7)
    second = _rollout(make_env(scenario), seed=7)
    assert len(first) == len(second) == 101
    for a, b in zip(first, second, strict=True):
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])


def test_different_seeds_differ_on_random_scenario(make_env) -> None:
    env = make_env("random_two_lane")
    tvs = [env.reset(seed=seed)[0]["tvs"] for seed in range(5)]
    assert any(not np.array_equal(tvs[0], other) for other in tvs[1:])
    # the TVs are drawn afresh on every reset, not only at construction
    assert len({len(unwrap(env).tvs) for _ in range(20) if env.reset()}) > 1


def test_noise_makes_the_tvs_differ_between_seeds(make_env) -> None:
    a = _rollout(make_env("thesis_linear_lk"), seed=1, steps=30)[-1]["tvs"]
    b = _rollout(make_env("thesis_linear_lk"), seed=2, steps=30)[-1]["tvs"]
    assert not np.array_equal(a, b)


def test_observation_layout_and_info(make_env) -> None:
    env = make_env("thesis_curved_two_tv")
    obs, info = env.reset(seed=0)
    assert obs["ego"].tolist()[:3] == pytest.approx([10.0, 1.75, 26.0])
    tvs = obs["tvs"]
    assert tvs[0].tolist() == pytest.approx([1, 40.0, 27.0, 1.75, 0.0, 5.0, 2.0, 0.8, 0.2, 5.25])
    assert tvs[1].tolist() == pytest.approx([1, 90.0, 27.0, 5.25, 0.0, 5.0, 2.0, 0.8, 0.2, 1.75])
    assert not tvs[2:].any()
    grid = info["grid"]
    assert grid["shape"] == obs["occupancy"].shape
    assert grid["s0"] <= 10.0 - 50.0 < grid["s0"] + grid["cell_s"]
    assert {"crashed", "offroad", "speed", "tv_states", "ego_state"} <= set(info)
    np.testing.assert_allclose(info["tv_states"][:, [0, 2]], tvs[:2][:, [1, 3]])


def test_terminates_on_offroad_and_truncates_at_duration(make_env) -> None:
    env = make_env("thesis_linear_lk", tvs=[])
    env.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:  # hold speed (a = 0) in lane: the episode ends by time
        _, _, terminated, truncated, info = env.step(unwrap(env).actions.to_normalized(np.zeros(2)))
        assert not terminated
        steps += 1
    assert steps == 150 and info["time"] == pytest.approx(30.0)
    env.reset(seed=0)
    terminated = False
    while not terminated:  # steer right at full lateral acceleration: off the road
        _, reward, terminated, truncated, info = env.step(np.array([0.67, -1.0]))
        assert not truncated
    assert info["offroad"] and not info["crashed"] and reward < 0


def test_collision_terminates_with_penalty(make_env) -> None:
    env = make_env("thesis_linear_lk")
    env.reset(seed=0)
    terminated = False
    while not terminated:  # full throttle into the TV ahead
        _, reward, terminated, _, info = env.step(np.array([1.0, 0.0]))
    assert info["crashed"] and reward < -5


def test_import_is_silent_and_registration_idempotent() -> None:
    out = subprocess.run(
        [
            sys.executable,
            "-c",
            "import gridmpc_env, os; gridmpc_env.register_envs(); print(os.environ.get('SDL_VIDEODRIVER'))",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.strip() == "None" and out.stderr == ""
    assert gridmpc_env.ENV_ID in gym.registry
