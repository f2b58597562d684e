"""RL training's lean env (no occupancy channel, no body distances): the same episodes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gridmpc_env import make_env
from gridmpc_env._validation import deep_merge
from gridmpc_env.families import load_family, parse_family
from gridmpc_env.mixture import TRAINING_ENV, FamilyMixture
from gridmpc_env.wrappers import RLObservation


def _drive(config: dict, seed: int, actions: np.ndarray) -> dict:
    """An episode of the braking family's draw for ``seed`` under fixed actions."""
    family, options = load_family("family:braking"), parse_family("family:braking")
    overrides = family.sample(seed, "non_reactive", options.bounds)
    env = make_env(family.base, deep_merge(overrides, config))
    obs, _ = env.reset(seed=seed)
    out: dict = {"obs": [obs], "rewards": [], "ends": [], "infos": []}
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        out["obs"].append(obs)
        out["rewards"].append(reward)
        out["ends"].append((terminated, truncated))
        out["infos"].append(info)
        if terminated or truncated:
            break
    out["contact"] = env.unwrapped.contact
    out["tvs"] = info["tv_true_states"]
    return out


def test_the_lean_env_drives_the_same_episode_and_finds_the_same_contact() -> None:
    actions = np.tile(np.array([1.0, 0.0], np.float32), (150, 1))  # full throttle in the lane: it runs into a car
    full = _drive({}, 900700, actions)
    lean = _drive(TRAINING_ENV, 900700, actions)
    assert full["contact"] is not None, "the fixture must end in a contact"
    assert lean["contact"] == full["contact"]  # the same TV, time, kind and fault
    assert lean["rewards"] == full["rewards"] and lean["ends"] == full["ends"]
    assert np.array_equal(lean["tvs"], full["tvs"])
    for a, b in zip(full["obs"], lean["obs"], strict=True):
        assert np.array_equal(a["ego"], b["ego"]) and np.array_equal(a["tvs"], b["tvs"])
        assert "occupancy" in a and "occupancy" not in b
    assert all(math.isnan(i["min_distance"]) and math.isnan(i["min_ttc"]) for i in lean["infos"])
    assert all(math.isfinite(i["min_distance"]) for i in full["infos"])


def test_a_mixture_puts_the_training_overrides_on_every_draw() -> None:
    env = FamilyMixture(["family:safety", "family:dense:tv_bounds=thesis"], config=TRAINING_ENV)
    for seed in (1, 2, 3):
        obs, _ = env.reset(seed=seed)
        assert sorted(obs) == ["ego", "tvs"] and sorted(env.observation_space.spaces) == ["ego", "tvs"]
        assert not env.unwrapped.config.distance_metrics


def test_the_slots_observation_with_a_pooled_grid_needs_the_occupancy_channel() -> None:
    env = make_env("random_two_lane", {"observation": {"occupancy": False}})
    with pytest.raises(ValueError, match=r"observation\.occupancy"):
        RLObservation(env, occupancy_pool=(4, 2))
    assert RLObservation(env).observation_space.shape is not None  # without the grid it needs none
