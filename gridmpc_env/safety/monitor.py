"""The independent safety monitor: does the fallback an agent has committed to keep the EV
out of every collision it would be blamed for?

It runs on the simulator's side and shares no code with the planner's grid or MPCs: it
reads the EV's and every TV's true state (seen by the EV or not), the bounds the
simulated TVs really obey, and the agent's fallback (:class:`Fallback`: the inputs it
would apply from this step on if it got no new plan, then its terminal law: brake at
``brake`` in its lane to a standstill). An agent without one is checked with full
braking in its lane from its next state (:meth:`Fallback.braking`).

The check, at every integration sub-step of the fallback until the EV stands still (a
stopped EV is never at fault):

1. The EV's path: the fallback driven through the env's own EV dynamics
   (:mod:`gridmpc_env.ev_models`), the terminal law with a lane-holding control of the
   monitor's own (:func:`hold_lane`).
2. Every TV's worst-case reachable set, in closed form (:mod:`gridmpc_env.safety.reach`):
   interval bounds of its position and speed along and across the road in continuous time
   from its true state, with the TV's acceleration, speed and lateral-speed bounds; on the
   road; its body the rectangle turned by the largest heading its lateral speed allows.
3. What the EV is held responsible for, after the at-fault rule of
   :mod:`gridmpc_env.safety.contact` and the legal-behaviour occupancy of SPOT (Koschi and
   Althoff, IV 2017: vehicles do not change lanes into another vehicle):
   - *front*: a TV may enter the EV's lateral band (the road strip its body covers) only
     with its rear ahead of the EV's front, at any time its lateral reach allows, and with
     the least speed at which it can be there (exact for the bounded point mass). After
     entering it may brake at its bound, and it stays in the band as long as its lateral
     reach never misses the band. The EV violates if its front passes the smallest
     rear such a TV can have while the TV may still be in the band. A TV ahead in the
     band, a stopped car beyond the sensor range, and a TV ahead in another lane that may
     move in just in front of the EV all count. A TV that is beside or behind the EV (its rear behind
     the EV's front), or that the EV has surely passed, may not cut in ahead of it: it would
     cut in on the vehicle it overtakes (StVO 5(4); RSS's cut-in rule). The monitor
     remembers such TVs over the episode (:attr:`SafetyMonitor.overtakers`): one that has
     overtaken the EV may cut in only at a distance that does not make it brake, so it is
     held against the EV once it is in the EV's band, not for a cut-in to come.
   - cut out: the space a TV could only reach by driving into the EV's rear, or into its
     side while the EV holds its lane (its body within one lane).
   - *side*: while the fallback's body spans two lanes (a lane change), any TV whose
     reachable body may touch the EV's body counts (the interval bounds cannot tell a
     contact from the side from one from behind there, so both count).

Sampling at the simulator's sub-steps is what the env's own collision check does.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from gridmpc_env.ev_models import bicycle_step, point_mass_step, speed_limited_accel
from gridmpc_env.safety import reach
from gridmpc_env.safety.contact import STOPPED_SPEED, spans_lanes
from gridmpc_env.safety.fallback_path import fallback_path
from gridmpc_env.vehicles import SLOW_SPEED

MAX_TIME = 60.0
"""Longest fallback the monitor follows past its inputs [s] (a stop takes far less)."""
HOLD_LANE_GAINS = (0.36, 1.2)
"""Lateral PD of the point mass's terminal law, position [1/s^2] and speed [1/s]: a
critically damped 0.6 rad/s mode, gentle enough to stay in its lane."""
HOLD_LANE_TIMES = (0.5, 5.0)
"""Bicycle terminal law: heading error closed in [s], lateral offset closed in [s]."""


class Fallback(NamedTuple):
    """What an agent does if it gets no new plan: ``inputs`` (physical, (m, 2); the first
    is the one applied now), then its terminal law: brake at ``brake`` [m/s^2] in its lane
    to a standstill."""

    inputs: np.ndarray
    brake: float

    @classmethod
    def braking(cls, action: np.ndarray | None, brake: float) -> Fallback:
        """Full braking in the lane from the state ``action`` (applied now) leads to; from
        now if ``action`` is None."""
        inputs = np.zeros((0, 2)) if action is None else np.asarray(action, dtype=float).reshape(1, 2)
        return cls(inputs, brake)


class Verdict(NamedTuple):
    safe: bool
    tv: int = -1
    """Index of the first TV the fallback may be blamed for hitting (-1 if safe)."""
    time: float = math.nan
    """When, counted from now along the fallback [s]."""
    kind: str = ""
    """``front`` or ``side`` (see the module docstring)."""
    seen: bool = False
    """Whether that TV is inside the EV's detection range now."""
    gap: float = math.nan
    """Its bumper gap along the road now (negative: behind the EV) [m]."""
    tv_speed: float = math.nan
    """Its speed now [m/s]."""


