"""The planner in highway-env's own traffic: an adapter for the stock straight-road envs.

:class:`StockHighwayEnv` runs a stock env (``highway-v0``, ``highway-fast-v0``) with
continuous actions in physical ranges at dt = 0.2 s, and presents it like
``gridmpc-highway-v0``: the same ``ego`` / ``tvs`` / ``occupancy`` observation, built
from the stock road's state in our road frame, and the same attributes the agents read
(``config``, ``geometry``, ``tv_dynamics``, ``observer``, ``actions``). Agents written for
our env drive it unchanged; the TVs are highway-env's IDM / MOBIL vehicles.

Frames. highway-env's lane k runs along y = 4 k with y pointing right (lane 0 is the
leftmost) and headings measured toward +y. Our frame has d from the right road edge,
positive left: d = (4 n - 2) - y, s = x, phi = -heading (:func:`to_road_frame`).

Maneuver probabilities come from what a sensor sees (:class:`ManeuverEstimator`), never
from a vehicle's private target lane.

Scenario names: a stock id, optionally with highway-env config overrides, e.g.
``highway-v0`` or ``highway-v0:lanes_count=3:vehicles_density=1.5`` (colons, since the
runner's ``--scenarios`` is comma-separated).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import load_env_creator
from highway_env import utils as hw_utils

from gridmpc_env._validation import ConfigError, build, check, deep_merge
from gridmpc_env.actions import validate_action
from gridmpc_env.config import EnvConfig
from gridmpc_env.env import GridMPCHighwayEnv, touching
from gridmpc_env.safety import ContactTracker
from gridmpc_env.safety.contact import pose
from gridmpc_env.scenarios import read_yaml

STOCK_IDS = ("highway-v0", "highway-fast-v0")
"""The stock straight-road envs the adapter drives."""
LANE_WIDTH = 4.0
"""highway-env's ``StraightLane.DEFAULT_WIDTH`` [m]."""
ROAD_LENGTH = 10000.0
"""Length of highway-env's ``straight_road_network`` [m]."""
SCENARIO_KEYS = ("lanes_count", "vehicles_count", "vehicles_density", "duration", "ego_spacing", "initial_lane_id")
"""highway-env config keys a scenario name may override."""


def is_stock(name: str) -> bool:
    return str(name).split(":", 1)[0] in STOCK_IDS


def parse_stock(name: str) -> tuple[str, dict[str, Any]]:
    """``(env_id, highway-env overrides)`` of a stock scenario name, or a ConfigError naming
    the bad part."""
    env_id, *items = str(name).split(":")
    if env_id not in STOCK_IDS:
        raise ConfigError(f"unknown stock env '{env_id}' (choose from {', '.join(STOCK_IDS)})")
    overrides: dict[str, Any] = {}
    for item in filter(None, items):
        key, sep, value = item.partition("=")
        if not sep or key not in SCENARIO_KEYS:
            raise ConfigError(
                f"'{name}': bad override '{item}' (use key=value with a key from {', '.join(SCENARIO_KEYS)})"
            )
        try:
            number = float(value)
        except ValueError:
            raise ConfigError(f"'{name}': {key} must be a number, got {value!r}") from None
        if not np.isfinite(number) or number < 0:
            raise ConfigError(f"'{name}': {key} must be a finite number >= 0, got {value!r}")
        overrides[key] = int(number) if key in ("lanes_count", "vehicles_count", "initial_lane_id") else number
    if overrides.get("lanes_count", 2) < 1:
        raise ConfigError(f"'{name}': lanes_count must be >= 1")
    return env_id, overrides


def stock_variant(name: str) -> dict[str, Any]:
    """The benchmark's variant columns of a stock scenario (lanes, curvature, EV model, TVs)."""
    import highway_env  # noqa: F401

    env_id, overrides = parse_stock(name)
    env_class: Any = load_env_creator(str(gym.spec(env_id).entry_point))  # highway-env's class
    config = {**env_class.default_config(), **overrides}
    return {"lanes": int(config["lanes_count"]), "curvature": 0.0, "ego_model": "bicycle",
            "tvs": int(config["vehicles_count"])}  # fmt: skip


# --- frames -----------------------------------------------------------------------------
def to_road_frame(x: float, y: float, heading: float, lanes: int) -> tuple[float, float, float]:
    """highway-env world pose -> our road frame (s, d, phi)."""
    return float(x), float(LANE_WIDTH * lanes - LANE_WIDTH / 2 - y), float(-heading)


