"""Vehicles of the env: highway-env ``Vehicle`` objects whose state lives in the road frame.

Each vehicle integrates its own model in (s, d) and mirrors its pose into highway-env's
world frame after every sub-step, so highway-env draws it and checks its rectangle.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from highway_env.road.road import Road
from highway_env.vehicle.kinematics import Vehicle

from gridmpc_env import tv_rules
from gridmpc_env.config import EgoConfig, EventConfig, TVBehaviourConfig, TVConfig, lc_target_lane
from gridmpc_env.ev_models import bicycle_step, point_mass_step, slip_angle, speed_limited_accel
from gridmpc_env.events import EventScript
from gridmpc_env.road import RoadGeometry
from gridmpc_env.tv_model import TVDynamics

EV_COLOR = (40, 90, 220)
"""Thesis blue for the EV (RGB)."""
TV_COLORS = ((220, 50, 50), (255, 150, 30))
"""Thesis red and orange for the TVs, alternating (RGB)."""
SLOW_SPEED = 5.0
"""Below this speed along the road a point-mass vehicle's body turns only as far as its
lateral speed over this speed [m/s] (the velocity course of a crawling car is noise)."""


class RoadFrameVehicle(Vehicle):
    """A highway-env vehicle driven by a road-frame state; subclasses define the model."""

    def __init__(self, road: Road, geometry: RoadGeometry, length: float, width: float) -> None:
        super().__init__(None, np.zeros(2), 0.0, 0.0)  # no road: skip highway-env's lane search
        self.road = road
        self.geometry = geometry
        self.LENGTH = length
        self.WIDTH = width
        self.diagonal = float(np.hypot(length, width))
        self.check_collisions = False  # the env checks EV-TV contact itself

    # --- road-frame view, overridden per model -----------------------------------
    @property
    def s(self) -> float:
        raise NotImplementedError

    @property
    def d(self) -> float:
        raise NotImplementedError

    def road_velocity(self) -> tuple[float, float]:
        """Velocity (v_s, v_d) along and across the road tangent [m/s]."""
        raise NotImplementedError

    @property
    def heading_error(self) -> float:
        """Heading relative to the road tangent, phi [rad]: the course of the velocity, taken
        at no less than SLOW_SPEED along the road, so that a car standing still (a noisy
        LQR creeps at a few cm/s) does not turn its body across the lane."""
        v_s, v_d = self.road_velocity()
        return float(np.arctan2(v_d, max(v_s, SLOW_SPEED))) if v_d else 0.0

    def sync_world(self) -> None:
        """Mirror the road-frame pose into highway-env's position, heading and speed."""
        self.position, self.heading = self.geometry.pose_to_highway(self.s, self.d, self.heading_error)
        v_s, v_d = self.road_velocity()
        self.speed = float(np.hypot(v_s, v_d))
        self.on_state_update()

    def on_state_update(self) -> None:
        lane = self.geometry.lane_index(self.d)
        segment = ("a", "b") if self.s < self.geometry.curve_start else ("b", "c")
        self.lane_index = (*segment, self.geometry.highway_lane_id(lane))
        if self.road is not None:
            self.lane = self.road.network.get_lane(self.lane_index)
            if self.road.record_history:
                self.history.appendleft(self.create_from(self))

    def corners(self) -> np.ndarray:
        """Road-frame corners of the footprint (axis-aligned with the lane), shape (4, 2)."""
        half_l, half_w = self.LENGTH / 2, self.WIDTH / 2
        return np.array([[self.s + sl * half_l, self.d + sw * half_w] for sl in (-1, 1) for sw in (-1, 1)])


class EgoPointMass(RoadFrameVehicle):
    """EV as the linear point mass of eq. 2.1: state [s, v_s, d, v_d], input [a_s, a_d]."""

    def __init__(self, road: Road, geometry: RoadGeometry, config: EgoConfig) -> None:
        super().__init__(road, geometry, config.length, config.width)
        self.config = config
        self.state = np.array([config.s, config.speed, config.d, config.lateral_speed])
        self.control = np.zeros(2)
        self.color = EV_COLOR
        self.sync_world()

    @property
    def s(self) -> float:
        return float(self.state[0])

    @property
    def d(self) -> float:
        return float(self.state[2])

    def road_velocity(self) -> tuple[float, float]:
        return float(self.state[1]), float(self.state[3])

    def act(self, action: np.ndarray | dict | str | None = None) -> None:
        """Hold the physical input [a_s, a_d] [m/s^2] (dict/str actions are not ours)."""
        if isinstance(action, np.ndarray):
            self.control = action.astype(float)

    def step(self, dt: float) -> None:
        a_s = speed_limited_accel(self.control[0], self.state[1], self.config.speed_bounds, dt)
        self.state = point_mass_step(self.state, np.array([a_s, self.control[1]]), dt)
        self.sync_world()


