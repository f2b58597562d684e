"""agents: the grid-based SMPC + FMPC planner and its baselines (docs/architecture.md, Planner).

``make_agent(name, env, config=None)`` builds any of them; every agent speaks
stable-baselines3's PolicyPredictor: ``predict(obs, state, episode_start, deterministic)``
and ``reset()``.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import gymnasium as gym

from agents.settings import PlannerSettings, load_agent_config, parse_overrides
from gridmpc_env._validation import deep_merge

BASELINES = ("ppo", "sac")
"""The committed learned baselines: ``models/<algo>_<ev model>.onnx``, run with onnxruntime."""
AGENT_NAMES = ("smpc", "smpc_fmpc", "idm", *BASELINES)
"""The planner alone, the planner guarded by the FMPC, highway-env's IDM / MOBIL, and the
committed PPO / SAC baselines (:data:`BASELINES`).
Any trained model is ``sb3:<path.zip>`` (with the ``rl`` extra), your own agent
``py:<module>:<factory>``."""
SB3_PREFIX = "sb3:"
PY_PREFIX = "py:"
"""``py:<module or file.py>:<factory>``: your own agent, ``factory(env)`` returning an object
with ``predict`` and ``reset`` (:func:`python_factory`)."""


SHIELD_PREFIX = "shield:"

PLANNED = ("smpc", "smpc_fmpc")
"""The agents whose planner settings a name's ``:key=value`` options set (and ``shield:``)."""


def split_settings(name: str) -> tuple[str, dict[str, Any]]:
    """``(agent, settings)`` of an agent name with planner settings after it, as a family
    takes options: ``shield:sac:shield_search=2`` is ``shield:sac`` with its guard's
    ``shield_search`` at 2 (each value read as YAML); a name without ``=`` has none."""
    parts = name.split(":")
    k = len(parts)
    while k > 1 and "=" in parts[k - 1]:
        k -= 1
    return ":".join(parts[:k]), parse_overrides(parts[k:], f"agent '{name}':")


def split_python(name: str) -> tuple[str, str]:
    """``(module or file.py, factory)`` of a ``py:`` agent name."""
    target, _, attr = name[len(PY_PREFIX) :].rpartition(":")
    return target, attr


def python_factory(name: str) -> Callable[[gym.Env], Any]:
    """The factory of ``py:<module>:<factory>`` or ``py:<path/file.py>:<factory>``,
    imported; a ValueError names the part that is missing (a module is looked up on the
    Python path, a file relative to the working folder)."""
    target, attr = split_python(name)
    if not target or not attr:
        raise ValueError(f"agent '{name}': give py:<module or file.py>:<factory>, e.g. py:my_agents.py:make_agent")
    if target.endswith(".py"):
        path = Path(target).expanduser().resolve()
        if not path.is_file():
            raise ValueError(f"agent '{name}': no file '{target}'")
        key = f"gridmpc_user_agent_{path.stem}_{hashlib.sha256(str(path).encode()).hexdigest()[:12]}"
        module = sys.modules.get(key)  # loaded once a process, as an imported module is
        if module is None:
            spec = importlib.util.spec_from_file_location(key, path)
            assert spec is not None and spec.loader is not None
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
            sys.modules[key] = module
    else:
        try:
            module = importlib.import_module(target)
        except ModuleNotFoundError as err:
            raise ValueError(f"agent '{name}': no module '{target}' on the Python path ({err})") from None
    factory = getattr(module, attr, None)
    if not callable(factory):
        raise ValueError(f"agent '{name}': '{target}' has no callable '{attr}'")
    return factory


def python_source(name: str) -> Path | None:
    """The file a ``py:`` agent's factory comes from (what a run records), None if it has none."""
    target = split_python(name)[0]
    if target.endswith(".py"):
        return Path(target).expanduser().resolve()
    spec = importlib.util.find_spec(target)
    return Path(spec.origin) if spec is not None and spec.origin else None


def check_agent_name(name: str) -> None:
    """ValueError naming ``name`` unless it is an agent name, ``sb3:<path>`` or
    ``shield:<agent>``, with planner settings (``:key=value``) only where a planner runs."""
    base, settings = split_settings(name)
    if settings:
        if not (base.startswith(SHIELD_PREFIX) or base in PLANNED):
            raise ValueError(f"agent '{name}': only smpc, smpc_fmpc and shield:<agent> take planner settings "
                             "(:key=value)")  # fmt: skip
        try:
            load_agent_config("smpc_fmpc" if base.startswith(SHIELD_PREFIX) else base, settings)
        except (TypeError, ValueError) as err:
            raise ValueError(f"agent '{name}': {err}") from None
        name = base
    if name.startswith(SHIELD_PREFIX):
        inner = name[len(SHIELD_PREFIX) :]
        if not inner or inner.startswith(SHIELD_PREFIX) or inner in ("smpc_fmpc",):
            raise ValueError(f"agent '{name}': shield:<agent> takes an agent without a shield of its own "
                             "(e.g. shield:ppo, shield:idm, shield:sb3:<model.zip>)")  # fmt: skip
        check_agent_name(inner)
        return
    if name.startswith(SB3_PREFIX):
        if not name[len(SB3_PREFIX) :]:
            raise ValueError("agent 'sb3:' needs a model path, e.g. sb3:models/ppo_point_mass.zip")
        return
    if name.startswith(PY_PREFIX):
        python_factory(name)
        return
    if name not in AGENT_NAMES:
        raise ValueError(f"unknown agent '{name}' (available: {', '.join(AGENT_NAMES)}, sb3:<model.zip> or "
                         "py:<module>:<factory>)")  # fmt: skip