def to_highway_frame(s: float, d: float, phi: float, lanes: int) -> tuple[float, float, float]:
    """Our road frame (s, d, phi) -> highway-env world pose (x, y, heading)."""
    return float(s), float(LANE_WIDTH * lanes - LANE_WIDTH / 2 - d), float(-phi)


def road_velocity(vehicle: Any) -> tuple[float, float]:
    """(v_s, v_d) of a highway-env vehicle in our frame: its speed along its course
    (heading plus the bicycle's slip angle at its current steering)."""
    steering = float(getattr(vehicle, "action", {}).get("steering", 0.0) or 0.0)
    course = vehicle.heading + np.arctan(0.5 * np.tan(steering))
    return float(vehicle.speed * np.cos(course)), float(-vehicle.speed * np.sin(course))


# --- maneuver estimation ------------------------------------------------------------------
@dataclass(frozen=True)
class EstimatorSettings:
    window: int = 3
    """Samples of lateral offset and speed averaged [-]."""
    lookahead: float = 1.0
    """The lateral speed is projected this far ahead [s]."""
    deadband: float = 0.5
    """Projected offsets from the lane centre below this count as lane keeping [m]."""
    prior: float = 0.1
    """p_LC of a TV that shows no lateral motion [-]."""
    max_p_lc: float = 0.95
    """Largest p_LC the estimate gives [-]."""

    def __post_init__(self) -> None:
        check(self.window >= 1, "window", f"must be >= 1, got {self.window}")
        check(self.lookahead >= 0, "lookahead", f"must be >= 0 s, got {self.lookahead}")
        check(self.deadband >= 0, "deadband", f"must be >= 0 m, got {self.deadband}")
        check(0 <= self.prior <= self.max_p_lc <= 1, "prior", "must satisfy 0 <= prior <= max_p_lc <= 1")


class ManeuverEstimator:
    """p_LK / p_LC and the LC target lane of each vehicle from its sensed lateral motion.

    Over the last ``window`` samples, the mean lateral offset from the current lane's
    centre plus the mean lateral speed times ``lookahead`` predicts where the vehicle is
    heading; past ``deadband`` that is a lane change toward that side, the more likely
    the farther it points (up to ``max_p_lc`` at the lane boundary). A vehicle with no
    lateral motion keeps ``prior`` for a change to the left (the overtaking side), or
    to the right on the leftmost lane.
    """

    def __init__(self, settings: EstimatorSettings, lanes: int, lane_width: float) -> None:
        self.settings = settings
        self.lanes = lanes
        self.lane_width = lane_width
        self.history: dict[int, deque[tuple[float, float]]] = {}

    def reset(self) -> None:
        self.history.clear()

    def update(self, key: int, d: float, v_d: float) -> tuple[float, float, int]:
        """(p_lk, p_lc, lc_lane) of vehicle ``key`` after its new sample (d, v_d)."""
        cfg = self.settings
        samples = self.history.setdefault(key, deque(maxlen=cfg.window))
        samples.append((d, v_d))
        lane = int(np.clip(np.floor(d / self.lane_width), 0, self.lanes - 1))
        centre = (lane + 0.5) * self.lane_width
        offset = float(np.mean([s[0] for s in samples])) - centre
        speed = float(np.mean([s[1] for s in samples]))
        projected = offset + speed * cfg.lookahead
        excess = abs(projected) - cfg.deadband
        if excess > 0:
            target = lane + (1 if projected > 0 else -1)
            p_lc = cfg.prior + (cfg.max_p_lc - cfg.prior) * min(excess / (self.lane_width / 2 - cfg.deadband), 1.0)
        else:
            target, p_lc = (lane + 1 if lane + 1 < self.lanes else lane - 1), cfg.prior
        if not 0 <= target < self.lanes:
            return 1.0, 0.0, lane
        return 1.0 - p_lc, p_lc, target


# --- the adapter ----------------------------------------------------------------------------
@dataclass(frozen=True)
class _TVStub:
    told_p_lk: float
    p_lc: float