class EgoBicycle(RoadFrameVehicle):
    """EV as the kinematic bicycle, eq. 2.5 / 2.7: state [s, v, d, phi], input [a, delta]."""

    def __init__(self, road: Road, geometry: RoadGeometry, config: EgoConfig) -> None:
        super().__init__(road, geometry, config.length, config.width)
        self.config = config
        self.l_r = self.l_f = config.length / 2  # as highway-env's Vehicle
        self.state = np.array([config.s, config.speed, config.d, config.heading])
        self.control = np.zeros(2)
        self.color = EV_COLOR
        self.sync_world()

    @property
    def s(self) -> float:
        return float(self.state[0])

    @property
    def d(self) -> float:
        return float(self.state[2])

    @property
    def heading_error(self) -> float:
        return float(self.state[3])

    def road_velocity(self) -> tuple[float, float]:
        _, v, _, phi = self.state
        course = phi + slip_angle(self.control[1], self.l_r, self.l_f)
        return float(v * np.cos(course)), float(v * np.sin(course))

    def act(self, action: np.ndarray | dict | str | None = None) -> None:
        """Hold the physical input [a, delta] [m/s^2, rad]."""
        if isinstance(action, np.ndarray):
            self.control = action.astype(float)

    def step(self, dt: float) -> None:
        a = speed_limited_accel(self.control[0], self.state[1], self.config.speed_bounds, dt)
        kappa = float(self.geometry.curvature(self.state[0]))
        self.state = bicycle_step(self.state, np.array([a, self.control[1]]), dt, kappa, self.l_r, self.l_f)
        self.sync_world()


