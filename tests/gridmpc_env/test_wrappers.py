"""The RL observation wrapper: valid for SB3, normalized, and trainable."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from gridmpc_env.wrappers import RLObservation


@pytest.mark.parametrize("pool", [None, (20, 4)])
def test_flat_wrapper_passes_sb3_check_env_without_warnings(pool) -> None:
    env = RLObservation(gym.make("gridmpc-highway-v0", scenario="random_two_lane"), occupancy_pool=pool)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env, warn=True)
    obs, _ = env.reset(seed=0)
    assert obs.shape == env.observation_space.shape and env.observation_space.contains(obs)


def test_dict_wrapper_passes_sb3_check_env() -> None:
    env = RLObservation(gym.make("gridmpc-highway-v0"), occupancy_pool=(20, 4), as_dict=True)
    # The only warning: SB3 would flatten the 2-D pooled grid (its CombinedExtractor does).
    with pytest.warns(UserWarning, match="occupancy has an unconventional shape"):
        sb3_check_env(env, warn=True)
    obs, _ = env.reset(seed=0)
    assert obs["occupancy"].shape == (16, 7)  # 301 x 28 cells pooled by 20 x 4
    assert obs["vehicles"].shape == (6 + 6 * 8,)


def test_features_are_relative_and_order_one(make_env) -> None:
    env = RLObservation(make_env("thesis_curved_two_tv"))
    obs, _ = env.reset(seed=0)
    ego, tv0, tv1 = obs[:6], obs[6:12], obs[12:18]
    assert ego[0] == pytest.approx(26 / 30 - 1) and ego[2] == pytest.approx(-0.5)
    assert ego[4:].tolist() == [0.0, 0.0]  # s = 10 m and 70 m: still straight
    assert tv0.tolist() == pytest.approx([1.0, 0.3, 0.1, 0.0, 0.0, 0.2])
    assert tv1.tolist() == pytest.approx([1.0, 0.8, 0.1, 1.0, 0.0, 0.2])
    assert np.all(obs[18:] == 0)


def test_curvature_features_preview_the_curve(make_env) -> None:
    env = RLObservation(make_env("thesis_curved_two_tv"))  # K = 0.002 1/m from s = 200 m
    env.reset(seed=0)
    base = env.unwrapped
    base.ego.state[0] = 150.0  # the preview (60 m ahead) is in the curve, the EV not yet
    features = env.observation(base._observe())
    assert features[4:6].tolist() == pytest.approx([0.0, 0.5])


def test_pooling_keeps_the_maximum() -> None:
    env = RLObservation(gym.make("gridmpc-highway-v0"), occupancy_pool=(20, 4))
    grid = np.zeros((301, 28), dtype=np.float32)
    grid[45, 5] = 0.7
    grid[300, 27] = 1.0
    pooled = env.pooled_occupancy(grid)
    assert pooled[2, 1] == pytest.approx(0.7) and pooled[15, 6] == 1.0 and pooled.sum() == pytest.approx(1.7)


def test_bad_pool_is_refused() -> None:
    with pytest.raises(ValueError, match="occupancy_pool"):
        RLObservation(gym.make("gridmpc-highway-v0"), occupancy_pool=(0, 4))
    with pytest.raises(ValueError, match="as_dict"):
        RLObservation(gym.make("gridmpc-highway-v0"), as_dict=True)


def test_sb3_trains_on_the_wrapped_env() -> None:
    env = RLObservation(gym.make("gridmpc-highway-v0"))
    PPO("MlpPolicy", env, n_steps=32, batch_size=16, n_epochs=1, seed=0, device="cpu").learn(64)
    SAC("MlpPolicy", env, learning_starts=16, batch_size=16, seed=0, device="cpu").learn(32)
    dict_env = RLObservation(gym.make("gridmpc-highway-v0"), occupancy_pool=(20, 4), as_dict=True)
    PPO("MultiInputPolicy", dict_env, n_steps=32, batch_size=16, n_epochs=1, seed=0, device="cpu").learn(64)
