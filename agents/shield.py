"""``shield:<agent>``: any agent guarded by the failsafe MPC.

The agent proposes an action; it is applied only when the FMPC certifies a failsafe from
the state it leads to, the certificate SMPC + FMPC gives its own SMPC (thesis Fig. 3.16,
:meth:`agents.planner.GridMPCAgent.shield`); otherwise the failsafe is applied. The same
logic as a Gymnasium wrapper (:class:`ShieldWrapper`) puts the shield in a training loop.
``last_step_info`` (and the wrapper's ``info["shield"]``) say whether the step was an
intervention; the runner counts them (``intervention_rate``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from agents.settings import PlannerSettings


def _guard(env: gym.Env, settings: PlannerSettings | None) -> Any:
    from agents import load_agent_config
    from agents.planner import GridMPCAgent
    from gridmpc_env.env import unwrap

    base = unwrap(env)
    if settings is None:
        settings = load_agent_config("smpc_fmpc", base.planner_overrides)
    return GridMPCAgent(base, settings, mode="smpc_fmpc")


def shielded(guard: Any, observation: dict[str, np.ndarray], action: np.ndarray) -> np.ndarray:
    """The normalized action to apply for ``action`` proposed on ``observation``."""
    actions = guard.env.actions
    u = guard.shield(observation, actions.to_physical(np.asarray(action, dtype=float)))
    return actions.to_normalized(u).astype(np.float32)


class ShieldAgent:
    """``inner`` behind the FMPC's certificate; speaks the same ``predict`` / ``reset``."""

    def __init__(self, inner: Any, env: gym.Env, settings: PlannerSettings | None = None, name: str = "") -> None:
        self.inner = inner
        self.guard = _guard(env, settings)
        self.name = name
        self.last_step_info: dict[str, Any] = {}

    def reset(self, seed: int | None = None) -> None:
        if hasattr(self.inner, "reset"):
            self.inner.reset()
        self.guard.reset(seed)

    def predict(self, observation: dict[str, np.ndarray], state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:  # fmt: skip
        if episode_start is not None and bool(np.asarray(episode_start).ravel()[0]):
            self.reset()
        action, state = self.inner.predict(observation, state, episode_start, deterministic)
        applied = shielded(self.guard, observation, action)
        self.last_step_info = self.guard.last_step_info
        return applied, state


class ShieldWrapper(gym.Wrapper):
    """The shield around an env, for training a policy with it in the loop: the action
    the policy takes is replaced by the failsafe's where the FMPC cannot certify it;
    ``info["shield"]`` says whether it was (``intervened``) and what was applied."""

    def __init__(self, env: gym.Env, settings: PlannerSettings | None = None) -> None:
        super().__init__(env)
        self.settings = settings
        self.guard = _guard(env, settings)
        self._obs: dict[str, np.ndarray] | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        from gridmpc_env.env import unwrap

        obs, info = self.env.reset(seed=seed, options=options)
        if unwrap(self.env) is not self.guard.env:  # a FamilyMixture built this episode's env anew
            self.guard = _guard(self.env, self.settings)
        self.guard.reset(seed if seed is not None else info.get("mixture", {}).get("seed"))
        self._obs = obs
        return obs, info

    def step(self, action):
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        applied = shielded(self.guard, self._obs, action)
        shield = {k: self.guard.last_step_info[k] for k in ("applied", "intervened", "invariant_holds")}
        obs, reward, terminated, truncated, info = self.env.step(applied)
        self._obs = obs
        return obs, reward, terminated, truncated, {**info, "shield": shield}
