"""agents: the grid-based SMPC + FMPC planner and its baselines (DESIGN.md section 5).

``make_agent(name, env, config=None)`` builds any of them; every agent speaks
stable-baselines3's PolicyPredictor: ``predict(obs, state, episode_start, deterministic)``
and ``reset()``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym

from agents.settings import PlannerSettings, load_agent_config

AGENT_NAMES = ("smpc", "smpc_fmpc", "idm")
"""The planner alone, the planner guarded by the FMPC, and highway-env's IDM / MOBIL."""


def make_agent(name: str, env: gym.Env, config: str | Path | Mapping[str, Any] | PlannerSettings | None = None):
    """An agent by name for ``env`` (a gridmpc-highway-v0 env, possibly wrapped).

    Args:
        name: ``smpc`` (SMPC only), ``smpc_fmpc`` (SMPC guarded by the FMPC) or ``idm``.
        env: the env the agent will drive (it reads the road, the EV and TV models).
        config: planner settings: a name in ``configs/agents``, a YAML path, a dict of
            overrides or a :class:`PlannerSettings`; None uses ``configs/agents/<name>.yaml``.
    """
    from agents.planner import GridMPCAgent
    from gridmpc_env.env import unwrap

    if name not in AGENT_NAMES:
        raise ValueError(f"unknown agent '{name}' (available: {', '.join(AGENT_NAMES)})")
    if name == "idm":
        from agents.baselines import IDMAgent

        return IDMAgent(unwrap(env))
    if isinstance(config, PlannerSettings):
        settings = config
    elif isinstance(config, Mapping):
        settings = load_agent_config(name, config)
    else:
        settings = load_agent_config(name if config is None else config)
    return GridMPCAgent(unwrap(env), settings, mode=name)  # type: ignore[arg-type]


__all__ = ["AGENT_NAMES", "PlannerSettings", "load_agent_config", "make_agent"]
