"""The environment's configuration: frozen dataclasses with units and defaults.

The defaults are our resolution of the thesis' missing Appendix A (docs/architecture.md,
Parameter defaults). Scenario YAMLs only override them; :meth:`EnvConfig.from_dict` validates every
key. The defaults themselves describe the randomized two-lane scenario.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from gridmpc_env import draws, placement
from gridmpc_env._validation import as_dict, build, check, check_interval
from gridmpc_env.grid.settings import GridSettings
from gridmpc_env.tv_config import (
    EventConfig,
    QueueConfig,
    RandomTrafficConfig,
    TVConfig,
    lc_target_lane,
)

__all__ = [  # the TV sections live in tv_config; importable from here as before
    "EgoConfig",
    "EnvConfig",
    "EventConfig",
    "QueueConfig",
    "RandomTrafficConfig",
    "RoadConfig",
    "TVBehaviourConfig",
    "TVConfig",
    "TVModelConfig",
    "lc_target_lane",
]

EgoModel = Literal["point_mass", "bicycle"]


@dataclass(frozen=True)
class RoadConfig:
    """Multi-lane road: a straight section followed by a constant-curvature arc (4.1.3)."""

    lanes: int = 2
    """Number of lanes [-]; lane 0 is the rightmost."""
    lane_width: float = 3.5
    """Lane width [m]."""
    length: float = 2000.0
    """Road length along the right edge [m]."""
    curve_start: float = 0.0
    """Arc length s at which the arc begins [m] (only used when curvature != 0)."""
    curvature: float = 0.0
    """Curvature of the right road edge past curve_start, K_r [1/m]; > 0 turns left."""

    def __post_init__(self) -> None:
        check(self.lanes >= 1, "lanes", f"must be >= 1, got {self.lanes}")
        check(self.lane_width > 0, "lane_width", f"must be > 0 m, got {self.lane_width}")
        check(self.length > 0, "length", f"must be > 0 m, got {self.length}")
        check(0 <= self.curve_start <= self.length, "curve_start", f"must lie in [0, length], got {self.curve_start}")
        width = self.lanes * self.lane_width
        # The road-aligned model (2.7) divides by 1 - K d: the road must not reach the arc centre.
        check(abs(self.curvature) * width < 0.5, "curvature", f"|K| * road width must be < 0.5, got {self.curvature}")
        sweep = abs(self.curvature) * (self.length - self.curve_start)
        check(sweep < 3.0, "curvature", f"the arc must turn by less than 3 rad, got {sweep:.2f} rad (shorten length)")

    @property
    def width(self) -> float:
        """Total road width [m]."""
        return self.lanes * self.lane_width


@dataclass(frozen=True)
class EgoConfig:
    """The ego vehicle (EV): model, initial state (road frame) and input/state bounds."""

    model: EgoModel = "point_mass"
    """EV model: linear point mass (eq. 2.1) or kinematic bicycle (eq. 2.5 / 2.7)."""
    s: float = 10.0
    """Initial position along the road [m]."""
    d: float = 1.75
    """Initial lateral position from the right road edge, positive left [m]."""
    speed: float = 26.0
    """Initial speed [m/s] (v_s for the point mass, v for the bicycle)."""
    lateral_speed: float = 0.0
    """Initial lateral velocity v_d [m/s] (point mass only)."""
    heading: float = 0.0
    """Initial heading relative to the road, phi [rad] (bicycle only)."""
    reference_speed: float = 30.0
    """Speed the EV wants to drive [m/s]."""
    reference_lane: int | None = None
    """Initial reference lane index for the planner (0 = rightmost); None = the start lane."""
    length: float = 5.0
    """Vehicle length [m] (l_f = l_r = length / 2 for the bicycle, as in highway-env)."""
    width: float = 2.0
    """Vehicle width [m]."""
    accel: tuple[float, float] = (-6.0, 3.0)
    """Longitudinal acceleration bounds [m/s^2] (a_x or a)."""
    lateral_accel: tuple[float, float] = (-1.0, 1.0)
    """Lateral acceleration bounds a_y [m/s^2] (point mass)."""
    lateral_speed_bounds: tuple[float, float] = (-1.5, 1.5)
    """Lateral velocity bounds v_y [m/s] (point mass; a planner state constraint)."""
    steering: tuple[float, float] = (-0.05, 0.05)
    """Front-wheel steering bounds delta [rad] (bicycle)."""
    speed_bounds: tuple[float, float] = (0.0, 40.0)
    """Speed bounds [m/s]; the env never lets the speed leave them."""

    def __post_init__(self) -> None:
        check(self.length > 0, "length", f"must be > 0 m, got {self.length}")
        check(self.width > 0, "width", f"must be > 0 m, got {self.width}")
        for name in ("accel", "lateral_accel", "lateral_speed_bounds", "steering", "speed_bounds"):
            check_interval(getattr(self, name), name)
        check(self.accel[0] <= 0 <= self.accel[1], "accel", f"must contain 0, got {self.accel}")
        check(self.steering[0] <= 0 <= self.steering[1], "steering", f"must contain 0, got {self.steering}")
        check(
            self.speed_bounds[0] <= self.speed <= self.speed_bounds[1],
            "speed",
            f"must lie in speed_bounds {self.speed_bounds}, got {self.speed}",
        )
        check(self.reference_speed > 0, "reference_speed", f"must be > 0 m/s, got {self.reference_speed}")
        check(
            self.reference_lane is None or self.reference_lane >= 0,
            "reference_lane",
            f"must be >= 0, got {self.reference_lane}",
        )


@dataclass(frozen=True)
class LQRWeights:
    """Weights of the TV's discrete LQR (eq. 2.12-2.13); the gains are computed from them."""

    speed: float = 1.0
    """Weight on the speed error (v_s - v_ref)^2 [(m/s)^-2]."""
    accel: float = 4.0
    """Weight on the longitudinal input a_x^2 [(m/s^2)^-2]."""
    lateral: float = 1.0
    """Weight on the lateral position error (d - d_ref)^2 [m^-2]."""
    lateral_speed: float = 3.0
    """Weight on the lateral velocity v_d^2 [(m/s)^-2]."""
    lateral_accel: float = 5.0
    """Weight on the lateral input a_y^2 [(m/s^2)^-2]."""

    def __post_init__(self) -> None:
        for name in ("speed", "lateral", "lateral_speed"):
            check(getattr(self, name) >= 0, name, f"must be >= 0, got {getattr(self, name)}")
        for name in ("accel", "lateral_accel"):
            check(getattr(self, name) > 0, name, f"must be > 0, got {getattr(self, name)}")
        check(self.speed > 0, "speed", "must be > 0 (the speed mode must be stabilized)")
        check(self.lateral > 0, "lateral", "must be > 0 (the lateral mode must be stabilized)")


