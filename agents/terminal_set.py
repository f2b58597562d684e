"""The FMPC's terminal safe set (thesis 3.3) and the stopping-distance argument behind it.

The thesis ends the failsafe in its lane no faster than the nearest TV ahead (v_N <= v_TV*)
and keeps that speed. That set is out of reach within 2.4 s when the TV is far slower, and
it says nothing about what the EV cannot see. Here the safe state is the standstill of
fail-safe planning (Magdici and Althoff, ITSC 2016; Pek and Althoff, T-RO 2021): the
failsafe ends where the terminal law, braking in the lane at up to b_EV, stops the EV
behind

- every TV ahead that is in the lane the EV ends in, or whose worst-case lateral motion
  may bring it there before the EV has stopped (a cut-in after the horizon), braking at
  its bound during the horizon and after it; and
- a stopped obstacle just beyond the detection range in that lane (a *phantom*): the
  EV's sensors cannot tell that the road there is free;

or ahead of a TV it passes within the horizon. TVs beside or behind the EV (rear behind
its front) are not held against it: a vehicle that overtakes must not cut in on the one it
overtakes (StVO 5(4); the cut-in rule of RSS, Shalev-Shwartz et al. 2017).

For TV i the condition is s_N + D_i(v_N) <= r_i (:meth:`TerminalSets.braking_margin` is
D_i, r_i its worst-case rear less the gap). Their maximum g(v) = max_i D_i(v) - r_i is
bounded from above by lines through its values at a few speeds (raised where g is not
convex), one QP row s_N + c_j v_N <= b_j each: a linear inner approximation of the set.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from agents.ev_model import BicycleModel, PointMassModel
from agents.mpc import Terminal
from agents.settings import PlannerSettings
from gridmpc_env.grid.pipeline import PlannerGrids
from gridmpc_env.observation import TV_COLUMN, TV_FEATURES
from gridmpc_env.vehicles import SLOW_SPEED

TERMINAL_ROWS = 8
"""Speed intervals of the piecewise-linear bound on the stopping condition (QP rows)."""
_SAMPLES = 16
"""Speeds per interval at which a row is checked against g (raised where g lies above)."""
_SPANS = np.arange(TERMINAL_ROWS)[:, None] * _SAMPLES + np.arange(_SAMPLES + 1)


class Obstacles(NamedTuple):
    """What the terminal set holds the EV behind: the observed TVs, then one phantom per lane."""

    rows: np.ndarray
    """TV rows (``obs['tvs']`` layout, :data:`TV_COLUMN`), the phantoms last."""
    s_end: np.ndarray
    """Worst-case (s_min, s_max) of each row's centre at the set's step (NaN: absent) [m]."""
    reach: np.ndarray
    """Worst-case (d_min, d_max) of each row's centre until the EV may have stopped [m]."""
    observed: int
    """How many rows are observed TVs (the rest are phantoms)."""
    overtakers: np.ndarray
    """Rows that have been beside or behind the EV this episode: they may not cut in on it
    (StVO 5(4)), so only their being in the lane counts."""


