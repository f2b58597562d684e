"""Run one episode of an agent and record what the figures and metrics need."""

from __future__ import annotations

import inspect
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agents import make_agent
from gridmpc_env.env import unwrap
from gridmpc_env.registration import make_env
from gridmpc_env.safety import Fallback, SafetyMonitor, Verdict


@dataclass
class EpisodeLog:
    """Per-step records of one episode (step k: the state the agent saw and what it did)."""

    scenario: str
    agent: str
    seed: int
    time: list[float] = field(default_factory=list)
    ego: list[np.ndarray] = field(default_factory=list)
    """obs['ego'] rows: s, d, v_s, v_d, speed, heading."""
    tvs: list[np.ndarray] = field(default_factory=list)
    """True TV states [s, v_s, d, v_d] per step, (n_tv, 4)."""
    inputs: list[np.ndarray] = field(default_factory=list)
    """Physical inputs applied."""
    steps: list[dict[str, Any]] = field(default_factory=list)
    """The agent's last_step_info per step (large arrays dropped unless keep_grids)."""
    crashed: bool = False
    offroad: bool = False
    ev_size: tuple[float, float] = (5.0, 2.0)
    tv_sizes: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    road: tuple[int, float] = (2, 3.5)
    input_names: tuple[str, str] = ("a_s", "a_d")
    reference_speed: float = 30.0
    """The EV's reference speed [m/s]."""
    dt: float = 0.2
    """Sampling time [s]."""
    monitor: list[Verdict] = field(default_factory=list)
    """The safety monitor's verdict on the fallback committed at each step (empty where
    the env has no monitor: highway-env's stock traffic)."""
    distances: list[tuple[float, float]] = field(default_factory=list)
    """(smallest body distance [m], smallest TTC [s]) over each step's sub-steps."""
    contact: dict[str, Any] | None = None
    """The first contact and its at-fault classification (``gridmpc_env.safety.Contact``)."""
    classified: bool = True
    """Whether the env classifies contacts (False: an env whose info has no ``contact``)."""
    redraws: dict[str, int] = field(default_factory=dict)
    """Draws redone at reset: invalid placements, starts without a safe fallback."""
    tv_bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    """The TV bounds the planner was given (``TVModelConfig``): ``accel`` and
    ``lateral_accel`` [m/s^2], ``lateral_speed`` [m/s]; empty where not recorded."""

    def array(self, name: str) -> np.ndarray:
        return np.array(getattr(self, name))

    @property
    def applied(self) -> list[str]:
        return [str(s.get("applied", "")) for s in self.steps]


_HEAVY = ("bog", "worst_case_grid")
TV_BOUNDS = ("accel", "lateral_accel", "lateral_speed")
"""The TV bounds a log keeps (:attr:`EpisodeLog.tv_bounds`): what recursive feasibility assumes."""


def run_episode(
    scenario: str, agent_name: str, seed: int = 0, agent_config: Any = None, env_config: dict | None = None,
    keep_grids: bool = False,
) -> EpisodeLog:  # fmt: skip
    """Drive ``scenario`` with ``agent_name`` to the end and log every step."""
    env = make_env(scenario, env_config)
    base = unwrap(env)
    agent = make_agent(agent_name, env, agent_config)
    obs, info = env.reset(seed=seed)
    if hasattr(agent, "reset"):
        # The planner's own draws (fault injection) are seeded per episode too.
        takes_seed = "seed" in inspect.signature(agent.reset).parameters
        agent.reset(seed=seed) if takes_seed else agent.reset()
    log = EpisodeLog(
        scenario, agent_name, seed, ev_size=(base.config.ego.length, base.config.ego.width),
        tv_sizes=np.array([[tv.LENGTH, tv.WIDTH] for tv in base.tvs]).reshape(-1, 2),
        road=(base.geometry.lanes, base.geometry.lane_width), input_names=base.actions.names,
        reference_speed=base.config.ego.reference_speed, dt=base.config.dt,
        tv_bounds={name: tuple(getattr(base.config.tv_model, name)) for name in TV_BOUNDS},
    )  # fmt: skip
    log.redraws = dict(info.get("redraws", {}))
    monitor = SafetyMonitor(base) if base.SAFETY_MONITOR else None
    brake = -float(base.config.ego.accel[0])
    done = False
    while not done:
        start = time.perf_counter()
        action, _ = agent.predict(obs)
        elapsed_ms = (time.perf_counter() - start) * 1e3
        step = dict(getattr(agent, "last_step_info", {}))
        step.setdefault("total_ms", elapsed_ms)  # agents without own timing (IDM, SB3): the predict call
        if not keep_grids:
            for key in _HEAVY:
                step.pop(key, None)
        physical = base.actions.to_physical(action)
        committed = step.pop("fallback", None)
        if monitor is not None:
            fallback = (
                Fallback(np.asarray(committed["inputs"], dtype=float), float(committed["brake"]))
                if committed is not None
                else Fallback.braking(physical, brake)  # no fallback of its own: full braking in its lane
            )
            log.monitor.append(monitor.check(fallback))
        log.time.append(info["time"])
        log.ego.append(obs["ego"].astype(float))
        log.tvs.append(info["tv_true_states"].copy())
        log.inputs.append(physical)
        log.steps.append(step)
        obs, _, terminated, truncated, info = env.step(action)
        log.distances.append((float(info.get("min_distance", np.inf)), float(info.get("min_ttc", np.inf))))
        done = terminated or truncated
    log.crashed, log.offroad = bool(info["crashed"]), bool(info["offroad"])
    log.contact, log.classified = info.get("contact"), "contact" in info
    env.close()
    return log
