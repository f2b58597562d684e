"""Shared fixtures: small helpers to build envs of the presets."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import pytest

import gridmpc_env

PRESETS = gridmpc_env.available_scenarios()


@pytest.fixture
def make_env() -> Callable[..., gym.Env]:
    """``make_env(scenario, render_mode=None, **overrides)`` -> a fresh env (closed after the test)."""
    made: list[gym.Env] = []

    def factory(scenario: str = "random_two_lane", render_mode: str | None = None, **overrides: Any) -> gym.Env:
        env = gym.make("gridmpc-highway-v0", scenario=scenario, config=overrides, render_mode=render_mode)
        made.append(env)
        return env

    yield factory
    for env in made:
        env.close()