@dataclass(frozen=True)
class TVModelConfig:
    """The TV model shared by all TVs: bounds, noise and LQR weights (docs/architecture.md, Parameter defaults)."""

    accel: tuple[float, float] = (-3.0, 2.0)
    """Bounds on the total longitudinal acceleration, u_min / u_max [m/s^2]."""
    lateral_accel: tuple[float, float] = (-0.25, 0.25)
    """Bounds on the total lateral acceleration [m/s^2]."""
    lateral_speed: tuple[float, float] = (-1.0, 1.0)
    """Bounds on the lateral velocity v_d [m/s]."""
    speed_bounds: tuple[float, float] = (0.0, 40.0)
    """Bounds on the longitudinal velocity v_s [m/s]."""
    noise_std: tuple[float, float] = (0.3, 0.05)
    """Std of the acceleration noise w (longitudinal, lateral) [m/s^2]."""
    noise_truncation: float = 3.0
    """Noise is truncated at this many std, w_max = noise_truncation * noise_std [-]."""
    lqr: LQRWeights = field(default_factory=LQRWeights)
    """LQR weights of the TV controller."""
    lane_changes: Literal["any", "announced"] = "any"
    """What planners may assume of the TVs' lateral motion. ``announced``: a TV changes
    lanes only by the maneuvers its observation announces (``p_lc``, ``lc_d``), the thesis'
    Assumption 5, which the thesis presets' TVs obey. ``any``: a TV may move across the road
    at any time within its lateral bounds (what the safety monitor assumes)."""
    observation_noise: bool = False
    """Add bounded measurement noise to the observed TV states (eq. 3.15)."""
    observation_noise_std: tuple[float, float, float, float] = (0.1, 0.0, 0.05, 0.0)
    """Measurement noise std on [s, v_s, d, v_d] [m, m/s, m, m/s]; truncated like w."""

    def __post_init__(self) -> None:
        for name in ("accel", "lateral_accel", "lateral_speed", "speed_bounds"):
            check_interval(getattr(self, name), name)
            if name != "speed_bounds":
                low, high = getattr(self, name)
                check(low <= 0 <= high, name, f"must contain 0, got {(low, high)}")
        check(all(x >= 0 for x in self.noise_std), "noise_std", f"must be >= 0, got {self.noise_std}")
        check(self.noise_truncation > 0, "noise_truncation", f"must be > 0, got {self.noise_truncation}")
        check(
            all(x >= 0 for x in self.observation_noise_std),
            "observation_noise_std",
            f"must be >= 0, got {self.observation_noise_std}",
        )

    @property
    def observation_noise_bound(self) -> tuple[float, float, float, float]:
        """Worst-case measurement error w_max on [s, v_s, d, v_d] (eq. 3.15); zeros if off."""
        if not self.observation_noise:
            return (0.0, 0.0, 0.0, 0.0)
        s, vs, d, vd = (self.noise_truncation * x for x in self.observation_noise_std)
        return (s, vs, d, vd)