class EVPath(NamedTuple):
    """The EV along the fallback at t = 0 and every sub-step after."""

    t: np.ndarray
    s: np.ndarray
    d: np.ndarray
    front: np.ndarray
    rear: np.ndarray
    half_d: np.ndarray
    spans: np.ndarray
    """The body spans two lanes."""


class SafetyMonitor:
    """The monitor of one env (``gridmpc-highway-v0``); :meth:`check` at any time."""

    def __init__(self, env) -> None:  # the env, duck-typed: this module must not import it
        self.env = env
        cfg = env.config
        self.dt_sub = 1.0 / cfg.simulation_frequency
        self.substeps = cfg.substeps
        self.geometry = env.geometry
        tv = env.actual_tv_dynamics
        self.long = (float(tv.u_min[0]), float(tv.u_max[0]), float(tv.v_min[0]), float(tv.v_max[0]))
        self.lat = (float(tv.u_min[1]), float(tv.u_max[1]), float(tv.v_min[1]), float(tv.v_max[1]))
        kappa, width = float(self.geometry.kappa), float(self.geometry.width)
        scales = (1.0, 1.0 / (1.0 - kappa * width))  # s-units per metre: 1 / (1 - K d), on the road
        self.scale = (min(scales), max(scales))
        self.overtakers: set[int] = set()
        """TVs whose rear has been behind the EV's front at a check of this episode: they have
        overtaken the EV or may, and may not cut in on it (StVO 5(4)) until they are in its lane."""

    # --- the check -------------------------------------------------------------------------
    def check(self, fallback: Fallback) -> Verdict:
        """Whether ``fallback`` from the current true state is safe by the rule above."""
        tvs = self.env.tvs
        if not tvs:
            return Verdict(True)
        path = self.rollout(fallback)
        states = np.array([tv.state for tv in tvs], dtype=float)
        sizes = np.array([[tv.LENGTH, tv.WIDTH] for tv in tvs], dtype=float)
        bad = self._violations(path, states, sizes)  # (n_tv, K + 1, front / side)
        rear_now = states[:, 0] - sizes[:, 0] / 2 * self.scale[0]  # surely behind: its rear at the most ahead
        self.overtakers.update(int(i) for i in np.flatnonzero(rear_now < path.front[0]))
        if not bad.any():
            return Verdict(True)
        first = int(np.argmax(bad.any(axis=(0, 2))))
        index = int(np.flatnonzero(bad[:, first, 0] | bad[:, first, 1])[0])
        kind = "front" if bad[index, first, 0] else "side"
        ego = self.env.ego
        gap = float(states[index, 0] - ego.s)
        gap = math.copysign(max(abs(gap) - (sizes[index, 0] + ego.LENGTH) / 2, 0.0), gap)
        seen = bool(self.env.observer.in_range(ego, states[index : index + 1])[0])
        return Verdict(False, index, float(path.t[first]), kind, seen, gap, float(states[index, 1]))

    # --- the EV ----------------------------------------------------------------------------
    def rollout(self, fallback: Fallback) -> EVPath:
        """The EV's body along ``fallback`` with the env's own dynamics, until it stops: the
        compiled :func:`fallback_path` of :meth:`rollout_reference`'s loop."""
        cfg = self.env.config
        ego_cfg, geometry = cfg.ego, self.geometry
        states = fallback_path(
            np.array(self.env.ego.state, dtype=float), np.asarray(fallback.inputs, dtype=float).reshape(-1, 2),
            float(fallback.brake), ego_cfg.model == "bicycle", float(cfg.dt), float(self.dt_sub), int(self.substeps),
            MAX_TIME, STOPPED_SPEED, np.array(ego_cfg.speed_bounds, dtype=float),
            np.array(ego_cfg.lateral_accel, dtype=float), np.array(ego_cfg.steering, dtype=float),
            float(ego_cfg.length), float(geometry.kappa), float(geometry.curve_start), float(geometry.lane_width),
            int(geometry.lanes), np.array(HOLD_LANE_GAINS), np.array(HOLD_LANE_TIMES),
        )  # fmt: skip
        return self._bodies(states)

    def rollout_reference(self, fallback: Fallback) -> EVPath:
        """The EV's body along ``fallback`` with the env's own dynamics, until it stops."""
        ego_cfg = self.env.config.ego
        x = np.array(self.env.ego.state, dtype=float)
        bicycle = ego_cfg.model == "bicycle"
        states = [x]
        t_end = len(fallback.inputs) * self.env.config.dt + MAX_TIME
        k = 0
        while True:
            if k < len(fallback.inputs):
                u = np.asarray(fallback.inputs[k], dtype=float)
            elif x[1] <= STOPPED_SPEED or k * self.env.config.dt >= t_end:
                break
            else:
                u = np.array([-fallback.brake, hold_lane(x, ego_cfg, self.geometry)])
            for _ in range(self.substeps):
                x = self._step(x, u, bicycle)
                states.append(x)
            k += 1
        return self._bodies(np.array(states))

    def _step(self, x: np.ndarray, u: np.ndarray, bicycle: bool) -> np.ndarray:
        """One sub-step as the env integrates the EV (``EgoPointMass`` / ``EgoBicycle``)."""
        cfg = self.env.config.ego
        accel = speed_limited_accel(float(u[0]), float(x[1]), cfg.speed_bounds, self.dt_sub)
        if not bicycle:
            return point_mass_step(x, np.array([accel, float(u[1])]), self.dt_sub)
        kappa = float(self.geometry.curvature(float(x[0])))
        half = cfg.length / 2
        return bicycle_step(x, np.array([accel, float(u[1])]), self.dt_sub, kappa, half, half)

    def _bodies(self, states: np.ndarray) -> EVPath:
        """The EV's body along the road at each state: its front and rear along s, its half
        width across the road (the rectangle turned by its heading), whether it spans lanes."""
        cfg = self.env.config.ego
        s, d = states[:, 0], states[:, 2]
        if cfg.model == "bicycle":
            phi = states[:, 3]
        else:  # the point mass's body follows its velocity (RoadFrameVehicle.heading_error)
            phi = np.where(states[:, 3] != 0.0, np.arctan2(states[:, 3], np.maximum(states[:, 1], SLOW_SPEED)), 0.0)
        c, sn = np.abs(np.cos(phi)), np.abs(np.sin(phi))
        scale = 1.0 / (1.0 - np.asarray(self.geometry.curvature(s)) * d)  # s-units per metre
        half_s = (cfg.length / 2 * c + cfg.width / 2 * sn) * scale
        half_d = cfg.length / 2 * sn + cfg.width / 2 * c
        spans = spans_lanes(d, half_d, self.geometry.lane_width)
        t = np.arange(len(s)) * self.dt_sub
        return EVPath(t, s, d, s + half_s, s - half_s, half_d, spans)

    # --- the TVs ---------------------------------------------------------------------------
    def _violations(self, path: EVPath, states: np.ndarray, sizes: np.ndarray) -> np.ndarray:
        """(n_tv, K + 1, 2): front / side violations per TV and sample."""
        t = path.t[None, :]
        s0, vs0, d0, vd0 = (states[:, i : i + 1] for i in range(4))
        s_lo, s_hi, v_lo, _ = reach.bounds(s0, vs0, t, *self.long)
        d_lo, d_hi, vd_lo, vd_hi = reach.bounds(d0, vd0, t, *self.lat)
        length, width = sizes[:, :1], sizes[:, 1:]
        road = float(self.geometry.width)
        d_lo, d_hi = np.maximum(d_lo, width / 2), np.minimum(d_hi, road - width / 2)  # TVs stay on the road
        theta = np.arctan(np.maximum(np.abs(vd_lo), np.abs(vd_hi)) / np.maximum(v_lo, SLOW_SPEED))
        half_s_min = length / 2 * self.scale[0]
        half_s_max = (length / 2 * np.cos(theta) + width / 2 * np.sin(theta)) * self.scale[1]
        half_d = length / 2 * np.sin(theta) + width / 2 * np.cos(theta)
        band_lo, band_hi = path.d - path.half_d, path.d + path.half_d
        lateral = (d_hi + half_d > band_lo) & (d_lo - half_d < band_hi)
        rear_lo, rear_hi = s_lo - half_s_max, s_hi - half_s_min
        touch = lateral & (s_hi + half_s_max > path.rear) & (rear_lo < path.front)
        bad = np.zeros((*lateral.shape, 2), dtype=bool)
        bad[..., 1] = touch & path.spans
        for i in np.flatnonzero((lateral & (rear_lo < path.front)).any(axis=1)):
            overtaker = i in self.overtakers  # held against the EV only while in its band from now on
            bad[i, :, 0] = self._front(path, states[i], half_s_min[i, 0], lateral[i], rear_lo[i], rear_hi[i],
                                       overtaker)  # fmt: skip
        return bad

    def _front(self, path: EVPath, state: np.ndarray, half_s: float, lateral: np.ndarray, rear_lo: np.ndarray,
               rear_hi: np.ndarray, overtaker: bool = False) -> np.ndarray:  # fmt: skip
        """Samples at which the EV's front may pass the rear of a TV that entered its band
        legally (rear ahead of the EV's front, at its least speed there), then braked."""
        a_lo, a_hi, v_min, v_max = self.long
        # Only a TV that may have stayed ahead of the EV's front all along may cut in: one the
        # EV has surely passed, or that was beside or behind it, would cut in on a vehicle it
        # overtakes (StVO 5(4); the cut-in rule of RSS, Shalev-Shwartz et al. 2017).
        ahead_so_far = np.logical_and.accumulate(rear_hi >= path.front)
        entry = lateral & ahead_so_far
        if overtaker:  # one that overtook the EV counts only if it is in its band already
            entry[1:] = False
        if not entry.any():
            return np.zeros_like(lateral)
        at = np.flatnonzero(entry)
        rear_in = np.maximum(rear_lo[at], path.front[at])
        speed_in = reach.least_speed_at(state[0], state[1], path.t[at], rear_in + half_s, a_lo, a_hi, v_min, v_max)
        ok = np.isfinite(speed_in)
        at, rear_in, speed_in = at[ok], rear_in[ok], speed_in[ok]
        since = path.t[None, :] - path.t[at, None]  # (entries, samples)
        braked, _ = reach.drive(speed_in[:, None], a_lo, v_min, np.maximum(since, 0.0))
        # An entry holds while the TV may stay in the band without a break: where its lateral
        # reach misses the band (the EV moved away), it is out, and must enter anew.
        run = np.cumsum(~lateral)
        holds = (since >= 0.0) & (run[at][:, None] == run[None, :])
        rear = np.where(holds, rear_in[:, None] + braked, np.inf)
        lowest = rear.min(axis=0) if at.size else np.full(path.t.shape, np.inf)
        return lateral & (lowest < path.front - 1e-6)