class TerminalSets:
    """Builds the terminal set of one step for one env and planner configuration."""

    def __init__(self, env, model: PointMassModel | BicycleModel, settings: PlannerSettings, terminal_brake: float):
        self.env = env
        self.geometry = env.geometry
        self.model = model
        self.settings = settings
        self.dt = env.config.dt
        self.terminal_brake = terminal_brake
        """b_EV: the terminal law's deceleration [m/s^2]."""
        self.ego_length, self.ego_width = env.config.ego.length, env.config.ego.width
        kappa, width = float(self.geometry.kappa), float(self.geometry.width)
        self.ev_scale = 1.0 / (1.0 - kappa * width) if isinstance(model, BicycleModel) and kappa > 0 else 1.0
        """The most road-frame s the bicycle covers per metre it drives (1 / (1 - K d) on the
        inside of a curve): its stopping distance in s, which the TVs' (road-frame) model and
        the gaps are counted in. The point mass lives in the road frame already."""
        self.euler_step = 1.0 / env.config.simulation_frequency if isinstance(model, BicycleModel) else 0.0
        """h: the env's explicit Euler sub-step of the bicycle (0 for the point mass, which it
        integrates exactly). Braking at b from v, Euler's s runs ahead of the continuous
        stop by (v - v(t)) h / 2 at the sub-steps, and its stop by up to v h / 2 + b h^2 / 8
        (:meth:`braking_margin`)."""
        self.speed_limit = float(env.config.ego.speed_bounds[1])
        self.range_front = float(env.config.observation.grid.range_front)
        self.range_back = float(env.config.observation.grid.range_back)
        self.plans_unseen = settings.phantoms and env.config.observation.beyond_range == "unknown"
        """Whether the failsafe plans for what may be beyond the detection range (phantoms)."""
        tv = env.tv_dynamics
        self.v_top = float(tv.v_max[0])
        """The TVs' top speed along the road [m/s]."""
        self.b_tv = -float(tv.u_min[0])
        """The TVs' braking bound, noise included [m/s^2]."""
        self.lateral = (float(tv.u_min[1]), float(tv.u_max[1]), float(tv.v_min[1]), float(tv.v_max[1]))
        noise = np.array(env.config.tv_model.observation_noise_bound)
        self.noise_s, self.noise_vs, self.noise_d, self.noise_vd = (float(n) for n in noise[:4])
        """The worst measurement error of a TV's s, v_s, d and v_d [m, m/s, m, m/s]."""
        lanes = self.geometry.lanes
        self._bands: dict[bytes, tuple[float, float]] = {}
        """The last few states' body bands (:meth:`_body_band`)."""
        self._phantoms = np.zeros((lanes, len(TV_FEATURES)))
        """One stopped phantom per lane (its s set per step): in the lane's centre, a car's
        width (at most the lane's), ``phantom_length`` long, keeping its lane."""
        self._phantoms[:, TV_COLUMN["presence"]] = 1.0
        self._phantoms[:, TV_COLUMN["d"]] = [self.geometry.lane_centre(k) for k in range(lanes)]
        self._phantoms[:, TV_COLUMN["length"]] = settings.phantom_length
        self._phantoms[:, TV_COLUMN["width"]] = min(self.ego_width, self.geometry.lane_width)
        self._phantoms[:, TV_COLUMN["p_lk"]] = 1.0

    def rear_phantoms(self, s_now: float) -> np.ndarray:
        """One phantom per lane just behind the detection range at the TVs' top speed: a car
        the EV cannot see yet that may close in on it from behind (fail-safe planning's
        assumption for the rear, Magdici and Althoff, ITSC 2016). For the FMPC's worst case
        only: it counts where the EV's body spans two lanes (a lane change), as a real TV
        behind does. Its row is a measurement, so the worst case adds the measurement error
        (a car counts as seen by its measured centre) and drives it at the TVs' bounds;
        none (0 rows) where the range is known free or ``phantoms`` / ``rear_phantoms`` is off."""
        if not (self.plans_unseen and self.settings.rear_phantoms):
            return self._phantoms[:0]
        phantom = self._phantoms.copy()
        phantom[:, TV_COLUMN["s"]] = s_now - self.range_back
        phantom[:, TV_COLUMN["v_s"]] = self.v_top
        return phantom

    # --- the obstacles -----------------------------------------------------------------------
    def obstacles(self, tvs: np.ndarray, grids: PlannerGrids, offset: int, s_now: float, v_now: float,
                  overtakers: np.ndarray | None = None, lateral: np.ndarray | None = None) -> Obstacles:  # fmt: skip
        """The observed TVs with their worst-case positions at the set's step (from ``grids``
        for an FMPC starting ``offset`` steps from now), and a stopped phantom just beyond the
        detection range in every lane (its rear where an unseen car's may be).

        ``lateral``: the TVs' :meth:`lateral_reach` over :meth:`stop_window` if the caller
        has it already (it depends on the observation alone, not on the grids)."""
        rows = [tvs]
        ends = [s_end(grids, tvs, offset)]
        if self.plans_unseen:
            # A car counts as seen by its measured centre: an unseen one's true centre may be
            # this close (the measurement error), and its rear half its length closer.
            centre = s_now + self.range_front - self.noise_s
            phantom = self._phantoms.astype(tvs.dtype)
            phantom[:, TV_COLUMN["s"]] = centre
            rows.append(phantom)
            ends.append(np.full((len(phantom), 2), centre))
        all_rows = np.concatenate(rows)
        reach = np.repeat(all_rows[:, TV_COLUMN["d"], None].astype(float), 2, axis=1)  # a phantom stays put
        if self.env.config.tv_model.lane_changes == "any":
            reach[: len(tvs)] = self.lateral_reach(tvs, self.stop_window(v_now)) if lateral is None else lateral
        else:
            reach[: len(tvs)] = announced_reach(grids, tvs)
        marked = np.zeros(len(all_rows), dtype=bool)
        if overtakers is not None:
            marked[: len(tvs)] = overtakers
        return Obstacles(all_rows, np.concatenate(ends), reach, len(tvs), marked)

    def stop_window(self, v_now: float) -> float:
        """How long from now the EV may still move: the FMPC's horizon (plus the step it
        starts after), then a stop from the fastest speed it can reach by then [s]."""
        horizon = (self.settings.horizon_fmpc + 1) * self.dt
        v_top = min(v_now + float(self.model.u_max[0]) * horizon, self.speed_limit)
        return horizon + v_top / self.terminal_brake

    def plan_reach(self, rows: np.ndarray, stops_within: float, worst: np.ndarray) -> np.ndarray:
        """:meth:`lateral_reach` for a plan known to stand still ``stops_within`` s from now:
        the reach within that stop and a step more, widened by the most a TV's body can stick
        out across the road beyond its half width (turned by the largest heading its lateral
        speed bound gives it, atan(v_d / SLOW_SPEED) as the env draws it), within ``worst``,
        the reach over any plan (:meth:`stop_window`): it never counts a car the worst case
        leaves out."""
        own = self.lateral_reach(rows, stops_within + self.dt)
        length, width = (rows[:, TV_COLUMN[k]].astype(float) for k in ("length", "width"))
        heading = math.atan(max(abs(self.lateral[2]), abs(self.lateral[3])) / SLOW_SPEED)
        overhang = length / 2 * math.sin(heading) + width / 2 * math.cos(heading) - width / 2
        low, high = np.maximum(own[:, 0] - overhang, worst[:, 0]), np.minimum(own[:, 1] + overhang, worst[:, 1])
        return np.stack([low, high], axis=1)

    def lateral_reach(self, rows: np.ndarray, t: float) -> np.ndarray:
        """(d_min, d_max) every TV centre can reach within t [s] by its lateral acceleration
        and speed bounds from its measured (d, v_d) (measurement error included), on the
        road (NaN for absent rows): the bounded double integrator's extremes, closed form."""
        a_lo, a_hi, v_lo, v_hi = self.lateral
        present = rows[:, TV_COLUMN["presence"]] > 0
        d = rows[:, TV_COLUMN["d"]].astype(float)
        vd = rows[:, TV_COLUMN["v_d"]].astype(float)
        half = rows[:, TV_COLUMN["width"]].astype(float) / 2
        up = d + self.noise_d + _farthest(vd + self.noise_vd, a_hi, v_hi, t)
        down = d - self.noise_d - _farthest(-(vd - self.noise_vd), -a_lo, -v_lo, t)
        road = float(self.geometry.width)
        reach = np.stack([np.maximum(down, half), np.minimum(up, road - half)], axis=1)
        reach[~present] = np.nan
        return reach

    # --- the set -------------------------------------------------------------------------------
    def terminal(
        self, x_start, x_terminal, obstacles: Obstacles, s_now: float | None = None, margin: float = 0.0,
        end_step: int | None = None, exact: bool = False,
    ) -> Terminal:  # fmt: skip
        """The terminal set of the lane ``x_terminal`` lies in, for an FMPC from ``x_start``.

        Args:
            s_now: the EV's s now (the TV rows are now's); default x_start's.
            margin: how much further behind (or ahead of) the TVs the set ends [m].
            end_step: the set's step counted from now (default the FMPC's last).
            exact: ``x_terminal`` is the end of a known sequence (a re-check, no QP): one
                stopping row, the exact condition s_N + max_i (D_i(v_N) - r_i) <= 0 at its
                speed, instead of the rows' linear inner approximation over all speeds.
        """
        offset = 0 if s_now is None else 1  # an FMPC from x_1 ends a step later
        s_now = float(x_start[0]) if s_now is None else s_now
        lane = self.geometry.lane_index(float(x_terminal[2]))
        centre = float(self.geometry.lane_centre(lane))
        band = self._body_band(x_start)
        relevant = self.relevant_ahead(s_now, centre, obstacles, band)
        rows, s_end = obstacles.rows, obstacles.s_end
        gaps = (self.ego_length + rows[:, TV_COLUMN["length"]]) / 2 + self.settings.terminal_gap
        steps = end_step if end_step is not None else self.settings.horizon_fmpc + offset
        v_cap = self.speed_cap(x_start, steps - offset)
        min_s = -np.inf
        if relevant.any():
            nominal = (s_end[:, 0] + s_end[:, 1]) / 2
            reach_lo, reach_hi = self.reachable_s(x_start, self.settings.horizon_fmpc)
            can_pass = reach_hi >= s_end[:, 1] + gaps
            can_stay_behind = reach_lo <= s_end[:, 0] - gaps
            # A branch the EV cannot reach is no choice; between two, the guess decides.
            passing = relevant & can_pass & (~can_stay_behind | (x_terminal[0] > nominal))
            passing[obstacles.observed :] = False  # a phantom stands beyond the reach of a pass
            if passing.any():
                min_s = float(np.max(s_end[passing, 1] + gaps[passing])) + margin
            relevant &= ~passing
        max_speed = v_cap
        if self.settings.terminal_speed_cap:  # the thesis' v_N <= v_TV* (observed TVs only)
            max_speed = min(max_speed, self.speed_of(relevant[: obstacles.observed], rows[: obstacles.observed]))
        rear_rows = np.zeros((0, 2))
        if relevant.any():
            rear = s_end[relevant, 0] - gaps[relevant] - margin
            if exact:
                # The rows' chords move with v_cap and their knots from one step to the next:
                # a failsafe that ended on a row, carried on a step by the terminal law (which
                # keeps it inside the exact set), may lie a few centimetres beyond the next
                # step's rows (rl_hard seed 9040: 0.14 m, an emergency with a certified set).
                v_end = float(x_terminal[1])  # the v_N the rows bound (as Terminal.s_excess)
                bound = float(np.max(self.braking_margin(rows[relevant], steps, v_end) - rear))
                rear_rows = np.array([[0.0, -bound]])  # s_N <= -g(v_N): holds at v_N only
            else:
                rear_rows = self.stopping_rows(rows[relevant], rear, steps, v_cap)
        d_band = (-np.inf, np.inf)  # the thesis' set leaves d_N free
        if self.env.config.tv_model.lane_changes == "any":
            # The EV ends near the lane's centre, so that its body stays inside the band the
            # cut-in test above assumed (width / 2 + cut_in_margin about the centre), within
            # one lane: after the horizon no TV beside it may be blamed on it.
            slack = min(self.settings.cut_in_margin, max((self.geometry.lane_width - self.ego_width) / 2, 0.0))
            d_band = (centre - slack, centre + slack)
        if isinstance(self.model, BicycleModel):
            steering, heading = self.model.steady_steering(float(x_terminal[0]), float(x_terminal[2]))
            return Terminal(max_speed, rear_rows, min_s, steering, heading, d_band)
        return Terminal(max_speed, rear_rows, min_s, 0.0, 0.0, d_band)

    def _body_band(self, x) -> tuple[float, float]:
        """The strip of road (d) the EV's body covers at state x, turned as the model turns it;
        remembered for the last few states (a planner step asks for the same ones again)."""
        key = np.asarray(x, dtype=float).tobytes()
        band = self._bands.get(key)
        if band is None:
            _, half_d = self.model.footprint_half(np.asarray(x, dtype=float)[None], 0.0)
            band = (float(x[2]) - float(half_d[0]), float(x[2]) + float(half_d[0]))
            if len(self._bands) >= 16:
                self._bands.clear()
            self._bands[key] = band
        return band

    def governor(self, x0, x_terminal, obstacles: Obstacles, steps: int, v_ref: float, margin: float) -> float:
        """The SMPC's speed reference (``speed_governor``): the least of
        - the fastest speed from which braking at ``governor_brake`` through ``steps`` ends
          inside the terminal set of the TVs (:meth:`governed_speed`), and
        - the sight-distance speed of the lane ``x_terminal`` is in: one step at it, then
          the terminal law, stops the EV behind the phantom there. The phantom moves on with
          the EV, so this speed can be held for ever without braking (StVO 3(1): stop within
          the distance one can see); a margin for comfort would only slow an empty road."""
        observed = obstacles.rows.copy()
        observed[obstacles.observed :, TV_COLUMN["presence"]] = 0.0  # the TVs alone
        tvs_only = obstacles._replace(rows=observed)
        terminal = self.terminal(x0, x_terminal, tvs_only, None, margin, end_step=steps)
        v = self.governed_speed(x0, terminal, steps, v_ref)
        phantoms = np.flatnonzero(obstacles.rows[obstacles.observed :, TV_COLUMN["presence"]] > 0)
        if phantoms.size:
            row = obstacles.rows[obstacles.observed + phantoms[0]]  # they all stand at the same s
            rear = float(row[TV_COLUMN["s"]]) - float(row[TV_COLUMN["length"]]) / 2
            room = rear - self.ego_length / 2 - self.settings.terminal_gap - margin - float(x0[0])
            b = self.terminal_brake / self.ev_scale
            sight = b * (-self.dt + np.sqrt(self.dt**2 + 2.0 * max(room, 0.0) / b))
            v = min(v, float(sight))
        return v

    def governed_speed(self, x0, terminal: Terminal, steps: int, v_ref: float) -> float:
        """The fastest speed v (up to v_ref) from which braking at ``governor_brake`` through
        ``steps`` ends inside the terminal set's stopping rows: the SMPC's speed reference
        (``speed_governor``). The SMPC then slows down in time for what the FMPC will ask (a
        car that may cut in or brake, the end of what the EV can see), and the FMPC finds a
        failsafe with braking to spare, instead of refusing it step after step. A reference,
        not a constraint: the FMPC still decides."""
        if not len(terminal.rows):
            return v_ref
        speeds = np.linspace(0.0, v_ref, 61)
        brake, horizon = self.settings.governor_brake, steps * self.dt
        t_stop = np.minimum(speeds / brake, horizon) if brake > 0 else np.full_like(speeds, horizon)
        ends = float(x0[0]) + speeds * t_stop - brake * t_stop**2 / 2
        v_end = speeds - brake * t_stop
        inside = np.all(ends[:, None] + terminal.rows[:, 0] * v_end[:, None] <= terminal.rows[:, 1], axis=1)
        return float(speeds[inside].max()) if inside.any() else 0.0

    def stopping_rows(self, rows: np.ndarray, rear: np.ndarray, steps: int, v_cap: float) -> np.ndarray:
        """Rows (c_j, b_j) of s_N + c_j v_N <= b_j that imply s_N + D_i(v_N) <= rear_i for
        every TV i and every v_N in [0, v_cap]: on each of :data:`TERMINAL_ROWS` speed
        intervals the chord of g = max_i D_i - rear_i, raised to the largest excess of g over
        it at :data:`_SAMPLES` speeds (0 where g is convex, as it is for b_EV >= b_TV / 2)."""
        v_tv = np.ascontiguousarray(rows[:, TV_COLUMN["v_s"]], dtype=float)
        b_ev = self.terminal_brake / self.ev_scale
        return _stopping_rows(v_tv, np.ascontiguousarray(rear, dtype=float), int(steps), self.dt, float(v_cap),
                              self.b_tv, b_ev, self.euler_step, self.ev_scale)  # fmt: skip

    def stopping_rows_numpy(self, rows: np.ndarray, rear: np.ndarray, steps: int, v_cap: float) -> np.ndarray:
        """:meth:`stopping_rows` stated in numpy with :meth:`braking_margin`: the compiled
        kernel's reference (the same numbers, tested)."""
        knots = np.linspace(0.0, max(v_cap, 1e-3), TERMINAL_ROWS + 1)
        fine = np.linspace(0.0, knots[-1], TERMINAL_ROWS * _SAMPLES + 1)
        g = np.max(self.braking_margin(rows, steps, fine) - rear[:, None], axis=0)
        g_knots = g[::_SAMPLES]
        slope = np.diff(g_knots) / np.diff(knots)
        intercept = g_knots[:-1] - slope * knots[:-1]
        spans = _SPANS  # the samples of each interval, its knots included
        excess = np.maximum(np.max(g[spans] - (slope[:, None] * fine[spans] + intercept[:, None]), axis=1), 0.0)
        return np.stack([slope, -(intercept + excess)], axis=1)

    def speed_cap(self, x_start, steps: int) -> float:
        """The fastest the EV can be after ``steps`` from x_start (the rows hold up to it) [m/s]."""
        v = float(self.model.speed(x_start)) + float(self.model.u_max[0]) * steps * self.dt
        return float(min(v, float(self.model.x_max[1]), self.speed_limit)) + 0.5

    def braking_margin(self, rows: np.ndarray, steps: int, v_end) -> np.ndarray:
        """The gap D_i(v) the terminal law may lose behind each TV row i from an EV terminal
        speed v, when the TV brakes as hard as its model allows, during the horizon and after
        it [m]; ``v_end`` a scalar (shape (n,)) or an array of speeds (shape (n, n_v)).

        The TV's worst-case position at the horizon's end (``s_end``) has it braking at its
        bound b_TV through the horizon, so it is then as slow as w = v_TV - b_TV T. From
        there the terminal law brakes at b_EV to a standstill: the classic safe-distance
        argument, case by case in the code, plus what the env's Euler sub-steps add to the
        bicycle's braking (:func:`_euler_excess`; without it the terminal law carried a
        stored failsafe's end a few centimetres out of the set each step: rl_hard
        development seed 921000, braking). D(0) = 0 for the point mass (b h^2 / 8 for the
        bicycle).
        """
        b_tv, b_ev = self.b_tv, self.terminal_brake / self.ev_scale  # the EV's braking in s-units
        v_now = np.maximum(rows[:, TV_COLUMN["v_s"]].astype(float), 0.0)
        w = np.maximum(v_now - b_tv * steps * self.dt, 0.0)  # the TV's slowest speed then
        v = np.maximum(np.asarray(v_end, dtype=float), 0.0)
        if v.ndim:
            w = w[:, None]
        euler = self.ev_scale * _euler_excess(v, self.terminal_brake, self.euler_step)  # in s-units
        return self._continuous_margin(v, w, b_tv, b_ev) + euler

    @staticmethod
    def _continuous_margin(v: np.ndarray, w: np.ndarray, b_tv: float, b_ev: float) -> np.ndarray:
        """:meth:`braking_margin` for an EV that brakes in continuous time."""
        with np.errstate(divide="ignore", invalid="ignore"):
            stops = v**2 / (2.0 * b_ev) - (w**2 / (2.0 * b_tv) if b_tv > 0 else 0.0 * w)
            if b_ev > b_tv:
                # Faster EV: the gap shrinks until the speeds meet, at t* = (v - w) / (b_EV - b_TV),
                # or, if the TV stops before t*, until the EV stops. A slower EV is never caught.
                closing = v - w
                meets = closing * b_tv / (b_ev - b_tv) <= w
                lost = np.where(meets, closing**2 / (2.0 * (b_ev - b_tv)), stops)
                return np.where(closing > 0, np.maximum(lost, 0.0), 0.0)
            # b_EV <= b_TV: the EV, braking from the start, loses at most the difference of the
            # stopping distances when it is faster; when slower, the TV stops behind where the
            # EV would, or the gap shrinks until the TV stops: again the difference, if positive.
            return np.maximum(stops, 0.0)

    def reachable_s(self, x, n: int) -> tuple[float, float]:
        """Smallest and largest s the EV can reach in n steps (full braking / acceleration)."""
        t = n * self.dt
        v = float(self.model.speed(x))
        v_max = float(self.model.x_max[1])
        a_lo, a_hi = float(self.model.u_min[0]), float(self.model.u_max[0])
        t_stop = min(t, v / -a_lo)
        lo = x[0] + v * t_stop + 0.5 * a_lo * t_stop**2
        t_top = min(t, max(v_max - v, 0.0) / a_hi)
        hi = x[0] + v * t_top + 0.5 * a_hi * t_top**2 + v_max * (t - t_top) if v < v_max else x[0] + v * t
        return float(lo), float(hi)

    def relevant_ahead(
        self, s_now: float, centre: float, obstacles: Obstacles, ev_band: tuple[float, float] | None = None
    ) -> np.ndarray:
        """Rows the EV must end behind (or ahead of): ahead of the EV by centre and in the lane
        at ``centre`` now, or ahead of its front (rear beyond it, measurement error included)
        and able to reach an EV at that lane's centre before it has stopped (``reach``).

        What the set assumes of the others (``tv_behaviour.responsible`` in the env is more):
        TVs behind or beside the EV do not cut in ahead of it; a TV ahead may, at any time its
        lateral bounds allow, and then brake at its bound. One that has overtaken the EV
        (``obstacles.overtakers``) counts only if its body (turned: :meth:`half_across`) is in
        the EV's band already (``ev_band``, the road strip the EV's body covers now): it does
        not cut in then, it is there, as when the EV moves over from the lane beside it (the
        monitor's rule).
        """
        rows = obstacles.rows
        if rows.dtype != np.float32 or type(s_now) is not float:  # the kernel states the float32 rounding
            return self.relevant_ahead_numpy(s_now, centre, obstacles, ev_band)
        f32 = np.float32
        band = (f32(0.0), f32(0.0), False) if ev_band is None else (f32(ev_band[0]), f32(ev_band[1]), True)
        return _relevant_ahead(
            rows, obstacles.reach, obstacles.overtakers, f32(centre), float(centre), f32(self.geometry.lane_width / 2),
            f32(self.noise_d), f32(s_now), self.ego_width / 2 + self.settings.cut_in_margin, *band,
            f32(self.noise_s), f32(self.settings.beside_margin), f32(s_now + self.ego_length / 2),
            self.half_across(rows) if ev_band is not None and obstacles.overtakers.any() else rows[:, 0],  # else unread
        )  # fmt: skip

    def relevant_ahead_numpy(
        self, s_now: float, centre: float, obstacles: Obstacles, ev_band: tuple[float, float] | None = None
    ) -> np.ndarray:
        """:meth:`relevant_ahead` in numpy: the compiled kernel's reference (the same masks, tested)."""
        rows, reach = obstacles.rows, obstacles.reach
        present = rows[:, TV_COLUMN["presence"]] > 0
        half_tv = rows[:, TV_COLUMN["width"]] / 2
        s, d = rows[:, TV_COLUMN["s"]], rows[:, TV_COLUMN["d"]]
        lane_width = self.geometry.lane_width
        in_lane = present & (np.abs(d - centre) < lane_width / 2 + half_tv + self.noise_d) & (s > s_now)
        body = self.ego_width / 2 + self.settings.cut_in_margin
        with np.errstate(invalid="ignore"):
            may_cut_in = (reach[:, 0] - half_tv < centre + body) & (reach[:, 1] + half_tv > centre - body)
        held = ~obstacles.overtakers
        if ev_band is not None:
            across = self.half_across(rows)
            held |= (d + across + self.noise_d > ev_band[0]) & (d - across - self.noise_d < ev_band[1])
        ahead = self.ahead_of_front(rows, s_now) & held
        return in_lane | (present & may_cut_in & ahead)

    def half_across(self, rows: np.ndarray) -> np.ndarray:
        """How far each row's body reaches across the road from its centre (rows' dtype):
        turned by its heading, atan(|v_d| / v_s) as the env turns a body (the along-road
        speed no less than SLOW_SPEED), measurement error included; a car in mid lane change
        sticks out beyond its half width (rl_hard seed 9010: 1.30 m, not 1.00, for a car at
        3.2 m/s moving over at 0.61 m/s)."""
        length, width = (rows[:, TV_COLUMN[k]] for k in ("length", "width"))
        v_s = np.maximum(rows[:, TV_COLUMN["v_s"]] - self.noise_vs, SLOW_SPEED)
        heading = np.arctan((np.abs(rows[:, TV_COLUMN["v_d"]]) + self.noise_vd) / v_s)
        return (length / 2 * np.sin(heading) + width / 2 * np.cos(heading)).astype(rows.dtype)

    def ahead_of_front(self, rows: np.ndarray, s_now: float) -> np.ndarray:
        """Rows whose rear may be ahead of the EV's front now (measurement error and
        ``beside_margin`` included: when in doubt, ahead). The others are beside or behind
        the EV: they may not cut in ahead of it."""
        rear = rows[:, TV_COLUMN["s"]] - rows[:, TV_COLUMN["length"]] / 2 + self.noise_s + self.settings.beside_margin
        return rear > s_now + self.ego_length / 2

    def speed_of(self, relevant: np.ndarray, rows: np.ndarray) -> float:
        if not relevant.any():
            return self.speed_limit
        return float(max(rows[relevant, TV_COLUMN["v_s"]].min(), 0.0))


