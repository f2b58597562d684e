"""``gridmpc-highway-v0``: an EV among LQR-driven TVs on a straight or curved highway.

The env class only orchestrates: the road geometry, the vehicles, the observation,
the reward and the renderer each live in their own module.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from highway_env import utils as hw_utils
from highway_env.road.road import Road

from gridmpc_env._validation import ConfigError, deep_merge
from gridmpc_env.actions import ActionMapper, validate_action
from gridmpc_env.config import EnvConfig, TVConfig
from gridmpc_env.grid import GridWindow
from gridmpc_env.observation import ObservationBuilder
from gridmpc_env.rendering import Renderer
from gridmpc_env.reward import reward_terms
from gridmpc_env.road import RoadGeometry
from gridmpc_env.safety import Contact, ContactTracker, Fallback, SafetyMonitor
from gridmpc_env.safety.contact import pose
from gridmpc_env.scenarios import load_scenario, sample_traffic
from gridmpc_env.tv_model import TVDynamics
from gridmpc_env.vehicles import EgoBicycle, EgoPointMass, RoadFrameVehicle, TargetVehicle

MAX_REDRAWS = 200
"""Draws tried at a reset before the scenario is reported as unplaceable."""


class GridMPCHighwayEnv(gym.Env[dict[str, np.ndarray], np.ndarray]):
    """Highway env of the thesis' scenarios (docs/architecture.md, Environment).

    Args:
        config: a full or partial config mapping (validated; unknown keys raise), or an
            :class:`EnvConfig`. Applied on top of ``scenario`` when both are given.
        scenario: optional preset name or YAML path (see ``load_scenario``).
        render_mode: ``None``, ``"rgb_array"`` (headless) or ``"human"``.

    Example:
        >>> import gymnasium as gym, gridmpc_env
        >>> env = gym.make("gridmpc-highway-v0", scenario="thesis_linear_lk")
        >>> obs, info = env.reset(seed=0)
        >>> sorted(obs)
        ['ego', 'occupancy', 'tvs']
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 5}  # noqa: RUF012 (gymnasium API)
    SAFETY_MONITOR = True
    """Whether ``gridmpc_env.safety.SafetyMonitor`` can judge this env (its TVs follow our model)."""

    def __init__(
        self,
        config: Mapping[str, Any] | EnvConfig | None = None,
        scenario: str | None = None,
        render_mode: str | None = None,
    ) -> None:
        super().__init__()
        self.scenario = self._resolve_config(config, scenario)
        """The config as given: ranges and choices undrawn (:mod:`gridmpc_env.draws`)."""
        self.config = self.scenario
        """This episode's concrete config (drawn at every reset); the scenario's before."""
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": self.config.policy_frequency}
        self.geometry = RoadGeometry(self.config.road)
        self.tv_dynamics = TVDynamics.from_config(self.config.tv_model, self.config.dt)
        """The modelled TV dynamics: what the planner and the observation's bounds assume."""
        actual = self.config.tv_behaviour.actual_tv_model(self.config.tv_model)
        self.actual_tv_dynamics = TVDynamics.from_config(actual, self.config.dt)
        """What the simulated TVs follow: the modelled dynamics unless the stress key scales them."""
        self.planner_overrides: dict[str, Any] = {}
        """Planner settings this env's traffic calls for (``agents.make_agent`` puts them
        between the agent's YAML and the caller's overrides); ours need none."""
        self.actions = ActionMapper(self.config.ego)
        self.observer = ObservationBuilder(self.config, self.geometry)
        self.action_space = ActionMapper.space()
        self.observation_space = self.observer.space()  # type: ignore[assignment]
        self.renderer = Renderer(self.config.render, render_mode or "rgb_array", self.config.simulation_frequency)
        self.road = Road(network=self.geometry.build_network(), np_random=None, record_history=False)
        self.road.neighbour_vehicles_connected_lanes = True  # see vehicles across the straight / arc boundary
        self.ego: RoadFrameVehicle
        self.tvs: list[TargetVehicle] = []
        self.time = 0.0
        self.window: GridWindow
        self._measured = np.zeros((0, 4))
        self._crashed = False
        self._offroad = False
        self.contacts = ContactTracker(self.geometry.lane_width, self.config.distance_metrics)
        self.contact: Contact | None = None
        """The episode's first contact with its at-fault classification (None: none)."""
        self.redraws = {"placement": 0, "start": 0}
        """This episode's redraws at reset: invalid placements, and starts the monitor
        finds without a safe fallback (``start_check``)."""

    @staticmethod
    def _resolve_config(config: Mapping[str, Any] | EnvConfig | None, scenario: str | None) -> EnvConfig:
        if isinstance(config, EnvConfig):
            return config if scenario is None else EnvConfig.from_dict(load_scenario(scenario, config.to_dict()))
        if scenario is not None:
            return EnvConfig.from_dict(load_scenario(scenario, config or {}))
        return EnvConfig.from_dict(deep_merge({}, config or {}))

    # --- gym API -----------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        super().reset(seed=seed)
        self.time = 0.0
        self._crashed = self._offroad = False
        self.contacts = ContactTracker(self.geometry.lane_width, self.config.distance_metrics)
        self.contact = None
        self._start_episode()
        obs = self._observe()
        info = self._info()
        info["redraws"] = dict(self.redraws)
        return obs, info

    def _start_episode(self) -> None:
        """Draw this episode's config and place its vehicles; redraw (and count) a draw that
        is invalid (a TV off the road or on another one) or, with ``start_check``, one
        whose start already has no safe fallback."""
        self.redraws = {"placement": 0, "start": 0}
        error: Exception | None = None
        for _ in range(MAX_REDRAWS):
            try:
                self.config = self.scenario.episode(self.np_random)
            except ConfigError as err:
                self.redraws["placement"] += 1
                error = err
                continue
            self._place_vehicles(self.config)
            if self.config.start_check and not self.start_is_safe():
                self.redraws["start"] += 1
                error = RuntimeError("every draw started without a safe fallback (start_check)")
                continue
            return
        raise ConfigError(f"no valid episode in {MAX_REDRAWS} draws; the last: {error}")

    def _place_vehicles(self, cfg: EnvConfig) -> None:
        ego_cls = EgoPointMass if cfg.ego.model == "point_mass" else EgoBicycle
        self.ego = ego_cls(self.road, self.geometry, cfg.ego)
        tv_configs = cfg.tvs
        if cfg.traffic is not None:
            tv_configs += sample_traffic(cfg.traffic, cfg, self.geometry, self.np_random, cfg.tvs)
        self.tvs = [self._make_tv(i, tv) for i, tv in enumerate(tv_configs)]
        self.road.vehicles = [self.ego, *self.tvs]

    def start_is_safe(self) -> bool:
        """Whether full braking in the lane from now keeps the EV clear of every collision
        it would be blamed for (the safety monitor)."""
        brake = -float(self.config.ego.accel[0])
        return SafetyMonitor(self).check(Fallback.braking(None, brake)).safe

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        if not hasattr(self, "ego"):
            raise RuntimeError("call reset() before step()")
        normalized = validate_action(action)
        self.ego.act(self.actions.to_physical(normalized))
        for tv in self.tvs:
            tv.decide(self.time, self.np_random, self.road.vehicles, self.ego)
        dt_sub = 1.0 / self.config.simulation_frequency
        self.contacts.reset_step()
        for k in range(self.config.substeps):
            before = [pose(self.ego), *(pose(tv) for tv in self.tvs)]
            for vehicle in self.road.vehicles:
                vehicle.step(dt_sub)
            now = self.time + (k + 1) * dt_sub
            self.contacts.measure(now, self.ego, self.tvs)
            if not self._crashed:
                hit = self._ego_collides()
                if hit is not None:
                    self._crashed = True
                    self.contact = self.contacts.classify(
                        now, self.ego, self.tvs[hit], hit, (before[0], before[hit + 1])
                    )
        self.time += self.config.dt
        self._offroad = self._ego_offroad()
        obs = self._observe()
        rewards = self._reward_terms(normalized)
        terminated = self._crashed or self._offroad
        truncated = not terminated and (
            self.time >= self.config.duration - 1e-9 or self.ego.s + self.ego.LENGTH >= self.geometry.length
        )
        info = self._info()
        info["rewards"] = rewards
        return obs, float(sum(rewards.values())), terminated, truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn('render() needs a render_mode, e.g. gym.make(..., render_mode="rgb_array")')
            return None
        frame = self.renderer.frame(self.road, self.ego)
        return frame if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self.renderer.close()

    # --- helpers -----------------------------------------------------------------
    def _make_tv(self, index: int, tv: TVConfig) -> TargetVehicle:
        maneuver = tv.maneuver
        if maneuver == "most_likely":
            maneuver = "lk" if tv.told_p_lk >= tv.p_lc else "lc"
        elif maneuver == "sampled":
            maneuver = "lc" if self.np_random.random() < tv.p_lc else "lk"
        return TargetVehicle(
            self.road, self.geometry, tv, self.actual_tv_dynamics, maneuver, index, self.config.tv_behaviour
        )

    def _observe(self) -> dict[str, np.ndarray]:
        self._measured = self.observer.measure(self.tvs, self.np_random)
        obs, self.window = self.observer.observe(self.ego, self.tvs, self._measured)
        return obs

    def _ego_collides(self) -> int | None:
        """Index of a TV whose rectangle intersects the EV's (:func:`touching`), or None;
        both are marked crashed."""
        index = touching(self.ego, self.tvs)
        if index is not None:
            self.ego.crashed = self.tvs[index].crashed = True
        return index

    def _ego_d(self) -> float:
        """The EV's lateral position d in the road frame [m]."""
        return self.ego.d

    def _ego_offroad(self) -> bool:
        corners_d = self.ego.corners()[:, 1]
        return bool(corners_d.min() < 0.0 or corners_d.max() > self.geometry.width)

    def _reward_terms(self, action: np.ndarray) -> dict[str, float]:
        d = self._ego_d()
        return reward_terms(
            self.config.reward,
            speed=self.ego.speed,
            reference_speed=self.config.ego.reference_speed,
            lane_offset=d - float(self.geometry.lane_centre(self.geometry.lane_index(d))),
            lane_width=self.geometry.lane_width,
            action=action,
            crashed=self._crashed,
            offroad=self._offroad,
        )

    def _info(self) -> dict[str, Any]:
        return {
            "time": self.time,
            "speed": self.ego.speed,
            "v_s": self.ego.road_velocity()[0],
            "crashed": self._crashed,
            "offroad": self._offroad,
            "ego_state": self.ego.state.copy(),
            "tv_states": self._measured.copy(),
            "tv_true_states": np.array([tv.state for tv in self.tvs]).reshape(len(self.tvs), 4),
            "tv_maneuvers": [tv.maneuver_at(self.time) for tv in self.tvs],
            "grid": self.window.as_info(),
            "min_distance": self.contacts.min_distance,
            "min_ttc": self.contacts.min_ttc,
            "contact": None if self.contact is None else self.contact._asdict(),
        }


def touching(ego: Any, tvs: Sequence[Any]) -> int | None:
    """Index of the first TV whose rectangle intersects the EV's (highway-env's test), or
    None. The bodies need ``s``, ``d``, ``diagonal`` and ``polygon()``."""
    polygon = None
    for index, tv in enumerate(tvs):
        reach = (tv.diagonal + ego.diagonal) / 2
        if abs(tv.s - ego.s) > reach or abs(tv.d - ego.d) > reach:
            continue  # too far apart to touch: skip the exact rectangle test
        polygon = ego.polygon() if polygon is None else polygon
        if hw_utils.are_polygons_intersecting(polygon, tv.polygon(), np.zeros(2), np.zeros(2))[0]:
            return index
    return None


def unwrap(env: gym.Env) -> GridMPCHighwayEnv:
    """The :class:`GridMPCHighwayEnv` under any wrappers, or a TypeError naming what it is."""
    base = env.unwrapped
    if not isinstance(base, GridMPCHighwayEnv):
        raise TypeError(f"expected a gridmpc-highway-v0 env, got {type(base).__name__}")
    return base