@dataclass(frozen=True)
class TVBehaviourConfig:
    """How the simulated TVs actually drive, beyond the shared model. The planner never reads
    this section: it keeps planning with ``tv_model``, which is the point of the stress keys.
    """

    responsible: bool = False
    """TVs obey what the failsafe's safe set (thesis 3.3) assumes of the vehicles behind and
    beside the EV, as highway-env's IDM / MOBIL vehicles do: a TV brakes (within its
    ``tv_model.accel`` bound) for the vehicle ahead of it, and starts its lane change only
    once the MOBIL safety criterion holds in the target lane. Off: TVs ignore the EV."""
    interact: bool = False
    """TVs that ignore the EV (``responsible: false``) still follow the TVs ahead of them
    (IDM) and give way to them (MOBIL's gap check): the non-reactive traffic of the hard
    families. Off (and not responsible): TVs see nothing, as the thesis' TV model."""
    time_gap: float = 1.5
    """IDM desired time gap T [s] (highway-env's ``IDMVehicle.TIME_WANTED``)."""
    distance: float = 5.0
    """IDM jam distance s_0 [m] (highway-env's ``DISTANCE_WANTED`` less the length)."""
    comfort_accel: float = 3.0
    """IDM maximum acceleration a [m/s^2] (``COMFORT_ACC_MAX``)."""
    comfort_decel: float = 5.0
    """IDM comfortable deceleration b [m/s^2] (``-COMFORT_ACC_MIN``)."""
    max_braking_imposed: float = 2.0
    """MOBIL safety criterion: a lane change may not make the new follower, or the TV itself
    behind its new leader, brake harder than this [m/s^2] (``LANE_CHANGE_MAX_BRAKING_IMPOSED``)."""
    violation: float = 1.0
    """Assumption stress (Assumption 5 broken for > 1): the TVs' noise std and their
    acceleration and lateral-speed bounds are this many times ``tv_model``'s [-]."""
    observation_violation: float = 1.0
    """Assumption stress: the measurement noise std is this many times ``tv_model``'s, whose
    bound the planner keeps using (needs ``tv_model.observation_noise``) [-]."""

    def __post_init__(self) -> None:
        for name in ("time_gap", "distance", "max_braking_imposed"):
            check(getattr(self, name) >= 0, name, f"must be >= 0, got {getattr(self, name)}")
        for name in ("comfort_accel", "comfort_decel"):
            check(getattr(self, name) > 0, name, f"must be > 0 m/s^2, got {getattr(self, name)}")
        for name in ("violation", "observation_violation"):
            check(
                getattr(self, name) >= 1.0, name, f"must be >= 1 (1 = the modelled bounds), got {getattr(self, name)}"
            )

    def actual_tv_model(self, model: TVModelConfig) -> TVModelConfig:
        """The TV model the simulated TVs really follow: ``model`` with its noise and bounds
        scaled by ``violation``."""
        if self.violation == 1.0:
            return model
        scale = lambda pair: tuple(self.violation * x for x in pair)  # noqa: E731
        return replace(
            model,
            accel=scale(model.accel),
            lateral_accel=scale(model.lateral_accel),
            lateral_speed=scale(model.lateral_speed),
            noise_std=scale(model.noise_std),
        )