def _farthest(v0: np.ndarray, accel: float, v_max: float, t: float) -> np.ndarray:
    """How far a double integrator from speed v0 gets in t accelerating at ``accel`` up to
    ``v_max`` (both >= 0; v0 above v_max decelerates to it at once: a conservative cap)."""
    v0 = np.minimum(v0, v_max)
    if accel <= 0:
        return np.maximum(v0, 0.0) * t if v_max > 0 else np.zeros_like(v0)
    t_top = np.clip((v_max - v0) / accel, 0.0, t)
    return v0 * t_top + 0.5 * accel * t_top**2 + v_max * (t - t_top)


def announced_reach(grids: PlannerGrids, tvs: np.ndarray) -> np.ndarray:
    """(d_min, d_max) of every TV centre over the horizon under its announced maneuvers (the
    worst-case boxes of thesis eq. 3.14; what the thesis' terminal set may look at), NaN for
    absent slots. A lane change that ends after the horizon is not in it: the thesis'
    Assumption 5, which only TVs that follow their maneuvers (the presets') make true."""
    reach = np.full((len(tvs), 2), np.nan)
    present = np.flatnonzero(tvs[:, TV_COLUMN["presence"]] > 0)
    if present.size:
        reach[present, 0] = grids.boxes[:, :, 1, 0].min(axis=1)
        reach[present, 1] = grids.boxes[:, :, 1, 1].max(axis=1)
    return reach


