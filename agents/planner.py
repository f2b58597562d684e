"""The grid-based SMPC, alone or guarded by the FMPC (thesis Fig. 3.16).

Composition, not inheritance (STYLE.md 7): :class:`GridMPCAgent` owns the grid
pipeline, the lane policy, one SMPC and (for ``smpc_fmpc``) one FMPC, and decides per
step which input to apply:

1. solve the SMPC on the POG/BOG regions;
2. if feasible, predict x_1 = f(x_0, u_SMPC(0)) and solve the FMPC from x_1 on the
   worst-case regions, ending in the terminal safe set;
3. if both are feasible, apply u_SMPC(0) and store the FMPC sequence as the failsafe;
   otherwise apply the stored failsafe's next input and shift it; past its end, apply
   the terminal control law (keep the lane, brake to the terminal speed).

Additions to the thesis, all keeping its guarantee (an applied input always has a
failsafe behind it); README "Beyond the thesis" gives the reasons:
- the terminal set keeps the stopping gap of a TV braking at its bound, as one QP row in
  the terminal speed (``_terminal``, ``_braking_margin``);
- the FMPC that certifies u_SMPC(0) ends ``acceptance_margin`` inside that set;
- a refused step re-plans the failsafe by an FMPC from x_0 (``replan_failsafe``): its
  first input is applied and the rest stored;
- optionally (highway-env's traffic) the SMPC's end can still stop behind the TVs ahead
  (``smpc_rear_bound``), and an infeasible lane change waits (``keep_lane_retry``).

At the first step an FMPC from x_0 provides the initial failsafe (Assumptions 3 / 6).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any, Literal

import numpy as np

from agents.ev_model import BicycleModel, cruise, make_model
from agents.lane_policy import ReferenceLanePolicy
from agents.mpc import GridMPC, MPCSolution, Terminal
from agents.settings import PlannerSettings
from gridmpc_env.env import GridMPCHighwayEnv
from gridmpc_env.grid.pipeline import GridPipeline, PlannerGrids
from gridmpc_env.grid.region import Regions
from gridmpc_env.observation import TV_FEATURES, validate_observation

_TV = {name: i for i, name in enumerate(TV_FEATURES)}
Mode = Literal["smpc", "smpc_fmpc"]


class GridMPCAgent:
    """SB3-style PolicyPredictor: ``predict(obs) -> (action, None)``; ``reset()`` per episode."""

    def __init__(self, env: GridMPCHighwayEnv, settings: PlannerSettings, mode: Mode = "smpc_fmpc") -> None:
        self.env = env
        self.settings = settings
        self.mode = mode
        cfg = env.config
        self.dt = cfg.dt
        self.model = make_model(env, settings.edge_margin)
        grid = cfg.observation.grid
        if settings.p_threshold is not None:
            grid = dataclasses.replace(grid, p_threshold=settings.p_threshold)
        self.pipeline = GridPipeline(
            grid,
            settings.regions,
            env.tv_dynamics,
            env.geometry.width,
            env.geometry.lane_width,
            env.geometry.lanes,
            (cfg.ego.length, cfg.ego.width),
            (settings.horizon_smpc, settings.horizon_fmpc),
            np.array(cfg.tv_model.observation_noise_bound),
        )
        solver = {  # fault injection hits only the targeted MPC
            name: settings.solver if settings.solver.fault_target in ("both", name)
            else dataclasses.replace(settings.solver, fail_rate=0.0)
            for name in ("smpc", "fmpc")
        }  # fmt: skip
        self.smpc = GridMPC(self.model, settings.horizon_smpc, settings.smpc, solver["smpc"], settings.heading_pad)
        self.fmpc = GridMPC(self.model, settings.horizon_fmpc, settings.fmpc, solver["fmpc"], settings.heading_pad)
        start_lane = env.geometry.lane_index(cfg.ego.d)
        initial = start_lane if cfg.ego.reference_lane is None else cfg.ego.reference_lane
        self.lane_policy = ReferenceLanePolicy(
            settings.lane_policy, env.geometry.lanes, env.geometry.lane_width, initial
        )
        ev_brake = -float(self.model.u_min[0])
        brake = settings.terminal_brake
        self.terminal_brake = ev_brake if brake is None else min(brake, ev_brake)
        """The terminal law's largest deceleration [m/s^2]."""
        self.rng = np.random.default_rng(0)
        self._space = env.observer.space()
        self.last_step_info: dict[str, Any] = {}
        self.reset()

    # --- PolicyPredictor ---------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        """Forget the previous episode (warm starts, failsafe, reference lane)."""
        self.lane_policy.reset()
        self.previous_smpc: MPCSolution | None = None
        self.failsafe: np.ndarray | None = None
        """Inputs still to apply if the SMPC cannot be certified, (k, 2)."""
        self.certified = False
        """Whether an FMPC has succeeded in this episode: from then on a failsafe exists at
        every step (a stored sequence, then the terminal law in its safe set; 3.6.1)."""
        self.steps = 0
        self._reach: np.ndarray | None = None
        """Worst-case lateral reach (d_min, d_max) of every TV slot over the horizon."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def predict(
        self,
        observation: dict[str, np.ndarray],
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """The normalized action for ``observation`` (a single env, or a batch of one)."""
        batched = isinstance(observation, dict) and "ego" in observation and np.ndim(observation["ego"]) == 2
        if batched:
            if observation["ego"].shape[0] != 1:
                count = observation["ego"].shape[0]
                raise ValueError(f"the planner drives one env: got a batch of {count} observations")
            observation = {k: v[0] for k, v in observation.items()}
        if episode_start is not None and bool(np.asarray(episode_start).ravel()[0]):
            self.reset()
        self._check_observation(observation)
        u = self.plan(observation)
        action = self.env.actions.to_normalized(u).astype(np.float32)
        return (action[None] if batched else action), state

    # --- one planning step ---------------------------------------------------------------
    def plan(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        t_start = time.perf_counter()
        x0 = self.model.state_from_obs(obs["ego"])
        tvs = obs["tvs"]
        if self.steps == 0 and self.env.config.ego.reference_lane is None:
            self.lane_policy.reset(self.env.geometry.lane_index(float(x0[2])))  # wherever the episode put the EV
        v_ref = self.env.config.ego.reference_speed
        lane = self.lane_policy.update(float(x0[0]), tvs, float(self.model.speed(x0)), v_ref)
        d_ref = float(self.env.geometry.lane_centre(lane))
        n_s, n_f = self.settings.horizon_smpc, self.settings.horizon_fmpc
        smpc_guess = self._guess(self.previous_smpc, x0, n_s, d_ref, v_ref)
        info: dict[str, Any] = {"reference_lane": lane}
        if self.steps == 0 and self.mode == "smpc_fmpc":
            # Assumptions 3 / 6: an initial failsafe, an FMPC from x_0 itself.
            guess = self._terminal_law_rollout(x0, n_f, tvs)
            initial_grids = self._grids(tvs, smpc_guess, guess, fmpc_offset=0)
            self._reach = _lateral_reach(initial_grids, tvs)
            initial = self._solve_fmpc(x0, initial_grids.fmpc_regions, guess, tvs, _s_end(initial_grids, tvs, 0))
            info["initial_failsafe"] = initial.feasible
            if initial.feasible:
                self._store_failsafe(initial)
        # The FMPC starts at x_1 (Fig. 3.16); its regions are built around its own guess.
        x1_guess = self.model.step(x0, smpc_guess[1][0])
        fmpc_guess = self._fmpc_guess(x1_guess, tvs)
        grids = self._grids(tvs, smpc_guess, fmpc_guess, fmpc_offset=1)
        self._reach = _lateral_reach(grids, tvs)
        info.update(grid_ms=grids.grid_ms, hull_ms=grids.hull_ms)
        smpc = self._solve_smpc(x0, grids, d_ref, v_ref, smpc_guess, tvs)
        own_lane = self._lane_centre(float(x0[2]))
        if not smpc.feasible and self.settings.keep_lane_retry and d_ref != own_lane:
            # The lane change the lane policy asks for has no room yet: plan to keep the lane
            # (on the same regions) rather than give the step to the failsafe.
            keep = self._solve_smpc(x0, grids, own_lane, v_ref, cruise(self.model, x0, n_s, own_lane, v_ref), tvs)
            if keep.feasible:
                smpc = keep
        fmpc: MPCSolution | None = None
        if self.mode == "smpc":
            if smpc.feasible:
                applied, u = "smpc", smpc.u[0]
                self.failsafe = smpc.u[1:]  # SMPC alone falls back on its own last plan
            else:
                applied, u = self._fallback(x0, tvs)
        elif smpc.feasible:
            x1 = self.model.step(x0, smpc.u[0])
            guess = self._fmpc_guess(x1, tvs)
            s_end = _s_end(grids, tvs, 1)
            margin = self.settings.acceptance_margin
            fmpc = self._solve_fmpc(x1, grids.fmpc_regions, guess, tvs, s_end, float(x0[0]), margin)
            if not fmpc.feasible:
                end = guess[0][-1]
                terminal = self._terminal(x1, end, tvs, self._reach, s_end, float(x0[0]), margin)
                if max(terminal.s_excess(end[0], end[1]), terminal.min_s - end[0]) > self.settings.regions.rear_margin:
                    # The regions follow the guess, which ends too far outside the terminal set's
                    # s-range (a TV started to cut in): once more around a plan that brakes into it.
                    braking = self._braking_rollout(x1, n_f, terminal)
                    retry = self._grids(tvs, smpc_guess, braking, fmpc_offset=1)
                    fmpc = self._solve_fmpc(x1, retry.fmpc_regions, braking, tvs, s_end, float(x0[0]), margin)
                    grids = grids._replace(
                        fmpc_strips=retry.fmpc_strips, worst=retry.worst, fmpc_regions=retry.fmpc_regions
                    )
            if fmpc.feasible:
                applied, u = "smpc", smpc.u[0]
                self._store_failsafe(fmpc)
            else:
                applied, u = self._replan_or_fallback(x0, tvs, smpc_guess)
        else:
            applied, u = self._replan_or_fallback(x0, tvs, smpc_guess)
        self.previous_smpc = smpc if smpc.feasible else None
        u = np.clip(u, self.model.u_min, self.model.u_max)
        info.update(self._step_info(smpc, fmpc, applied, grids))
        info["fallback"] = self._committed(u)
        info["total_ms"] = (time.perf_counter() - t_start) * 1e3
        self.last_step_info = info
        self.steps += 1
        return u

    def _committed(self, u: np.ndarray) -> dict[str, Any]:
        """The fallback this step commits to, for the env's safety monitor: ``u`` now, the
        stored failsafe (SMPC alone: its own plan) after it, then the terminal law, which
        brakes in the lane at up to ``terminal_brake``."""
        stored = self.failsafe if self.failsafe is not None else np.zeros((0, 2))
        return {"inputs": np.vstack([u[None], stored]), "brake": self.terminal_brake}

    # --- helpers ---------------------------------------------------------------------------
    def _solve_smpc(self, x0, grids: PlannerGrids, d_ref: float, v_ref: float, guess, tvs) -> MPCSolution:
        """The SMPC on this step's regions, with its rear bound if ``smpc_rear_bound``."""
        rear = self._smpc_rear_bound(x0, guess, tvs, grids) if self.settings.smpc_rear_bound else None
        return self.smpc.solve(x0, grids.smpc_regions, d_ref, v_ref, guess, rng=self.rng, rear_bound=rear)

    def _smpc_rear_bound(self, x0, guess, tvs, grids: PlannerGrids) -> tuple[float, float]:
        """(c, b) of s_N + c v_N <= b: the SMPC's last state can still stop behind the TVs the
        FMPC's terminal set holds it behind, by the stopping distance's tangent at the guess's
        last speed (no speed bound: a slow TV far ahead must not slow the SMPC down). Without
        it the SMPC accelerates toward the reference speed, leaves the braking beyond its
        horizon, and the FMPC refuses it a step later; the FMPC still decides what is safe."""
        s_end = _s_end(grids, tvs, self.settings.horizon_smpc - self.settings.horizon_fmpc)
        end = guess[0][-1]
        terminal = self._terminal(x0, end, tvs, self._reach, s_end, None, self.settings.acceptance_margin,
                                  tangent_at=float(end[1]), end_step=self.settings.horizon_smpc)  # fmt: skip
        return terminal.speed_slope, terminal.max_s

    def _replan_or_fallback(self, x0, tvs, smpc_guess) -> tuple[str, np.ndarray]:
        """An FMPC from x_0 (``replan_failsafe``): if feasible, its first input is as safe as
        the stored failsafe's (its tail is a failsafe from x_1) and, planned on today's TVs,
        usually gentler; before any failsafe exists it certifies the EV from here on. It is
        warm-started by the stored failsafe (else the terminal law), then, if that fails, by
        a braking plan into the terminal set: the regions follow the guess, and a state too
        close behind a car needs a plan that drops back. Otherwise the stored failsafe
        (thesis 3.6.1). Only SMPC + FMPC comes here."""
        if not self.settings.replan_failsafe:
            return self._fallback(x0, tvs)
        n = self.settings.horizon_fmpc
        reach, guess = self._reach, self._failsafe_rollout(x0, 0, tvs)
        for attempt in range(2):
            grids = self._grids(tvs, smpc_guess, guess, fmpc_offset=0)
            self._reach = _lateral_reach(grids, tvs)
            s_end = _s_end(grids, tvs, 0)
            replan = self._solve_fmpc(x0, grids.fmpc_regions, guess, tvs, s_end)
            if replan.feasible:
                self.failsafe = replan.u[1:].copy()  # u_0 is applied now
                self.certified = True
                return "failsafe_replan", replan.u[0]
            if attempt == 0:
                guess = self._braking_rollout(x0, n, self._terminal(x0, guess[0][-1], tvs, self._reach, s_end))
        self._reach = reach
        return self._fallback(x0, tvs)

    def _solve_fmpc(self, x_start, regions: Regions, guess, tvs, s_end=None, s_now=None, margin=0.0) -> MPCSolution:
        """The FMPC toward the terminal set of the lane its guess ends in, ``margin`` inside it.
        The set depends on that lane (which TVs bound it), so a solution that ends in another
        lane is solved once more around itself, and refused if it still misses its own lane's set."""
        d_ref = self._lane_centre(float(x_start[2]))
        for _ in range(2):
            terminal = self._terminal(x_start, guess[0][-1], tvs, self._reach, s_end, s_now, margin)
            v_ref = min(self.env.config.ego.reference_speed, terminal.max_speed)
            solution = self.fmpc.solve(x_start, regions, d_ref, v_ref, guess, terminal, rng=self.rng)
            if not solution.feasible or self._lane_centre(solution.x[-1, 2]) == self._lane_centre(guess[0][-1, 2]):
                return solution
            guess = (solution.x, solution.u)
        end = solution.x[-1]
        own = self._terminal(x_start, end, tvs, self._reach, s_end, s_now, margin)
        tol = self.settings.solver.constraint_tolerance
        if own.s_excess(end[0], end[1]) > tol or end[0] < own.min_s - tol or end[1] > own.max_speed + tol:
            return solution._replace(feasible=False, reason="verification: misses the terminal set of its end lane")
        return solution

    def _fmpc_guess(self, x1, tvs):
        """FMPC warm start from x_1: the stored failsafe from the next step on (it is what
        the FMPC must improve on), extended by the terminal law; else the terminal law."""
        return self._failsafe_rollout(x1, 1, tvs)

    def _failsafe_rollout(self, x_start, skip: int, tvs):
        """The stored failsafe's inputs after the first ``skip``, rolled out from x_start and
        extended to the FMPC's horizon by the terminal law (states (N + 1, 4), inputs (N, 2))."""
        n = self.settings.horizon_fmpc
        u = np.empty((0, 2)) if self.failsafe is None else self.failsafe[skip : skip + n]
        x = self.model.rollout(x_start, u)
        if len(u) < n:
            tail_x, tail_u = self._terminal_law_rollout(x[-1], n - len(u), tvs)
            x, u = np.concatenate([x, tail_x[1:]]), np.concatenate([u, tail_u])
        return x, u

    def _braking_rollout(self, x_start, n: int, terminal: Terminal):
        """Constant deceleration (at most the EV's) that ends 2 m inside the terminal set's rear
        bound at no more than ``terminal.max_speed``, keeping the lane: a guess for the FMPC."""
        horizon = n * self.dt
        s0, v0 = float(x_start[0]), float(self.model.speed(x_start))
        accel = (terminal.max_speed - v0) / horizon
        if np.isfinite(terminal.max_s):
            # rear bound taken at the terminal speed: a position the guess may end at
            rear = terminal.max_s - terminal.speed_slope * min(terminal.max_speed, v0)
            accel = min(accel, 2.0 * (rear - 2.0 - s0 - v0 * horizon) / horizon**2)
        accel = float(np.clip(accel, self.model.u_min[0], 0.0))
        x = np.empty((n + 1, 4))
        u = np.empty((n, 2))
        x[0] = x_start
        d_lane = self._lane_centre(float(x_start[2]))
        for k in range(n):
            lateral = self.model.lateral_hold(x[k], d_lane)
            a_k = accel if self.model.speed(x[k]) + accel * self.dt >= 0 else -float(self.model.speed(x[k])) / self.dt
            u[k] = np.clip([a_k, lateral], self.model.u_min, self.model.u_max)
            x[k + 1] = self.model.step(x[k], u[k])
        return x, u

    def _terminal_law_rollout(self, x_start, n: int, tvs):
        """States (n + 1, 4) and inputs (n, 2) of the terminal control law from x_start."""
        x = np.empty((n + 1, 4))
        u = np.empty((n, 2))
        x[0] = x_start
        for k in range(n):
            u[k] = np.clip(self._terminal_law(x[k], tvs), self.model.u_min, self.model.u_max)
            x[k + 1] = self.model.step(x[k], u[k])
        return x, u

    def _guess(self, previous: MPCSolution | None, x0, n: int, d_ref: float, v_ref: float):
        """Shifted previous solution rolled out from x0, or a cruise toward the references."""
        if previous is not None and previous.feasible:
            u = np.concatenate([previous.u[1:], previous.u[-1:]])[:n]
            return self.model.rollout(x0, u), u
        return cruise(self.model, x0, n, d_ref, v_ref)

    def _grids(self, tvs, smpc_guess, fmpc_guess, fmpc_offset: int) -> PlannerGrids:
        return self.pipeline.compute(
            tvs, _plan(self.model, smpc_guess[0][1:]), _plan(self.model, fmpc_guess[0][1:]), self.dt, fmpc_offset
        )

    def _store_failsafe(self, fmpc: MPCSolution) -> None:
        """Keep the FMPC's inputs as the failsafe: its first input is the one to apply at
        the next fallback (an FMPC from x_1 starts at the next step; the initial one, from
        x_0, is only used if this very step falls back)."""
        self.failsafe = fmpc.u.copy()
        self.certified = True

    def _fallback(self, x0, tvs) -> tuple[str, np.ndarray]:
        """The next stored failsafe input, or the terminal control law past its end."""
        if self.failsafe is not None and len(self.failsafe) > 0:
            u = self.failsafe[0]
            self.failsafe = self.failsafe[1:]
            return "failsafe", u
        return "terminal_law", self._terminal_law(x0, tvs)

    def _terminal_law(self, x, tvs) -> np.ndarray:
        """Keep the lane and brake (at most ``self.terminal_brake``) to the terminal speed."""
        speed = float(self.model.speed(x))
        target = min(self._safe_speed(x, tvs, self._reach), speed)
        accel = float(np.clip((target - speed) / self.dt, -self.terminal_brake, 0.0))
        return np.array([accel, self.model.lateral_hold(x, self._lane_centre(float(x[2])))])

    def _terminal(
        self, x_start, x_terminal, tvs, reach=None, s_end=None, s_now=None, margin=0.0,
        tangent_at: float | None = None, end_step: int | None = None,
    ) -> Terminal:  # fmt: skip
        """The terminal set (thesis 3.3) plus what makes it hold against cut-ins.

        TVs ahead of the EV that are in, or may cut into, the lane the EV ends in: the EV
        ends behind each (s_N below its worst-case smallest s, speed at most its speed), or,
        for a TV the EV's guess already passes (it ends ahead of the TV's nominal position),
        ahead of it (s_N above its worst-case largest s): the thesis' terminal set only
        bounds the speed by TVs in the EV's lane, which a TV moving over breaks.
        Lane-following steering and heading for the bicycle.

        Args:
            s_end: worst-case (s_min, s_max) of every TV slot at the FMPC's last step.
            s_now: the EV's s now (the TV rows are now's); default x_start's.
            margin: how much further behind (or ahead of) the TVs the set ends [m].
            tangent_at: None bounds the stopping distance by its chord over [0, v_TV] (a
                guarantee); a speed, by its tangent there (the SMPC's estimate) [m/s].
            end_step: the set's step counted from now (default the FMPC's last).
        """
        probe = np.array([x_start[0] if s_now is None else s_now, 0.0, x_terminal[2], 0.0])
        relevant = self._relevant_ahead(probe, tvs, reach)
        max_s, min_s, slope = np.inf, -np.inf, 0.0
        if s_end is not None and relevant.any():
            gaps = (self.env.config.ego.length + tvs[:, _TV["length"]]) / 2 + self.settings.terminal_gap
            nominal = (s_end[:, 0] + s_end[:, 1]) / 2
            reach_lo, reach_hi = self._reachable_s(x_start, self.settings.horizon_fmpc)
            can_pass = reach_hi >= s_end[:, 1] + gaps
            can_stay_behind = reach_lo <= s_end[:, 0] - gaps
            # A branch the EV cannot reach is no choice; between two, the guess decides.
            passing = relevant & can_pass & (~can_stay_behind | (x_terminal[0] > nominal))
            behind = relevant & ~passing
            if passing.any():
                min_s = float(np.max(s_end[passing, 1] + gaps[passing])) + margin
            relevant = behind
        max_speed = self._speed_of(relevant, tvs)
        if s_end is not None and relevant.any():
            # s_N + D_i(v_N) <= s_min_i - gap_i for each TV i behind which the EV ends, with D_i
            # the gap the terminal law may lose behind it (_braking_margin). One row with the
            # largest slope and the nearest TV's bound implies every TV's (v_N >= 0).
            # The set's step from now: an FMPC from x_1 ends one step after one from x_0.
            steps = end_step if end_step is not None else self.settings.horizon_fmpc + (s_now is not None)
            rear = s_end[relevant, 0] - gaps[relevant] - margin
            if tangent_at is None:
                # The least c with c v >= D_i(v) on [0, v_TV]: D's chord when D is convex (when
                # b_EV > b_TV, or b_EV >= b_TV / 2), else the largest D(v) / v of 32 samples.
                speeds = max_speed * np.arange(1, 33) / 32
                shrink = self._braking_margin(tvs, steps, speeds)[relevant]
                slope = float(np.max(shrink / speeds)) if max_speed > 0 else 0.0
                max_s = float(np.min(rear))
            else:  # D_i's tangent at tangent_at: s_N + D_i(v) + D_i'(v) (v_N - v) <= rear_i
                v, eps = max(tangent_at, 0.0), 0.05
                shrink = self._braking_margin(tvs, steps, v)[relevant]
                rate = (self._braking_margin(tvs, steps, v + eps)[relevant] - shrink) / eps
                slope = float(np.max(rate))
                max_s = float(np.min(rear - shrink + slope * v))
        if isinstance(self.model, BicycleModel):
            steering, heading = self.model.steady_steering(float(x_terminal[0]), float(x_terminal[2]))
            return Terminal(max_speed, max_s, min_s, steering, heading, slope)
        return Terminal(max_speed, max_s, min_s, 0.0, 0.0, slope)

    def _braking_margin(self, tvs: np.ndarray, steps: int, v_end) -> np.ndarray:
        """The gap D_i(v) the terminal law may lose behind each TV slot i from an EV terminal
        speed v, when the TV brakes as hard as its model allows, during the horizon and after
        it [m]; ``v_end`` a scalar (shape (n_tv,)) or an array of speeds (shape (n_tv, n_v)).

        The TV's worst-case position at the horizon's end (``s_end``) has it braking at its
        bound b_TV through the horizon, so it is then as slow as w = v_TV - b_TV T. From
        there the terminal law brakes (at most b_EV) whenever the EV is faster than the TV:
        the classic safe-distance argument, case by case in the code. D(0) = 0.
        """
        b_tv = -float(self.env.tv_dynamics.u_min[0])  # total acceleration bound, noise included
        b_ev = self.terminal_brake
        v_now = np.maximum(tvs[:, _TV["v_s"]], 0.0)
        w = np.maximum(v_now - b_tv * steps * self.dt, 0.0)  # the TV's slowest speed then
        v = np.maximum(np.asarray(v_end, dtype=float), 0.0)
        if v.ndim:
            w = w[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            stops = v**2 / (2.0 * b_ev) - w**2 / (2.0 * b_tv) if b_tv > 0 else np.zeros_like(v * w)
            if b_ev > b_tv:
                # Faster EV: the gap shrinks until the speeds meet, at t* = (v - w) / (b_EV - b_TV),
                # or, if the TV stops before t*, until the EV stops. A slower EV is never caught.
                closing = v - w
                meets = closing * b_tv / (b_ev - b_tv) <= w
                lost = np.where(meets, closing**2 / (2.0 * (b_ev - b_tv)), stops)
                return np.where(closing > 0, np.maximum(lost, 0.0), 0.0)
            # b_EV <= b_TV: a faster EV loses the difference of the stopping distances; a slower
            # one keeps its speed until the TV slows to it, gaining (w - v)^2 / (2 b_TV), then
            # brakes less hard than the TV does.
            slower = v**2 / (2.0 * b_ev) - (v**2 + (w - v) ** 2) / (2.0 * b_tv)
            return np.maximum(np.where(v >= w, stops, slower), 0.0)

    def _reachable_s(self, x, n: int) -> tuple[float, float]:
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

    def _safe_speed(self, x, tvs, reach: np.ndarray | None = None) -> float:
        """v_TV*: the speed of the slowest relevant TV ahead of state x (the speed limit if none)."""
        return self._speed_of(self._relevant_ahead(x, tvs, reach), tvs)

    def _speed_of(self, relevant: np.ndarray, tvs: np.ndarray) -> float:
        if not relevant.any():
            return float(self.env.config.ego.speed_bounds[1])
        return float(max(tvs[relevant, _TV["v_s"]].min(), 0.0))

    def _relevant_ahead(self, x, tvs, reach: np.ndarray | None) -> np.ndarray:
        """TV slots ahead of state x (by centre) whose body overlaps x's lane now, or could reach
        an EV driving at that lane's centre (``reach``: worst-case (d_min, d_max) of each TV's
        centre over the horizon, eq. 3.14).

        What the safe set assumes of the others (``tv_behaviour.responsible`` in the env):
        TVs behind or beside the EV do not drive into it, and a TV begins a lane change only
        into a gap the vehicle behind can follow it in braking gently (MOBIL's criterion),
        which the terminal law's braking covers. A TV that has begun one shows in ``reach``.

        The thesis' terminal set looks only at the EV's lane, which is not invariant against
        a TV that is already drifting toward it: such a TV may cut in after the horizon.
        """
        geometry = self.env.geometry
        centre = float(geometry.lane_centre(geometry.lane_index(float(x[2]))))
        present = tvs[:, _TV["presence"]] > 0
        half_tv = tvs[:, _TV["width"]] / 2
        in_lane = present & (np.abs(tvs[:, _TV["d"]] - centre) < geometry.lane_width / 2 + half_tv)
        if reach is not None:
            body = self.env.config.ego.width / 2 + self.settings.cut_in_margin
            with np.errstate(invalid="ignore"):
                may_cut_in = (reach[:, 0] - half_tv < centre + body) & (reach[:, 1] + half_tv > centre - body)
            in_lane |= present & may_cut_in
        return in_lane & (tvs[:, _TV["s"]] > x[0])

    def _lane_centre(self, d: float) -> float:
        return float(self.env.geometry.lane_centre(self.env.geometry.lane_index(d)))

    def _check_observation(self, obs: dict[str, np.ndarray]) -> None:
        validate_observation(obs, self._space, keys=("ego", "tvs"))  # the planner reads only these

    def _step_info(self, smpc: MPCSolution, fmpc: MPCSolution | None, applied: str, grids: PlannerGrids) -> dict:
        return {
            "smpc_feasible": smpc.feasible,
            "smpc_reason": smpc.reason,
            "fmpc_feasible": None if fmpc is None else fmpc.feasible,
            "fmpc_reason": "" if fmpc is None else fmpc.reason,
            "applied": applied,
            "failsafe_available": self.failsafe is not None and len(self.failsafe) > 0,
            # The recursive-feasibility invariant (Theorem 1): the input applied belongs to a
            # certified plan (the SMPC with a fresh failsafe, a stored failsafe input, or the
            # terminal law once a failsafe has ended in its safe set). SMPC alone: None.
            "invariant_holds": None if self.mode != "smpc_fmpc" else self.certified,
            "smpc_trajectory": smpc.x,
            "fmpc_trajectory": None if fmpc is None else fmpc.x,
            "smpc_regions": _regions_info(grids.smpc_regions),
            "fmpc_regions": _regions_info(grids.fmpc_regions),
            "bog": grids.bog,
            "worst_case_grid": grids.worst,
            "smpc_ms": smpc.solve_ms,
            "fmpc_ms": 0.0 if fmpc is None else fmpc.solve_ms,
        }


def _s_end(grids: PlannerGrids, tvs: np.ndarray, offset: int) -> np.ndarray:
    """Worst-case (s_min, s_max) of every TV slot at the FMPC's last step (NaN for absent)."""
    out = np.full((len(tvs), 2), np.nan)
    present = np.flatnonzero(tvs[:, _TV["presence"]] > 0)
    if present.size:
        n_f = grids.worst.shape[0]
        out[present] = grids.boxes[:, offset + n_f, 0, :]
    return out


def _lateral_reach(grids: PlannerGrids, tvs: np.ndarray) -> np.ndarray:
    """(d_min, d_max) every TV slot can reach over the horizon (NaN for absent slots)."""
    reach = np.full((len(tvs), 2), np.nan)
    present = np.flatnonzero(tvs[:, _TV["presence"]] > 0)
    if present.size:
        reach[present, 0] = grids.boxes[:, :, 1, 0].min(axis=1)
        reach[present, 1] = grids.boxes[:, :, 1, 1].max(axis=1)
    return reach


def _plan(model, states: np.ndarray) -> np.ndarray:
    """Pipeline plan rows [s, d, v_s] from model states."""
    return np.stack([states[:, 0], states[:, 2], model.speed(states)], axis=-1)


def _regions_info(regions: Regions) -> dict[str, np.ndarray]:
    return {"valid": regions.valid, "vertices": regions.vertices, "a": regions.a, "b": regions.b, "kind": regions.kind}