class _View:
    """A highway-env vehicle seen in our road frame (what ObservationBuilder reads)."""

    def __init__(self, vehicle: Any, lanes: int, index: int = 0) -> None:
        x, y = (float(c) for c in vehicle.position)
        self.s, self.d, self.heading_error = to_road_frame(x, y, vehicle.heading, lanes)
        self._velocity = road_velocity(vehicle)
        self.LENGTH, self.WIDTH = float(vehicle.LENGTH), float(vehicle.WIDTH)
        self.index = index
        self.lc_lane = 0
        self.config = _TVStub(1.0, 0.0)

    def road_velocity(self) -> tuple[float, float]:
        return self._velocity

    @property
    def state(self) -> np.ndarray:
        return np.array([self.s, self._velocity[0], self.d, self._velocity[1]])


class _Body(_View):
    """A highway-env vehicle as the contact tracker sees it (``safety.contact.Body``): its
    pose and velocity along and across the road in our frame, its rectangle, position and
    velocity in highway-env's (distances and closing speeds do not change under the
    reflection between the two frames)."""

    def __init__(self, vehicle: Any, lanes: int, index: int = 0) -> None:
        super().__init__(vehicle, lanes, index)
        self.vehicle = vehicle
        self.position = np.array(vehicle.position, dtype=float)
        self.velocity = np.array(vehicle.velocity, dtype=float)
        self.speed, self.heading = float(vehicle.speed), float(vehicle.heading)
        self.diagonal = float(vehicle.diagonal)

    def polygon(self) -> np.ndarray:
        """The rectangle at this view's pose, closed (highway-env's ``RoadObject.polygon``; the
        vehicle may have moved on since the view was taken)."""
        corners = hw_utils.rect_corners(self.position, self.vehicle.LENGTH, self.vehicle.WIDTH, self.heading)
        return np.vstack([*corners, corners[0]])


def impact(ego: _Body, tvs: list[_Body], dt: float) -> int | None:
    """Index of the first TV that highway-env's own test says the EV would meet within dt at
    constant velocity (``will_intersect`` of ``RoadObject.handle_collisions``, from the views
    of a sub-step): highway-env then pushes the two apart and flags the crash a sub-step
    later, so the bodies may never overlap at a sub-step; None if there is none."""
    for index, tv in enumerate(tvs):
        if np.linalg.norm(tv.position - ego.position) > (tv.diagonal + ego.diagonal) / 2 + ego.speed * dt:
            continue  # highway-env's own spherical pre-check
        if hw_utils.are_polygons_intersecting(ego.polygon(), tv.polygon(), ego.velocity * dt, tv.velocity * dt)[1]:
            return index
    return None


def stock_settings() -> dict[str, Any]:
    """The shipped adapter config (``configs/stock/highway.yaml``)."""
    path = Path(str(resources.files("gridmpc_env.configs.stock") / "highway.yaml"))
    return read_yaml(path)