def s_end(grids: PlannerGrids, tvs: np.ndarray, offset: int) -> np.ndarray:
    """Worst-case (s_min, s_max) of every TV slot at the FMPC's last step (NaN for absent)."""
    out = np.full((len(tvs), 2), np.nan)
    present = np.flatnonzero(tvs[:, TV_COLUMN["presence"]] > 0)
    if present.size:
        n_f = grids.worst.shape[0]
        out[present] = grids.boxes[:, offset + n_f, 0, :]
    return out


@njit(cache=True)
def _relevant_ahead(rows, reach, overtakers, centre32, centre, lane_half, noise_d, s_now, body, band_lo, band_hi,
                    has_band, noise_s, beside, front, across):  # fmt: skip
    """TerminalSets.relevant_ahead_numpy as one loop, in its float32 arithmetic: the rows are
    float32, and numpy rounds a Python float meeting them to float32 first (NEP 50), so the
    float32 scalars here are those roundings; ``reach`` is float64 and so is what meets it."""
    n = rows.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    two = np.float32(2.0)
    for i in range(n):
        present = rows[i, _PRESENCE] > 0
        if not present:
            continue
        half_tv = rows[i, _WIDTH] / two
        s, d = rows[i, _S], rows[i, _D]
        if abs(d - centre32) < lane_half + half_tv + noise_d and s > s_now:
            out[i] = True  # in the lane, ahead of the EV's centre
            continue
        may_cut_in = (reach[i, 0] - np.float64(half_tv) < centre + body) and (
            reach[i, 1] + np.float64(half_tv) > centre - body
        )
        held = not overtakers[i]
        if has_band:
            held = held or (d + across[i] + noise_d > band_lo and d - across[i] - noise_d < band_hi)
        ahead = rows[i, _S] - rows[i, _LENGTH] / two + noise_s + beside > front
        out[i] = may_cut_in and ahead and held
    return out