def hold_lane(x: np.ndarray, ego_cfg, geometry) -> float:
    """The monitor's lane-holding input for the terminal law: toward the centre of the lane
    the EV is in (a_d for the point mass, steering for the bicycle), within the bounds."""
    centre = float(geometry.lane_centre(geometry.lane_index(float(x[2]))))
    if ego_cfg.model != "bicycle":
        kp, kv = HOLD_LANE_GAINS
        a_d = -kp * (float(x[2]) - centre) - kv * float(x[3])
        return float(np.clip(a_d, *ego_cfg.lateral_accel))
    s, v, d, phi = (float(value) for value in x)
    half = ego_cfg.length / 2
    kappa = float(geometry.curvature(s))
    # The steering that follows the lane (course along it, phi_dot = 0: sin(beta) = l_r K / (1 - K d)).
    beta = math.asin(max(-1.0, min(1.0, half * kappa / (1.0 - kappa * d))))
    tau_phi, tau_d = HOLD_LANE_TIMES
    speed = max(v, 1.0)
    # The course phi + beta closes the offset in tau_d; the heading follows in tau_phi, through
    # phi_dot ~ v (beta - beta_lane) / l_r about the lane-following slip.
    phi_wanted = -beta - (d - centre) / (speed * tau_d)
    beta_wanted = beta + (phi_wanted - phi) * half / (speed * tau_phi)
    delta = math.atan(2.0 * math.tan(max(-0.5, min(0.5, beta_wanted))))  # beta = atan(tan(delta) / 2), eq. 2.7e
    return float(np.clip(delta, *ego_cfg.steering))
