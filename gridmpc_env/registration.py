"""Gymnasium registration of the env ids (idempotent, silent)."""

from __future__ import annotations

import gymnasium as gym

ENV_ID = "gridmpc-highway-v0"


def register_envs() -> None:
    """Register ``gridmpc-highway-v0`` unless it is registered already."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="gridmpc_env.env:GridMPCHighwayEnv")