class TargetVehicle(RoadFrameVehicle):
    """A TV (eq. 2.11-2.13): LQR-driven point mass with LK / LC maneuvers and scripted
    events (``brake``, ``lane_change``, ``speed``; :mod:`gridmpc_env.events`).

    The acceleration is decided once per sampling period (the model is discrete at dt)
    and held over the integration sub-steps, like the EV's input. Every event keeps the TV
    within its model's bounds: braking is clipped like any input, and a lane change is the
    LQR's, toward the new lane's centre.
    """

    def __init__(
        self,
        road: Road,
        geometry: RoadGeometry,
        config: TVConfig,
        dynamics: TVDynamics,
        actual_maneuver: str,
        index: int,
        behaviour: TVBehaviourConfig | None = None,
    ) -> None:
        super().__init__(road, geometry, config.length, config.width)
        self.config = config
        self.dynamics = dynamics
        self.index = index
        self.actual_maneuver = actual_maneuver
        self.state = np.array([config.s, config.speed, config.d, config.lateral_speed])
        self.start_lane = geometry.lane_index(config.d)
        self.home_lane = self.start_lane
        """The lane the TV keeps (LK); a ``lane_change`` event moves it."""
        self.lc_lane = self._told_target(self.start_lane)
        self.reference_speed = config.speed if config.reference_speed is None else config.reference_speed
        self.target_speed = self.reference_speed  # what highway-env's IDM / MOBIL assume of other vehicles
        self.accel = np.zeros(2)
        self.behaviour = behaviour if behaviour is not None else TVBehaviourConfig()
        self.aware = self.behaviour.responsible or self.behaviour.interact or config.follow
        """Whether the TV follows and gives way to others (all vehicles if responsible,
        else the other TVs)."""
        self.lc_committed = False
        """Aware TVs: whether the lane change has passed the gap check and begun."""
        self.script = EventScript(config.events)
        self.braking: tuple[float, float] | None = None
        """An active ``brake`` event: (target speed [m/s], deceleration [m/s^2])."""
        self.pending_lane: int | None = None
        """A ``lane_change`` event's target lane, waiting for the gap check (aware TVs)."""
        self.color = TV_COLORS[index % len(TV_COLORS)]
        self.sync_world()

    @property
    def s(self) -> float:
        return float(self.state[0])

    @property
    def d(self) -> float:
        return float(self.state[2])

    def road_velocity(self) -> tuple[float, float]:
        return float(self.state[1]), float(self.state[3])

    def maneuver_at(self, time: float) -> str:
        """Maneuver driven at ``time`` [s]: LK until maneuver_start, then the actual one (an
        aware TV's lane change only once its gap check has passed)."""
        if time < self.config.maneuver_start or (self.aware and not self.lc_committed):
            return "lk"
        return self.actual_maneuver

    def reference(self, maneuver: str) -> np.ndarray:
        """xi_ref of a maneuver: target lane centre and reference speed (s is not tracked)."""
        lane = self.lc_lane if maneuver == "lc" else self.home_lane
        return np.array([self.state[0], self.reference_speed, float(self.geometry.lane_centre(lane)), 0.0])

    def decide(
        self,
        time: float,
        rng: np.random.Generator,
        others: Sequence[RoadFrameVehicle] = (),
        ego: RoadFrameVehicle | None = None,
    ) -> None:
        """Draw the noise and fix the acceleration for the coming sampling period.

        ``others``: every vehicle on the road, for the rules of aware TVs (``tv_rules``);
        ``ego``: the EV, for the events' ``within`` triggers and ``to: ego`` targets.
        """
        rules = self.behaviour
        seen = self._seen(others)
        lane = self._lane_band(self.lc_lane)
        if self.aware and not self.lc_committed and self.actual_maneuver == "lc":
            due = time >= self.config.maneuver_start
            self.lc_committed = due and tv_rules.lane_change_is_safe(self, seen, lane, rules)
        self._run_events(time, ego)
        if self.pending_lane is not None:
            band = self._lane_band(self.pending_lane)
            if not self.aware or tv_rules.lane_change_is_safe(self, seen, band, rules):
                self.home_lane, self.pending_lane = self.pending_lane, None
                self.lc_lane = self._told_target(self.home_lane)
        maneuver = self.maneuver_at(time)
        noise = self.dynamics.sample_noise(rng)
        self.accel = self.dynamics.control(self.state, self.reference(maneuver), noise)
        lower, upper = self.dynamics.input_bounds(self.state)
        if self.braking is not None:
            target, decel = self.braking
            if self.state[1] <= target + 1e-6:
                self.braking = None  # reached: the LQR holds the target speed from here
            else:
                wanted = max(-decel, (target - self.state[1]) / self.dynamics.dt)
                self.accel[0] = float(np.clip(wanted + noise[0], lower[0], upper[0]))
        if self.aware:
            # Follow whatever is ahead in the TV's own body band, and in the target lane
            # once the lane change has begun (IDM, braking within the model's bounds).
            low, high = self.d - self.WIDTH / 2, self.d + self.WIDTH / 2
            if maneuver == "lc":
                low, high = min(low, lane[0]), max(high, lane[1])
            cap = tv_rules.following_cap(self, seen, (low, high), rules)
            self.accel[0] = max(min(self.accel[0], cap), lower[0])

    def _seen(self, others: Sequence[RoadFrameVehicle]) -> Sequence[RoadFrameVehicle]:
        """The vehicles the TV reacts to: all if responsible, the TVs if only aware of them."""
        if self.behaviour.responsible:
            return others
        return [v for v in others if isinstance(v, TargetVehicle)] if self.aware else ()

    def _run_events(self, time: float, ego: RoadFrameVehicle | None) -> None:
        distance = np.inf
        if ego is not None:
            distance = abs(ego.s - self.s) - (ego.LENGTH + self.LENGTH) / 2
        for event in self.script.fire(time, distance):
            if event.kind == "speed":
                self.reference_speed = self.target_speed = float(event.speed or 0.0)
                self.braking = None
            elif event.kind == "brake":
                target = float(event.speed or 0.0)
                decel = -float(self.dynamics.u_min[0]) if event.decel is None else float(event.decel)
                self.braking = (target, decel)
                self.reference_speed = self.target_speed = target
            else:
                self.pending_lane = self._event_lane(event, ego)
                self.actual_maneuver = "lk"  # the scripted lane change replaces the drawn maneuver

    def _event_lane(self, event: EventConfig, ego: RoadFrameVehicle | None) -> int | None:
        """The target lane of a lane_change event now (None: stay)."""
        lanes = self.geometry.lanes
        if event.lane is not None:
            target = event.lane
        elif event.to == "start":
            target = self.start_lane
        elif event.to == "ego":
            target = self.geometry.lane_index(ego.d) if ego is not None else self.home_lane
        else:
            target = self.home_lane + (1 if event.to == "left" else -1)
        return target if 0 <= target < lanes and target != self.home_lane else None

    def _told_target(self, lane: int) -> int:
        """The LC target lane the EV is told of, from ``lane``."""
        target = lc_target_lane(lane, self.config.lc_direction, self.geometry.lanes)
        return target if target is not None else lane

    def _lane_band(self, lane: int) -> tuple[float, float]:
        centre, half = float(self.geometry.lane_centre(lane)), self.geometry.lane_width / 2
        return centre - half, centre + half

    def act(self, action: np.ndarray | dict | str | None = None) -> None:
        """TVs drive themselves; highway-env's ``Road.act`` calls this with no action."""

    def step(self, dt: float) -> None:
        self.state = self.dynamics.step(self.state, self.accel, dt)
        self.sync_world()