def make_agent(name: str, env: gym.Env, config: str | Path | Mapping[str, Any] | PlannerSettings | None = None):
    """An agent by name for ``env`` (a gridmpc-highway-v0 env, possibly wrapped).

    Args:
        name: ``smpc`` (SMPC only), ``smpc_fmpc`` (SMPC guarded by the FMPC), ``idm``,
            ``ppo`` / ``sac`` (the committed baselines for the env's EV model),
            ``sb3:<model.zip>`` (a model trained for another env interface is refused),
            ``py:<module or file.py>:<factory>`` (your own: ``factory(env)``) or
            ``shield:<agent>`` (any of those but smpc_fmpc, guarded by the FMPC); ``smpc``,
            ``smpc_fmpc`` and ``shield:<agent>`` take planner settings after the name
            (``shield:sac:shield_search=2``), as ``config`` does.
        env: the env the agent will drive (it reads the road, the EV and TV models).
        config: planner settings (for ``shield:<agent>``, its guard's, SMPC + FMPC's): a name
            in ``configs/agents``, a YAML path, a dict of overrides or a
            :class:`PlannerSettings`; None uses ``configs/agents/<name>.yaml``.
    """
    from agents.planner import GridMPCAgent
    from gridmpc_env.env import unwrap

    check_agent_name(name)
    base, settings = split_settings(name)
    if settings:  # ``name:key=value``: overrides of the planner's (the guard's) settings
        if config is not None:
            raise ValueError(f"agent '{name}': planner settings both in the name and as config")
        return make_agent(base, env, settings)
    if name.startswith(SHIELD_PREFIX):
        from agents.shield import ShieldAgent

        inner = name[len(SHIELD_PREFIX) :]
        # ``config`` is the guard's: SMPC + FMPC's settings (the inner agent keeps its own).
        guard = None if config is None else _planner_settings("smpc_fmpc", env, config)
        return ShieldAgent(make_agent(inner, env), env, guard, name=name)
    if name.startswith(SB3_PREFIX):
        from agents.rl import SB3Agent

        return SB3Agent(name[len(SB3_PREFIX) :], env)
    if name.startswith(PY_PREFIX):
        agent = python_factory(name)(env)
        if not (callable(getattr(agent, "predict", None)) and callable(getattr(agent, "reset", None))):
            raise ValueError(f"agent '{name}': its factory returned an '{type(agent).__name__}', which lacks "
                             "predict(obs, ...) -> (action, state) or reset()")  # fmt: skip
        return agent
    if name in BASELINES:  # the committed baselines run through onnxruntime: no torch needed
        from agents.onnx_policy import OnnxAgent
        from agents.rl import baseline_path

        return OnnxAgent(baseline_path(name, env), env)
    if name == "idm":
        from agents.baselines import IDMAgent

        return IDMAgent(unwrap(env))
    return GridMPCAgent(unwrap(env), _planner_settings(name, env, config), mode=name)  # type: ignore[arg-type]


def _planner_settings(name: str, env: gym.Env, config: Any) -> PlannerSettings:
    """The planner settings of agent ``name`` for ``env`` with the caller's ``config``."""
    from gridmpc_env.env import unwrap

    # What the env says about its traffic (the stock adapter's `planner:`) sits between the
    # agent's YAML and the caller's overrides; explicit PlannerSettings are taken as they are.
    traffic = unwrap(env).planner_overrides
    if isinstance(config, PlannerSettings):
        return config
    if isinstance(config, Mapping):
        return load_agent_config(name, deep_merge(traffic, dict(config)))
    return load_agent_config(name if config is None else config, traffic)


__all__ = [
    "AGENT_NAMES",
    "BASELINES",
    "PY_PREFIX",
    "SB3_PREFIX",
    "SHIELD_PREFIX",
    "PlannerSettings",
    "check_agent_name",
    "load_agent_config",
    "make_agent",
    "python_factory",
    "python_source",
    "split_python",
    "split_settings",
]
