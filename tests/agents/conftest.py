"""Fixtures of the agent tests."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import pytest

from agents import make_agent


@pytest.fixture
def planner_under_way() -> Iterator[tuple[gym.Env, Any, dict]]:
    """(env, SMPC + FMPC agent, observation) after 5 steps of ``thesis_linear_lk``, seed 0:
    the agent has a stored failsafe, and the last step applied the SMPC."""
    env = gym.make("gridmpc-highway-v0", scenario="thesis_linear_lk")
    agent = make_agent("smpc_fmpc", env)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        action, _ = agent.predict(obs)
        obs, *_ = env.step(action)
    yield env, agent, obs
    env.close()