class StockHighwayEnv(GridMPCHighwayEnv):
    """A stock highway-env env behind the ``gridmpc-highway-v0`` interface. The EV's first
    contact is classified (at fault or not) as in our env, from the bodies' motion at
    highway-env's sub-steps; the safety monitor is not run here, since highway-env's
    vehicles do not keep to declared bounds (see ``tv_model`` in
    ``configs/stock/highway.yaml``).

    Args:
        scenario: a stock id with optional overrides (see the module docstring).
        settings: adapter config overrides merged on ``configs/stock/highway.yaml``.
        render_mode: passed to the stock env.
    """

    SAFETY_MONITOR = False

    def __init__(
        self, scenario: str = "highway-v0", settings: Mapping[str, Any] | None = None, render_mode: str | None = None
    ) -> None:
        import highway_env  # noqa: F401  (registers the stock ids)

        env_id, overrides = parse_stock(scenario)
        data = deep_merge(stock_settings(), dict(settings or {}))
        unknown = set(data) - {"highway", "env", "estimator", "planner"}
        if unknown:
            raise ConfigError(
                f"unknown stock adapter key(s) {sorted(unknown)} (valid: highway, env, estimator, planner)"
            )
        highway_config = {**data.get("highway", {}), **overrides}
        self.stock = gym.make(env_id, config=highway_config, render_mode=render_mode)
        stock_config = self._highway.config
        lanes = int(stock_config["lanes_count"])
        env_data = deep_merge(data.get("env", {}), {
            "name": scenario, "duration": float(stock_config["duration"]),
            "policy_frequency": int(stock_config["policy_frequency"]),
            "simulation_frequency": int(stock_config["simulation_frequency"]),
            "road": {"lanes": lanes, "lane_width": LANE_WIDTH, "length": ROAD_LENGTH, "curvature": 0.0},
            "ego": {"d": LANE_WIDTH / 2}, "tvs": [], "traffic": None,
        })  # fmt: skip
        config = EnvConfig.from_dict(env_data)
        self._check_action_ranges(config, stock_config["action"])
        super().__init__(config, render_mode=None)
        self.render_mode = render_mode
        self.env_id = env_id
        self.lanes = lanes
        self.estimator = ManeuverEstimator(
            build(EstimatorSettings, data.get("estimator"), "estimator"), lanes, LANE_WIDTH
        )
        self.observation_space = self.observer.space()  # type: ignore[assignment]
        self.planner_overrides = dict(data.get("planner") or {})  # checked by agents.make_agent

    @staticmethod
    def _check_action_ranges(config: EnvConfig, action: Mapping[str, Any]) -> None:
        """Our normalized action must mean the same physical input in the stock env."""
        if action.get("type") != "ContinuousAction":
            raise ConfigError(f"highway.action.type must be ContinuousAction, got {action.get('type')!r}")
        for key, ours in (("acceleration_range", config.ego.accel), ("steering_range", config.ego.steering)):
            if tuple(action.get(key, ())) != tuple(ours):
                raise ConfigError(f"highway.action.{key} {action.get(key)} must equal the EV's bounds {list(ours)}")

    # --- the road state ----------------------------------------------------------------------
    @property
    def _highway(self) -> Any:
        """The stock env itself (highway-env's ``AbstractEnv``), untyped."""
        return self.stock.unwrapped

    @property
    def road(self) -> Any:
        """highway-env's road (the IDM baseline drives on it)."""
        return self._highway.road

    @road.setter
    def road(self, value: Any) -> None:
        pass  # the base class builds a road of its own; ours is the stock env's

    @property
    def ego(self) -> Any:
        return self._highway.vehicle

    @ego.setter
    def ego(self, value: Any) -> None:
        pass  # as for road: the stock env owns its vehicles

    @property
    def tvs(self) -> list[Any]:
        return [v for v in self._highway.road.vehicles if v is not self.ego]

    @tvs.setter
    def tvs(self, value: Any) -> None:
        pass  # as for road

    # --- gym API -----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        gym.Env.reset(self, seed=seed)
        self.stock.reset(seed=seed)
        # We build our own observation from the road; highway-env's (a pandas table, a
        # quarter of its step time) is never read, so skip computing it.
        observation_type = self._highway.observation_type
        observation_type.observe = lambda: np.zeros(observation_type.space().shape, dtype=np.float32)
        self.time = 0.0
        self._crashed = self._offroad = False
        self.contacts = ContactTracker(LANE_WIDTH, self.config.distance_metrics)
        self.contact = None
        self._watch_substeps()
        self.estimator.reset()
        # MOBIL predicts a new follower's braking with its target speed; highway-env's
        # kinematic ego has none (read as 0: it would always "brake hard", so no TV would
        # ever change lanes in front of it). Give it ours, as for any IDM car.
        self.ego.target_speed = self.config.ego.reference_speed
        return self._observe(), self._info()

    def step(self, action: np.ndarray):
        normalized = validate_action(action)
        physical = self.actions.to_physical(normalized)
        # Our steering is positive to the left, highway-env's to the right (y points down).
        stock_action = self.actions.to_normalized(np.array([physical[0], -physical[1]]))
        self.contacts.reset_step()
        self._acceleration = float(physical[0])  # the command each sub-step starts from
        self._before = self._bodies()  # the poses the first sub-step starts from
        _, reward, _, truncated, _ = self.stock.step(stock_action.astype(np.float32))
        self.time += self.config.dt
        obs = self._observe()
        self._crashed = bool(self.ego.crashed)
        self._offroad = self._ego_offroad()
        info = self._info()
        # Our env's reward (speed tracking, lane centre, effort, collision), so that a policy
        # trained here pursues what our baselines do; highway-env's own one is in the info.
        # (Its default rewards standing still with 73 % of the best return: PPO learns to stop.)
        info["rewards"] = self._reward_terms(normalized)
        info["stock_reward"] = float(reward)
        terminated = self._crashed or self._offroad
        return obs, float(sum(info["rewards"].values())), terminated, bool(truncated) and not terminated, info

    def _watch_substeps(self) -> None:
        """Measure body distances and classify the EV's first contact at highway-env's own
        integration sub-steps, as our env does at its own: wrap this episode's ``Road.step``
        (highway-env builds a new road at every reset)."""
        step = self._highway.road.step
        dt_sub = 1.0 / self.config.simulation_frequency

        def watched(dt: float) -> None:
            ego = self.ego
            if not ego.crashed:  # (highway-env brakes a crashed car itself)
                # Its speed clip is soft (a speed below 0 is pulled back at 1/s), so a car
                # braked to a stop would roll backwards; our EV's brake holds it at a standstill.
                ego.action["acceleration"] = max(self._acceleration, -float(ego.speed) / dt)
            step(dt)
            self._clock += dt_sub
            (ego, tvs), (ego_before, tvs_before) = self._bodies(), self._before
            self._before = (ego, tvs)
            self.contacts.measure(self._clock, ego, tvs)
            if self.contact is None and self.ego.crashed:  # highway-env's crash flag: which car, by our env's test
                hit = touching(ego, tvs)
                if hit is None:  # flagged by highway-env's push apart, before the bodies overlapped
                    hit = impact(ego_before, tvs_before, dt)
                if hit is not None:
                    before = (pose(ego_before), pose(tvs_before[hit]))
                    self.contact = self.contacts.classify(self._clock, ego, tvs[hit], hit, before)

        self._highway.road.step = watched
        self._clock = 0.0

    def _bodies(self) -> tuple[_Body, list[_Body]]:
        return _Body(self.ego, self.lanes), [_Body(tv, self.lanes, i) for i, tv in enumerate(self.tvs)]

    def render(self) -> np.ndarray | None:
        frame = self.stock.render()
        return frame if isinstance(frame, np.ndarray) else None

    def close(self) -> None:
        self.stock.close()

    # --- observation -------------------------------------------------------------------------
    def _see_road(self) -> None:
        """The road-frame views of the EV and of every TV (taken once per step, by _observe)."""
        self._ego_seen = _View(self.ego, self.lanes)
        self._tvs_seen = [_View(vehicle, self.lanes) for vehicle in self.tvs]

    def _ego_d(self) -> float:
        return self._ego_seen.d

    def _ego_offroad(self) -> bool:
        view = self._ego_seen
        half = np.hypot(view.LENGTH, view.WIDTH) / 2 * abs(np.sin(view.heading_error)) + view.WIDTH / 2
        return bool(view.d - half < 0.0 or view.d + half > self.geometry.width)

    def _observe(self) -> dict[str, np.ndarray]:
        """Observe the road as it is now; the views it takes serve the rest of the step."""
        self._see_road()
        ego, views = self._ego_seen, self._tvs_seen
        for key, view in enumerate(views):  # every vehicle updates its track, seen or not
            p_lk, p_lc, view.lc_lane = self.estimator.update(key, view.d, view.road_velocity()[1])
            view.config = _TVStub(p_lk, p_lc)
        states = np.array([v.state for v in views]).reshape(len(views), 4)
        seen = np.flatnonzero(self.observer.in_range(ego, states))  # type: ignore[arg-type]
        nearest = seen[np.argsort(np.abs(states[seen, 0] - ego.s), kind="stable")][: self.config.observation.max_tvs]
        for slot, i in enumerate(nearest):
            views[i].index = slot
        self._measured = states[nearest]
        obs, self.window = self.observer.observe(ego, [views[i] for i in nearest], self._measured)  # type: ignore[arg-type]
        return obs

    def _info(self) -> dict[str, Any]:
        ego = self._ego_seen
        return {
            "time": self.time,
            "speed": float(self.ego.speed),
            "v_s": ego.road_velocity()[0],
            "crashed": self._crashed,
            "min_distance": self.contacts.min_distance,
            "min_ttc": self.contacts.min_ttc,
            "contact": None if self.contact is None else self.contact._asdict(),
            "offroad": self._offroad,
            "ego_state": np.array([ego.s, float(self.ego.speed), ego.d, ego.heading_error]),
            "tv_states": self._measured.copy(),
            "tv_true_states": np.array([v.state for v in self._tvs_seen]).reshape(len(self._tvs_seen), 4),
            "tv_maneuvers": [],
            "grid": self.window.as_info(),
        }
