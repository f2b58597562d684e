"""Gymnasium registration of the env ids (idempotent, silent), and one factory for both."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym

ENV_ID = "gridmpc-highway-v0"
STOCK_ENV_ID = "gridmpc-stock-highway-v0"
"""highway-env's stock straight-road envs behind our interface (``gridmpc_env.stock``)."""


def register_envs() -> None:
    """Register ``gridmpc-highway-v0`` and ``gridmpc-stock-highway-v0`` unless they are already."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="gridmpc_env.env:GridMPCHighwayEnv")
    if STOCK_ENV_ID not in gym.registry:
        gym.register(id=STOCK_ENV_ID, entry_point="gridmpc_env.stock:StockHighwayEnv")


def check_scenario(scenario: str) -> None:
    """Raise a ConfigError naming what is wrong if ``scenario`` is neither a preset name, a
    valid scenario YAML, nor a valid stock id (what :func:`make_env` accepts)."""
    from pathlib import Path

    from gridmpc_env._validation import ConfigError
    from gridmpc_env.scenarios import available_scenarios, load_scenario
    from gridmpc_env.stock import STOCK_IDS, is_stock, parse_stock

    if is_stock(scenario):
        parse_stock(scenario)
        return
    if scenario not in available_scenarios() and not Path(scenario).is_file():
        raise ConfigError(
            f"unknown scenario '{scenario}' (available: {', '.join(available_scenarios())}, or a stock "
            f"highway-env id: {', '.join(STOCK_IDS)})"
        )
    load_scenario(scenario)  # validates a YAML path's content


def make_env(scenario: str, config: Mapping[str, Any] | None = None, render_mode: str | None = None) -> gym.Env:
    """The env of a scenario name: one of ours (preset name or YAML path, ``config`` = env
    overrides), or a stock highway-env id such as ``highway-v0:lanes_count=3``
    (``config`` = adapter overrides, see ``configs/stock/highway.yaml``)."""
    from gridmpc_env.stock import is_stock

    if is_stock(scenario):
        return gym.make(STOCK_ENV_ID, scenario=scenario, settings=config or {}, render_mode=render_mode)
    return gym.make(ENV_ID, scenario=scenario, config=config or {}, render_mode=render_mode)