_PRESENCE, _S, _D, _WIDTH, _LENGTH = (TV_COLUMN[k] for k in ("presence", "s", "d", "width", "length"))


@njit(cache=True)
def _linspace(stop: float, num: int) -> np.ndarray:
    """np.linspace(0, stop, num), the same floats: i * (stop / (num - 1)), the last one stop."""
    step = stop / (num - 1)
    out = np.empty(num)
    for i in range(num):
        out[i] = i * step + 0.0
    out[num - 1] = stop
    return out


@njit(cache=True)
def _margin(v: float, w: float, b_tv: float, b_ev: float, h: float, scale: float) -> float:
    """TerminalSets.braking_margin for one TV speed w after the horizon and one EV speed v."""
    v = max(v, 0.0)
    excess = scale * _euler_excess(v, b_ev * scale, h)
    stops = v**2 / (2.0 * b_ev) - (w**2 / (2.0 * b_tv) if b_tv > 0 else 0.0 * w)
    if b_ev > b_tv:
        closing = v - w
        meets = closing * b_tv / (b_ev - b_tv) <= w
        lost = closing**2 / (2.0 * (b_ev - b_tv)) if meets else stops
        return (max(lost, 0.0) if closing > 0 else 0.0) + excess
    return max(stops, 0.0) + excess


