"""gridmpc_env: the highway env of the grid-based SMPC + FMPC planner (thesis ch. 2-4).

Importing the package registers ``gridmpc-highway-v0`` with Gymnasium.
"""

from gridmpc_env._validation import ConfigError
from gridmpc_env.actions import ActionMapper
from gridmpc_env.config import EnvConfig
from gridmpc_env.observation import EGO_FEATURES, TV_FEATURES
from gridmpc_env.registration import ENV_ID, STOCK_ENV_ID, check_scenario, make_env, register_envs
from gridmpc_env.scenarios import available_scenarios, load_scenario

register_envs()

__all__ = [
    "EGO_FEATURES",
    "ENV_ID",
    "STOCK_ENV_ID",
    "TV_FEATURES",
    "ActionMapper",
    "ConfigError",
    "EnvConfig",
    "available_scenarios",
    "check_scenario",
    "load_scenario",
    "make_env",
    "register_envs",
]