@dataclass(frozen=True)
class ObservationConfig:
    """Layout of the Dict observation."""

    max_tvs: int = 8
    """Number of TV slots in ``tvs`` [-]; TV i always fills slot i."""
    grid: GridSettings = field(default_factory=GridSettings)
    """Grid of the ``occupancy`` window; the planner reads it too."""
    beyond_range: Literal["unknown", "free"] = "unknown"
    """What planners may assume beyond the detection range. ``unknown``: anything, a stopped
    car just beyond it too (fail-safe planning's assumption). ``free``: nothing is there (a
    map or V2X could tell; the thesis presets, whose TVs are all scripted and seen)."""
    occupancy: bool = True
    """Compute the ``occupancy`` channel. Off: the observation has no ``occupancy`` key
    (the planner and the ``road`` RL observation do not read it; RL training turns it off,
    with ``distance_metrics`` off too the training mixture steps about 1.7x as fast)."""

    def __post_init__(self) -> None:
        check(self.max_tvs >= 1, "max_tvs", f"must be >= 1, got {self.max_tvs}")


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the RL reward (the planner ignores it). Per step, roughly in [-1, 1]."""

    speed: float = 1.0
    """Weight of speed tracking, 1 - |v - v_ref| / v_ref, clipped to [0, 1] [-]."""
    lane_centre: float = 0.1
    """Penalty weight of the distance to the nearest lane centre / (lane_width / 2) [-]."""
    comfort: float = 0.05
    """Penalty weight of the squared normalized action [-]."""
    collision: float = 10.0
    """Penalty on the step the EV collides (the episode ends) [-]."""
    offroad: float = 10.0
    """Penalty on the step the EV leaves the road (the episode ends) [-]."""

    def __post_init__(self) -> None:
        for name in ("speed", "lane_centre", "comfort", "collision", "offroad"):
            check(getattr(self, name) >= 0, name, f"must be >= 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class RenderConfig:
    """Headless rendering through highway-env's viewer."""

    screen_width: int = 900
    """Frame width [px]."""
    screen_height: int = 180
    """Frame height [px]."""
    scaling: float = 4.5
    """Pixels per metre [px/m]."""
    centering: tuple[float, float] = (0.3, 0.5)
    """Position of the EV in the frame, as fractions of width and height [-]."""

    def __post_init__(self) -> None:
        check(self.screen_width >= 16, "screen_width", f"must be >= 16 px, got {self.screen_width}")
        check(self.screen_height >= 16, "screen_height", f"must be >= 16 px, got {self.screen_height}")
        check(self.scaling > 0, "scaling", f"must be > 0, got {self.scaling}")


