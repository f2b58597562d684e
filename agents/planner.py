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
        lane = self.lane_policy.update(float(x0[0]), tvs)
        d_ref = float(self.env.geometry.lane_centre(lane))
        v_ref = self.env.config.ego.reference_speed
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
        smpc = self.smpc.solve(x0, grids.smpc_regions, d_ref, v_ref, smpc_guess, rng=self.rng)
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
            fmpc = self._solve_fmpc(x1, grids.fmpc_regions, guess, tvs, s_end, float(x0[0]))
            terminal = self._terminal(x1, guess[0][-1], tvs, self._reach, s_end, float(x0[0]))
            # how far the guess ends outside the terminal set's s-range
            beyond = max(guess[0][-1, 0] - terminal.max_s, terminal.min_s - guess[0][-1, 0])
            if not fmpc.feasible and beyond > self.settings.regions.rear_margin:
                # The regions follow the guess, which ends too far ahead for the terminal set
                # (a TV started to cut in): try once more around a plan that brakes into it.
                braking = self._braking_rollout(x1, n_f, terminal)
                retry = self._grids(tvs, smpc_guess, braking, fmpc_offset=1)
                fmpc = self._solve_fmpc(x1, retry.fmpc_regions, braking, tvs, s_end, float(x0[0]))
                grids = grids._replace(
                    fmpc_strips=retry.fmpc_strips, worst=retry.worst, fmpc_regions=retry.fmpc_regions
                )
            if fmpc.feasible:
                applied, u = "smpc", smpc.u[0]
                self._store_failsafe(fmpc)
            else:
                applied, u = self._fallback(x0, tvs)
        else:
            applied, u = self._fallback(x0, tvs)
        self.previous_smpc = smpc if smpc.feasible else None
        info.update(self._step_info(smpc, fmpc, applied, grids))
        info["total_ms"] = (time.perf_counter() - t_start) * 1e3
        self.last_step_info = info
        self.steps += 1
        return np.clip(u, self.model.u_min, self.model.u_max)

    # --- helpers ---------------------------------------------------------------------------
    def _solve_fmpc(self, x_start, regions: Regions, guess, tvs, s_end=None, s_now=None) -> MPCSolution:
        """The FMPC toward the terminal set of the lane its guess ends in. The set depends on
        that lane (which TVs bound it), so a solution that ends in another lane is solved
        once more around itself, and refused if it still misses its own lane's set."""
        d_ref = self._lane_centre(float(x_start[2]))
        for _ in range(2):
            terminal = self._terminal(x_start, guess[0][-1], tvs, self._reach, s_end, s_now)
            v_ref = min(self.env.config.ego.reference_speed, terminal.max_speed)
            solution = self.fmpc.solve(x_start, regions, d_ref, v_ref, guess, terminal, rng=self.rng)
            if not solution.feasible or self._lane_centre(solution.x[-1, 2]) == self._lane_centre(guess[0][-1, 2]):
                return solution
            guess = (solution.x, solution.u)
        end = solution.x[-1]
        own = self._terminal(x_start, end, tvs, self._reach, s_end, s_now)
        tol = self.settings.solver.constraint_tolerance
        if end[0] > own.max_s + tol or end[0] < own.min_s - tol or self.model.speed(end) > own.max_speed + tol:
            return solution._replace(feasible=False, reason="verification: misses the terminal set of its end lane")
        return solution

    def _fmpc_guess(self, x1, tvs):
        """FMPC warm start from x_1: the stored failsafe from the next step on (it is what
        the FMPC must improve on), extended by the terminal law; else the terminal law."""
        n = self.settings.horizon_fmpc
        if self.failsafe is None or len(self.failsafe) < 2:
            return self._terminal_law_rollout(x1, n, tvs)
        u = self.failsafe[1 : n + 1]
        x = self.model.rollout(x1, u)
        if len(u) < n:
            tail_x, tail_u = self._terminal_law_rollout(x[-1], n - len(u), tvs)
            x, u = np.concatenate([x, tail_x[1:]]), np.concatenate([u, tail_u])
        return x, u

    def _braking_rollout(self, x_start, n: int, terminal: Terminal):
        """Constant deceleration (at most the EV's) that ends 2 m before ``terminal.max_s`` at
        no more than ``terminal.max_speed``, keeping the lane: a guess for the FMPC."""
        horizon = n * self.dt
        s0, v0 = float(x_start[0]), float(self.model.speed(x_start))
        accel = (terminal.max_speed - v0) / horizon
        if np.isfinite(terminal.max_s):
            accel = min(accel, 2.0 * (terminal.max_s - 2.0 - s0 - v0 * horizon) / horizon**2)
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
        """Keep the lane and brake (at most ``terminal_brake``) to the terminal speed."""
        speed = float(self.model.speed(x))
        target = min(self._safe_speed(x, tvs, self._reach), speed)
        accel = float(np.clip((target - speed) / self.dt, -self.settings.terminal_brake, 0.0))
        return np.array([accel, self.model.lateral_hold(x, self._lane_centre(float(x[2])))])

    def _terminal(self, x_start, x_terminal, tvs, reach=None, s_end=None, s_now=None) -> Terminal:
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
        """
        probe = np.array([x_start[0] if s_now is None else s_now, 0.0, x_terminal[2], 0.0])
        relevant = self._relevant_ahead(probe, tvs, reach)
        max_s, min_s = np.inf, -np.inf
        if s_end is not None and relevant.any():
            gaps = (self.env.config.ego.length + tvs[:, _TV["length"]]) / 2 + self.settings.terminal_gap
            nominal = (s_end[:, 0] + s_end[:, 1]) / 2
            reach_lo, reach_hi = self._reachable_s(x_start, self.settings.horizon_fmpc)
            can_pass = reach_hi >= s_end[:, 1] + gaps
            can_stay_behind = reach_lo <= s_end[:, 0] - gaps
            # A branch the EV cannot reach is no choice; between two, the guess decides.
            passing = relevant & can_pass & (~can_stay_behind | (x_terminal[0] > nominal))
            behind = relevant & ~passing
            if behind.any():
                max_s = float(np.min(s_end[behind, 0] - gaps[behind] - self._braking_margin(tvs, s_now)[behind]))
            if passing.any():
                min_s = float(np.max(s_end[passing, 1] + gaps[passing]))
            relevant = behind
        max_speed = self._speed_of(relevant, tvs)
        if isinstance(self.model, BicycleModel):
            steering, heading = self.model.steady_steering(float(x_terminal[0]), float(x_terminal[2]))
            return Terminal(max_speed, max_s, min_s, steering, heading)
        return Terminal(max_speed, max_s, min_s, 0.0, 0.0)

    def _braking_margin(self, tvs: np.ndarray, s_now: float | None) -> np.ndarray:
        """Extra gap behind each TV slot that keeps the terminal set invariant when the TV
        brakes as hard as its model allows, during the horizon and after it [m].

        The terminal speed bound is the TV's speed now (thesis 3.3), but by the horizon's
        end the TV may be slower by its braking bound b_TV times the horizon. From there the
        terminal law (braking b_EV) brakes to the TV's speed while the gap shrinks by at
        most dv^2 / (2 (b_EV - b_TV)), or by the difference of the stopping distances if
        the TV stops first: the classic safe-distance argument.
        """
        b_tv = -float(self.env.tv_dynamics.u_min[0])  # total acceleration bound, noise included
        b_ev = min(self.settings.terminal_brake, -float(self.model.u_min[0]))
        steps = self.settings.horizon_fmpc + (0 if s_now is None else 1)  # an FMPC from x_1 ends one step later
        v_ev = np.maximum(tvs[:, _TV["v_s"]], 0.0)  # the terminal speed bound
        v_tv = np.maximum(v_ev - b_tv * steps * self.dt, 0.0)  # the TV's slowest speed then
        with np.errstate(divide="ignore", invalid="ignore"):
            # Both brake from there: the gap shrinks until the speeds meet, at t* = dv / (b_EV - b_TV),
            # or, if the TV stops first, until the EV stops (the difference of the stopping distances).
            meet = (v_ev - v_tv) / (b_ev - b_tv) if b_ev > b_tv else np.full_like(v_ev, np.inf)
            to_meet = (v_ev - v_tv) ** 2 / (2.0 * (b_ev - b_tv)) if b_ev > b_tv else np.full_like(v_ev, np.inf)
            to_stop = v_ev**2 / (2.0 * b_ev) - v_tv**2 / (2.0 * b_tv) if b_tv > 0 else np.zeros_like(v_ev)
        return np.where(meet * b_tv <= v_tv, to_meet, np.maximum(to_stop, 0.0))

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