@njit(cache=True)
def _euler_excess(v, b: float, h: float):
    """How much further than the continuous law an EV braking at b from v may get, integrated
    by explicit Euler sub-steps of h (the env's bicycle): its s leads the continuous one by
    (v - v(t)) h / 2 at every sub-step, and it stops at most v h / 2 + b h^2 / 8 further (the
    last, speed-limited sub-step; tested against the env's own step). Linear in v, so D stays
    convex and the stopping rows' chords stay above it; the constant (4 mm at b = 8 m/s^2,
    h = 1/15 s) holds a standing EV that much further back."""
    return v * h / 2.0 + b * h * h / 8.0


@njit(cache=True)
def _stopping_rows(v_tv: np.ndarray, rear: np.ndarray, steps: int, dt: float, v_cap: float, b_tv: float,
                   b_ev: float, h: float, scale: float) -> np.ndarray:  # fmt: skip
    """TerminalSets.stopping_rows_numpy as one loop."""
    knots = _linspace(max(v_cap, 1e-3), TERMINAL_ROWS + 1)
    n_fine = TERMINAL_ROWS * _SAMPLES + 1
    fine = _linspace(knots[-1], n_fine)
    g = np.full(n_fine, -np.inf)
    for i in range(v_tv.shape[0]):
        w = max(max(v_tv[i], 0.0) - b_tv * steps * dt, 0.0)  # the TV's slowest speed then
        for k in range(n_fine):
            g[k] = max(g[k], _margin(fine[k], w, b_tv, b_ev, h, scale) - rear[i])
    out = np.empty((TERMINAL_ROWS, 2))
    for j in range(TERMINAL_ROWS):
        g0, g1 = g[j * _SAMPLES], g[(j + 1) * _SAMPLES]
        slope = (g1 - g0) / (knots[j + 1] - knots[j])
        intercept = g0 - slope * knots[j]
        excess = -np.inf
        for k in range(j * _SAMPLES, (j + 1) * _SAMPLES + 1):
            excess = max(excess, g[k] - (slope * fine[k] + intercept))
        out[j, 0], out[j, 1] = slope, -(intercept + max(excess, 0.0))
    return out
