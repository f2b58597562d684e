"""The grid-based SMPC, alone or guarded by the FMPC (thesis Fig. 3.16): the orchestration.

Composition, not inheritance: :class:`GridMPCAgent` owns the grid
pipeline, the lane policy, one SMPC and (for ``smpc_fmpc``) the failsafe, and decides per
step which input to apply:

1. solve the SMPC on the POG/BOG regions;
2. if feasible, predict x_1 = f(x_0, u_SMPC(0)) and solve the FMPC from x_1 on the
   worst-case regions, ending in the terminal safe set (:mod:`agents.terminal_set`);
3. if both are feasible, apply u_SMPC(0) and store the FMPC sequence as the failsafe;
   otherwise the failsafe module (:mod:`agents.failsafe`) re-plans, re-checks the stored
   sequence on this observation, or brakes in the lane as an emergency.

Additions to the thesis, all keeping its guarantee (an applied input always has a
verified failsafe behind it, or the step is recorded as an emergency); README "Beyond the
thesis" gives the reasons:
- the terminal set is a standstill the EV can still reach behind every TV that may brake
  or cut in, and behind a stopped car just beyond the detection range;
- the FMPC that certifies u_SMPC(0) ends ``acceptance_margin`` inside that set;
- a refused step re-plans the failsafe by an FMPC from x_0 (``replan_failsafe``);
- a lane change the FMPC cannot certify waits: the SMPC keeping the lane is tried and
  certified before the failsafe takes the step (``wait_uncertified_lane_change``);
- optionally (highway-env's traffic) the SMPC's end can still stop behind the TVs ahead
  (``smpc_rear_bound``), and an infeasible lane change waits (``keep_lane_retry``).

At the first step an FMPC from x_0 provides the initial failsafe (Assumptions 3 / 6).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from typing import Any, Literal

import numpy as np

from agents.ev_model import cruise, make_model
from agents.failsafe import Failsafe, Scene
from agents.lane_policy import ReferenceLanePolicy
from agents.mpc import GridMPC, MPCSolution
from agents.settings import PlannerSettings
from agents.terminal_set import Obstacles, TerminalSets
from gridmpc_env.env import GridMPCHighwayEnv
from gridmpc_env.grid.pipeline import GridPipeline, PlannerGrids
from gridmpc_env.grid.region import Regions
from gridmpc_env.observation import TV_COLUMN, validate_observation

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
        """The terminal law's deceleration [m/s^2]."""
        self.rng = np.random.default_rng(0)
        self.terminal_sets = TerminalSets(env, self.model, settings, self.terminal_brake)
        self.failsafe = Failsafe(
            self.model, self.fmpc, self.terminal_sets, settings, self._lane_centre, cfg.ego.reference_speed,
            lambda: self.rng,
        )  # fmt: skip
        self._space = env.observer.space()
        self.last_step_info: dict[str, Any] = {}
        self.reset()

    # --- PolicyPredictor ---------------------------------------------------------------
    def reset(self, seed: int | None = None) -> None:
        """Forget the previous episode (warm starts, failsafe, reference lane)."""
        self.lane_policy.reset()
        self.previous_smpc: MPCSolution | None = None
        self.failsafe.reset()
        self.certified = False
        """Whether this step's input has a verified failsafe behind it (Theorem 1)."""
        self.steps = 0
        self.wait_until = 0
        """The step until which a refused lane change waits (``lane_change_wait``)."""
        self.overtakers = np.zeros(self.env.config.observation.max_tvs, dtype=bool)
        """TV slots seen beside or behind the EV this episode (``Obstacles.overtakers``)."""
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
        own_lane = self._lane_centre(float(x0[2]))
        if self.steps < self.wait_until and d_ref != own_lane:
            d_ref = own_lane  # a lane change the FMPC refused waits a while (wait_uncertified_lane_change)
        n_s = self.settings.horizon_smpc
        smpc_guess = self._guess(self.previous_smpc, x0, n_s, d_ref, v_ref)
        self._track_overtakers(x0, tvs)
        scene = self._scene(x0, tvs, smpc_guess)
        info: dict[str, Any] = {"reference_lane": lane}
        if self.steps == 0 and self.mode == "smpc_fmpc":
            info["initial_failsafe"] = self._initial_failsafe(x0, scene)
        # The FMPC starts at x_1 (Fig. 3.16); its regions are built around its own guess.
        x1_guess = self.model.step(x0, smpc_guess[1][0])
        grids = scene.grids(self.failsafe.rollout(x1_guess, 1), 1, smpc=True)
        info.update(grid_ms=grids.grid_ms, hull_ms=grids.hull_ms)
        smpc = self._solve_smpc(x0, grids, d_ref, v_ref, smpc_guess, scene)
        if not smpc.feasible and self.settings.keep_lane_retry and d_ref != own_lane:
            # The lane change the lane policy asks for has no room yet: plan to keep the lane
            # (on the same regions) rather than give the step to the failsafe.
            keep = self._keep_lane_smpc(x0, grids, own_lane, v_ref, scene)
            if keep.feasible:
                smpc = keep
        fmpc: MPCSolution | None = None
        certified = True
        if self.mode == "smpc":
            if smpc.feasible:
                applied, u = "smpc", smpc.u[0]
                self.failsafe.store(smpc.u[1:])  # SMPC alone falls back on its own last plan
            else:
                applied, u = self.failsafe.pop(x0)
        else:
            if smpc.feasible:
                fmpc, grids = self.failsafe.certify(x0, smpc.u[0], grids, scene)
            refused = fmpc is not None and not fmpc.feasible
            if refused and self.settings.wait_uncertified_lane_change and d_ref != own_lane:
                # No failsafe behind the lane change (a car may come from behind, seen or not):
                # it waits, and the SMPC keeps the lane if that can be certified, rather than
                # leave the step to the failsafe, which brakes. Having waited, it waits
                # ``lane_change_wait`` before it tries again: tried every step, the steps it is
                # certified creep the EV toward the line, until neither way is.
                keep = self._keep_lane_smpc(x0, grids, own_lane, v_ref, scene)
                if keep.feasible:
                    keep_fmpc, keep_grids = self.failsafe.certify(x0, keep.u[0], grids, scene)
                    if keep_fmpc.feasible:
                        smpc, fmpc, grids = keep, keep_fmpc, keep_grids
                        self.wait_until = self.steps + round(self.settings.lane_change_wait / self.dt)
            if fmpc is not None and fmpc.feasible:
                applied, u = "smpc", smpc.u[0]
                self.failsafe.store(fmpc.u)  # its first input is the next step's, if that falls back
            else:
                applied, u, certified = self.failsafe.fallback(x0, scene)
        self.certified = certified
        self.previous_smpc = smpc if smpc.feasible else None
        u = np.clip(u, self.model.u_min, self.model.u_max)
        info.update(self._step_info(smpc, fmpc, applied, grids))
        info["fallback"] = self._committed(u)
        info["total_ms"] = (time.perf_counter() - t_start) * 1e3
        self.last_step_info = info
        self.steps += 1
        return u

    def shield(self, obs: dict[str, np.ndarray], proposed: np.ndarray) -> np.ndarray:
        """The physical input to apply when another agent proposes ``proposed``: the same
        certificate as SMPC + FMPC's (Fig. 3.16 with the proposal in place of the SMPC's
        first input): applied only if an FMPC from the state it leads to ends in the
        terminal set, else the failsafe (re-planned, stored and re-checked, or braking), or
        with ``shield_search`` the certified input nearest the proposal toward it.
        ``last_step_info["applied"]`` is ``agent`` where the proposal went through,
        ``agent_limited`` where it was limited."""
        t_start = time.perf_counter()
        x0 = self.model.state_from_obs(obs["ego"])
        tvs = obs["tvs"]
        u0 = np.clip(np.asarray(proposed, dtype=float), self.model.u_min, self.model.u_max)
        held = np.repeat(u0[None], self.settings.horizon_smpc, axis=0)  # the proposal held: the strips' guess
        guess = (self.model.rollout(x0, held), held)
        self._track_overtakers(x0, tvs)
        scene = self._scene(x0, tvs, guess)
        info: dict[str, Any] = {"proposed": u0}
        if self.steps == 0:
            info["initial_failsafe"] = self._initial_failsafe(x0, scene)
        verdict, grids = self._certify_proposal(x0, u0, scene)
        fmpc = verdict  # the FMPC behind the input applied (shown in the step's info)
        if verdict.feasible:
            applied, u, certified = "agent", u0, True
            self.failsafe.store(verdict.u)
        else:
            applied, u, certified = self.failsafe.fallback(x0, scene)
            info["failsafe_input"] = u
            nearest = self._nearest_certified(x0, u, u0, scene)
            if nearest is not None:
                (info["limited"], u, fmpc, grids), applied, certified = nearest, "agent_limited", True
                self.failsafe.store(fmpc.u)
        self.certified = certified
        u = np.clip(u, self.model.u_min, self.model.u_max)
        # fmpc_feasible / fmpc_reason: the proposal's own certificate (why it was refused)
        info.update(applied=applied, intervened=applied != "agent", invariant_holds=certified,
                    failsafe_refusal="" if certified else self.failsafe.refusal,
                    fmpc_feasible=verdict.feasible, fmpc_reason=verdict.reason, fmpc_trajectory=fmpc.x,
                    failsafe_available=len(self.failsafe.remaining()) > 0,
                    fmpc_regions=_regions_info(grids.fmpc_regions), fallback=self._committed(u),
                    total_ms=(time.perf_counter() - t_start) * 1e3)  # fmt: skip
        self.last_step_info = info
        self.steps += 1
        return u

    def _certify_proposal(self, x0, u0, scene: Scene) -> tuple[MPCSolution, PlannerGrids]:
        """The FMPC from x_1 = f(x_0, u0) that certifies u0 (refused where x_1 leaves the road)."""
        x1 = self.model.step(x0, u0)
        grids = scene.grids(self.failsafe.rollout(x1, 1), 1)
        outside = self._leaves_road(x1)  # x_1 is the FMPC's start, which none of its constraints bounds
        if outside:
            return self.fmpc.refused(outside), grids
        return self.failsafe.certify(x0, u0, grids, scene)

    def _nearest_certified(self, x0, u_failsafe, u_proposed, scene: Scene):
        """(alpha, input, FMPC, grids) of the certified input closest to a refused proposal
        in its longitudinal part: the failsafe's input with its acceleration moved alpha of
        the way to the proposal's, alpha in (0, 1), by ``shield_search`` bisections; or None.
        A minimal intervention, each candidate under the same certificate as the proposal.
        The lateral input stays the failsafe's: blending it drifted the body onto the lane
        line, where the in-lane failsafe's exemption for the cars behind ends (rl_hard seed
        6060: emergency braking with a fast car behind)."""
        low, high, found = 0.0, 1.0, None
        step = np.zeros_like(np.asarray(u_failsafe, dtype=float))
        step[0] = float(u_proposed[0]) - float(u_failsafe[0])
        for _ in range(self.settings.shield_search):
            alpha = 0.5 * (low + high)
            u = np.clip(u_failsafe + alpha * step, self.model.u_min, self.model.u_max)
            fmpc, grids = self._certify_proposal(x0, u, scene)
            if fmpc.feasible:
                low, found = alpha, (alpha, u, fmpc, grids)
            else:
                high = alpha
        return found

    def _leaves_road(self, x1) -> str:
        """Why the state a proposal leads to is refused before any FMPC ('' if it is not): its
        body, turned as the model turns it, must stay ``edge_margin`` inside the road. The
        SMPC's own x_1 is held there by its bounds and regions; another agent's is anywhere
        its action takes it, and the FMPC from x_1 only bounds the states after it."""
        _, half_d = self.model.footprint_half(np.asarray(x1, dtype=float)[None], 0.0)
        d, margin = float(x1[2]), self.settings.edge_margin - self.settings.solver.constraint_tolerance
        if d - float(half_d[0]) < margin or d + float(half_d[0]) > self.env.geometry.width - margin:
            return f"proposal: the body leaves the road at x_1 (d = {d:.2f} m)"
        return ""

    def _track_overtakers(self, x0, tvs: np.ndarray) -> None:
        """Remember the TVs seen beside or behind the EV (``Obstacles.overtakers``)."""
        present = tvs[:, TV_COLUMN["presence"]] > 0
        self.overtakers |= present & ~self.terminal_sets.ahead_of_front(tvs, float(x0[0]))

    def _initial_failsafe(self, x0, scene: Scene) -> bool:
        """Assumptions 3 / 6: an initial failsafe, an FMPC from x_0 itself, stored if found."""
        guess = self.failsafe.terminal_law_rollout(x0, self.settings.horizon_fmpc)
        grids = scene.grids(guess, 0)
        initial = self.failsafe.solve(x0, grids.fmpc_regions, guess, scene.obstacles(grids, 0))
        if initial.feasible:
            self.failsafe.store(initial.u)
        return initial.feasible

    def _committed(self, u: np.ndarray) -> dict[str, Any]:
        """The fallback this step commits to, for the env's safety monitor: ``u`` now, the
        stored failsafe (SMPC alone: its own plan) after it, then the terminal law, which
        brakes in the lane at ``terminal_brake`` to a standstill."""
        return {"inputs": np.vstack([u[None], self.failsafe.remaining()]), "brake": self.terminal_brake}

    # --- helpers ---------------------------------------------------------------------------
    def _scene(self, x0, tvs: np.ndarray, smpc_guess) -> Scene:
        """This step's grids and obstacles, as the failsafe asks for them."""
        v_now = float(self.model.speed(x0))
        phantoms = self.terminal_sets.rear_phantoms(float(x0[0]))

        def grids(fmpc_guess, offset: int, skip: np.ndarray | None = None, smpc: bool = False) -> PlannerGrids:
            smpc_plan, fmpc_plan = _plan(self.model, smpc_guess[0][1:]), _plan(self.model, fmpc_guess[0][1:])
            return self.pipeline.compute(tvs, smpc_plan, fmpc_plan, self.dt, offset, skip, smpc, phantoms)

        @functools.cache
        def lateral() -> np.ndarray:  # the same for every obstacle set of this step
            return self.terminal_sets.lateral_reach(tvs, self.terminal_sets.stop_window(v_now))

        any_lane_change = self.env.config.tv_model.lane_changes == "any"  # else the reach comes from the grids

        def obstacles(step_grids: PlannerGrids, offset: int, stops_within: float | None = None) -> Obstacles:
            # stops_within: a known plan's time to a standstill. A TV that can reach the lane only
            # after it cuts in ahead of a car at rest; the worst case over any plan (stop_window)
            # slides with time, so a plan it certified could be refused a step later by a TV that
            # kept its bounds (rl_hard seed 8018), while the plan's own stop comes dt nearer.
            reach = None  # from the grids
            if any_lane_change:
                reach = lateral()
                if stops_within is not None:
                    reach = self.terminal_sets.plan_reach(tvs, stops_within, reach)
            return self.terminal_sets.obstacles(tvs, step_grids, offset, float(x0[0]), v_now, self.overtakers, reach)

        return Scene(grids, obstacles, float(x0[0]), tvs, phantoms)

    def _solve_smpc(self, x0, grids: PlannerGrids, d_ref: float, v_ref: float, guess, scene: Scene) -> MPCSolution:
        """The SMPC on this step's regions, with its rear bound if ``smpc_rear_bound``: its last
        state can still stop behind the TVs (and phantoms) the FMPC's terminal set holds it
        behind. Without it the SMPC accelerates toward the reference speed, leaves the braking
        beyond its horizon, and the FMPC refuses it a step later; the FMPC still decides."""
        rear = None
        governed = self.settings.speed_governor and self.mode == "smpc_fmpc"  # SMPC alone stays the thesis'
        if self.settings.smpc_rear_bound or governed:
            n_s, n_f = self.settings.horizon_smpc, self.settings.horizon_fmpc
            obstacles = scene.obstacles(grids, n_s - n_f)
            end = np.array([guess[0][-1, 0], 0.0, d_ref, 0.0])  # the set of the lane the SMPC heads for
            margin = self.settings.acceptance_margin
            if self.settings.smpc_rear_bound:
                terminal = self.terminal_sets.terminal(x0, end, obstacles, None, margin, end_step=n_s)
                if len(terminal.rows):
                    # The row that binds at the guess's end speed (the chord of the stopping
                    # condition there): an estimate for the SMPC, exact near that speed.
                    v_end = float(self.model.speed(guess[0][-1]))
                    rear = terminal.rows[None, int(np.argmax(terminal.rows[:, 0] * v_end - terminal.rows[:, 1]))]
            if governed:
                v_ref = min(v_ref, self.terminal_sets.governor(x0, end, obstacles, n_s, v_ref, margin))
        return self.smpc.solve(x0, grids.smpc_regions, d_ref, v_ref, guess, rng=self.rng, rear_bound=rear)

    def _keep_lane_smpc(self, x0, grids: PlannerGrids, own_lane: float, v_ref: float, scene: Scene) -> MPCSolution:
        """The SMPC toward the EV's own lane, on this step's regions: a lane change waits."""
        guess = cruise(self.model, x0, self.settings.horizon_smpc, own_lane, v_ref)
        return self._solve_smpc(x0, grids, own_lane, v_ref, guess, scene)

    def _guess(self, previous: MPCSolution | None, x0, n: int, d_ref: float, v_ref: float):
        """Shifted previous solution rolled out from x0, or a cruise toward the references."""
        if previous is not None and previous.feasible:
            u = np.concatenate([previous.u[1:], previous.u[-1:]])[:n]
            return self.model.rollout(x0, u), u
        return cruise(self.model, x0, n, d_ref, v_ref)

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
            "failsafe_available": len(self.failsafe.remaining()) > 0,
            # The recursive-feasibility invariant (Theorem 1): the input applied belongs to a
            # verified plan (the SMPC with a fresh failsafe, a re-planned one, or a stored one
            # re-checked on this observation); an emergency step has none. SMPC alone: None.
            "invariant_holds": None if self.mode != "smpc_fmpc" else self.certified,
            "failsafe_refusal": "" if self.certified else self.failsafe.refusal,  # why none held
            "smpc_trajectory": smpc.x,
            "fmpc_trajectory": None if fmpc is None else fmpc.x,
            "smpc_regions": _regions_info(grids.smpc_regions),
            "fmpc_regions": _regions_info(grids.fmpc_regions),
            "bog": grids.bog,
            "worst_case_grid": grids.worst,
            "smpc_ms": smpc.solve_ms,
            "fmpc_ms": 0.0 if fmpc is None else fmpc.solve_ms,
        }


def _plan(model, states: np.ndarray) -> np.ndarray:
    """Pipeline plan rows [s, d, v_s] from model states."""
    return np.stack([states[:, 0], states[:, 2], model.speed(states)], axis=-1)


def _regions_info(regions: Regions) -> dict[str, np.ndarray]:
    return {"valid": regions.valid, "vertices": regions.vertices, "a": regions.a, "b": regions.b, "kind": regions.kind}