@dataclass(frozen=True)
class EnvConfig:
    """Full configuration of ``gridmpc-highway-v0``."""

    name: str = "random_two_lane"
    """Scenario name (for logs and result tables)."""
    duration: float = 40.0
    """Episode length; truncation after this time [s]."""
    policy_frequency: int = 5
    """Decisions per second, 1 / dt [Hz]."""
    simulation_frequency: int = 15
    """Integration sub-steps per second [Hz]; a multiple of policy_frequency."""
    road: RoadConfig = field(default_factory=RoadConfig)
    ego: EgoConfig = field(default_factory=EgoConfig)
    tvs: tuple[TVConfig, ...] = ()
    """Scripted TVs (fixed, or placed relative to the EV per episode), with their events."""
    queues: tuple[QueueConfig, ...] = ()
    """Queues of TVs following each other; their TVs come after ``tvs`` in the slots."""
    traffic: RandomTrafficConfig | None = field(default_factory=RandomTrafficConfig)
    """Random TVs drawn at each reset around the scripted ones (after them in the slots);
    null for none."""
    tv_model: TVModelConfig = field(default_factory=TVModelConfig)
    tv_behaviour: TVBehaviourConfig = field(default_factory=TVBehaviourConfig)
    observation: ObservationConfig = field(default_factory=ObservationConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    distance_metrics: bool = True
    """Measure the closest body distance and time to collision at every sub-step
    (``info['min_distance']``, ``info['min_ttc']``: the benchmark's ``min_distance`` and
    ``min_ttc``). Off (RL training): both are NaN; collisions, their kind and fault are
    found as before, and the episode is the same."""
    start_check: bool = False
    """Redraw an episode whose start already has no safe fallback: full braking in the
    lane from the first state violates the safety monitor (``gridmpc_env.safety``), so
    no driver could be sure to avoid a collision it would be blamed for. The env counts
    the redraws (``info['start_redraws']``)."""
    draws: tuple[draws.Draw, ...] = field(default=(), compare=False, metadata={"config": False})
    """The fields drawn per episode (ranges and choices, :mod:`gridmpc_env.draws`); the
    other fields hold their representative (lowest) values until :meth:`episode`."""

    def __post_init__(self) -> None:
        check(self.duration > 0, "duration", f"must be > 0 s, got {self.duration}")
        check(self.policy_frequency >= 1, "policy_frequency", f"must be >= 1 Hz, got {self.policy_frequency}")
        check(
            self.simulation_frequency >= self.policy_frequency
            and self.simulation_frequency % self.policy_frequency == 0,
            "simulation_frequency",
            f"must be a multiple of policy_frequency ({self.policy_frequency}), got {self.simulation_frequency}",
        )
        n_max = self.max_tv_count
        check(
            n_max <= self.observation.max_tvs,
            "observation.max_tvs",
            f"must be >= the number of TVs ({n_max}), got {self.observation.max_tvs}",
        )
        check(
            0 <= self.ego.d <= self.road.width,
            "ego.d",
            f"must lie on the road [0, {self.road.width}] m, got {self.ego.d}",
        )
        check(
            self.ego.reference_lane is None or self.ego.reference_lane < self.road.lanes,
            "ego.reference_lane",
            f"must be < lanes ({self.road.lanes}), got {self.ego.reference_lane}",
        )
        drawn = {d.path[1] for d in self.draws if d.path[0] == "tvs"}
        for i, tv in enumerate(self.tvs):
            self._check_events(f"tvs[{i}].events", tv.events)
            if isinstance(tv.lane, int):
                lanes = self.road.lanes
                check(tv.lane < lanes, f"tvs[{i}].lane", f"must be < lanes ({lanes}), got {tv.lane}")
            if not (tv.placed_per_episode or i in drawn):
                self._check_tv(i, tv)  # else checked on each episode's draw (episode())
        for i, queue in enumerate(self.queues):
            self._check_events(f"queues[{i}].lead_events", queue.lead_events)
            if isinstance(queue.lane, int):
                check(queue.lane < self.road.lanes, f"queues[{i}].lane", f"must be < lanes ({self.road.lanes})")

    @property
    def max_tv_count(self) -> int:
        """The most TVs an episode of this config holds (at its current values) [-]."""
        traffic = 0 if self.traffic is None else self.traffic.count[1]
        return len(self.tvs) + sum(q.count for q in self.queues) + traffic

    def _check_events(self, key: str, events: tuple[EventConfig, ...]) -> None:
        brake = -self.tv_model.accel[0]
        for j, event in enumerate(events):
            where = f"{key}[{j}]"
            if event.decel is not None:
                check(event.decel <= brake + 1e-9, f"{where}.decel",
                      f"must be within the TV model's bound ({brake} m/s^2), got {event.decel}")  # fmt: skip
            if event.speed is not None:
                top = self.tv_model.speed_bounds[1]
                check(event.speed <= top, f"{where}.speed", f"must be within tv_model.speed_bounds (<= {top})")
            if event.lane is not None:
                check(event.lane < self.road.lanes, f"{where}.lane", f"must be < lanes ({self.road.lanes})")

    def _check_tv(self, i: int, tv: TVConfig) -> None:
        key = f"tvs[{i}]"
        half_w = tv.width / 2
        check(
            half_w <= tv.d <= self.road.width - half_w,
            f"{key}.d",
            f"TV {i} is off the road: d = {tv.d} m, its body must lie in [0, {self.road.width}] m",
        )
        check(0 <= tv.s <= self.road.length, f"{key}.s", f"TV {i} is off the road: s = {tv.s} m")
        lane = min(int(tv.d // self.road.lane_width), self.road.lanes - 1)
        if tv.p_lc > 0 or tv.maneuver == "lc":
            target = lc_target_lane(lane, tv.lc_direction, self.road.lanes)
            check(
                target is not None, f"{key}.lc_direction", f"TV {i} in lane {lane} has no lane to the {tv.lc_direction}"
            )
        others = [("the EV", self.ego.s, self.ego.d, self.ego.length, self.ego.width)]
        others += [(f"TV {j}", o.s, o.d, o.length, o.width) for j, o in enumerate(self.tvs[:i])]
        for label, s, d, length, width in others:
            overlap = abs(tv.s - s) < (tv.length + length) / 2 and abs(tv.d - d) < (tv.width + width) / 2
            check(not overlap, key, f"TV {i} at (s={tv.s}, d={tv.d}) overlaps {label} at (s={s}, d={d})")

    @property
    def dt(self) -> float:
        """Sampling time of the policy [s]."""
        return 1.0 / self.policy_frequency

    @property
    def substeps(self) -> int:
        """Integration sub-steps per policy step [-]."""
        return self.simulation_frequency // self.policy_frequency

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None) -> EnvConfig:
        """Validated config from a (partial) mapping; unknown keys raise naming the key.

        Ranges and choices (:mod:`gridmpc_env.draws`) are validated at both ends and kept
        in :attr:`draws`; the config holds their low ends until :meth:`episode` draws them.
        """
        data = dict(data or {})
        found = draws.extract(data, DRAWABLE_SECTIONS)
        if not found:
            return build(cls, data)
        fixed = {"draws": found}
        build(cls, draws.substitute(data, {d.path: d.high() for d in found}), fixed=fixed)
        return build(cls, draws.substitute(data, {d.path: d.low() for d in found}), fixed=fixed)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict with the ranges and choices as written (round-trips through :meth:`from_dict`)."""
        return draws.substitute(as_dict(self), {d.path: d.written for d in self.draws})

    @property
    def per_episode(self) -> bool:
        """Whether episodes differ in their scripted part (draws, relative placement, queues)."""
        return bool(self.draws or self.queues) or any(tv.placed_per_episode for tv in self.tvs)

    def episode(self, rng: np.random.Generator) -> EnvConfig:
        """The concrete config of one episode: every draw taken from ``rng`` (in a fixed
        order), TVs placed relative to the EV, queues expanded into TVs. A config with
        nothing to draw is returned as it is and takes nothing from ``rng``.

        Raises:
            ConfigError: the draw is invalid (a TV off the road or overlapping another,
                a lane that does not exist), naming the key; the env redraws.
        """
        if not self.per_episode:
            return self
        return build(EnvConfig, placement.place(draws.apply(as_dict(self), self.draws, rng), rng))


DRAWABLE_SECTIONS: dict[str, tuple[type, tuple[str, ...] | None]] = {
    "ego": (EgoConfig, draws.EGO_DRAWABLE),
    "tvs": (TVConfig, None),
    "queues": (QueueConfig, None),
}
"""Where a scenario may hold ranges and choices: the EV's start, scripted TVs, queues."""
