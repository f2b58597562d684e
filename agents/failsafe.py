"""The failsafe of SMPC + FMPC (thesis 3.6): solve, store, re-check, re-plan, brake.

A failsafe is an input sequence from the EV's state that avoids every TV's worst-case
occupancy over the FMPC's horizon and ends in the terminal safe set
(:mod:`agents.terminal_set`), after which the terminal law brakes in the lane to a
standstill. The planner applies an SMPC input only with a fresh failsafe from x_1 behind
it (Fig. 3.16); when it has none, :meth:`Failsafe.fallback` tries, in this order:

1. ``failsafe_replan``: an FMPC from x_0 (``replan_failsafe``); its first input is applied.
2. ``failsafe`` / ``terminal_law``: the stored sequence, once it is re-checked against the
   new observation (a sequence certified on an older one may no longer be safe: a car
   came into view, a TV moved) and found to settle in its lane under the terminal law
   (:meth:`Failsafe.settles`). Past its end: the terminal law. Where the re-check refuses
   it: the terminal law from now, if the same re-check certifies it.
3. ``emergency``: the terminal law now, braking in the lane at ``terminal_brake``; nothing
   is certified on this step, and it is recorded as such (unless the EV already stands:
   standing still is the safe state, :data:`STANDSTILL`).

Where no failsafe avoids every TV's worst case, the certificate and the re-plan try an
*in-lane* failsafe (``responsible_followers``): it keeps the EV's body in its lane at every
step and leaves out the TVs beside and behind it, which must not run into an EV that
holds its lane (nuPlan's at-fault rules, StVO 5(4), RSS; the safety monitor judges so too).

This module never builds grids itself: the planner hands it a :class:`Scene`, which does.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numba import njit

from agents.ev_model import BicycleModel, PointMassModel
from agents.mpc import GridMPC, MPCSolution, Terminal
from agents.settings import PlannerSettings
from agents.terminal_set import Obstacles, TerminalSets
from gridmpc_env.grid.pipeline import PlannerGrids
from gridmpc_env.observation import TV_COLUMN
from gridmpc_env.tv_model import linear_step

STANDSTILL = 0.1
"""An EV this slow that brakes stands still within a step, and a standing EV is the safe
state of fail-safe planning (nuPlan never blames a stopped ego) [m/s]: the terminal law
holds it there without a re-check the grid's cells could refuse a car stopped close behind."""
LANE_SLACK = 0.15
"""The in-lane failsafe keeps the EV's body this far inside its lane's lines [m] (the
bicycle's heading widens its footprint across the road by a few centimetres)."""
LANE_MARGIN = 0.05
"""How far inside its lane's lines the body must be for the in-lane failsafe to leave out
the TVs behind it [m] (the body's turn between two samples)."""
Trajectory = tuple[np.ndarray, np.ndarray]
"""States (N + 1, 4) and inputs (N, 2)."""


class Scene(NamedTuple):
    """One planning step's view, as the failsafe needs it."""

    grids: Callable[..., PlannerGrids]
    """``grids(guess, offset, skip=None, smpc=False)``: grids and regions around an FMPC
    guess starting ``offset`` steps from now (0 or 1), the TV rows ``skip`` left out of the
    worst case; the SMPC's too only with ``smpc`` (the failsafe needs the FMPC's alone)."""
    obstacles: Callable[..., Obstacles]
    """``obstacles(grids, offset, stops_within=None)``: the terminal set's obstacles for those
    grids and offset; ``stops_within`` [s from now], a known plan's time to a standstill,
    bounds the window of the TVs' lateral reach (else the worst case over any plan)."""
    s_now: float
    """The EV's s at the observation [m]."""
    tvs: np.ndarray
    """The observation's TV rows."""
    phantoms: np.ndarray
    """Rows of unseen vehicles behind the detection range, in the worst case only
    (:meth:`TerminalSets.rear_phantoms`); a ``skip`` mask covers ``tvs``, then these."""


class Failsafe:
    """The stored failsafe of one planner and the ways to renew or replace it."""

    def __init__(
        self, model: PointMassModel | BicycleModel, fmpc: GridMPC, sets: TerminalSets, settings: PlannerSettings,
        lane_centre: Callable[[float], float], reference_speed: float, rng_source: Callable[[], np.random.Generator],
    ) -> None:  # fmt: skip
        self.model = model
        self.fmpc = fmpc
        self.sets = sets
        self.settings = settings
        self.lane_centre = lane_centre
        self.reference_speed = reference_speed
        self.rng = rng_source
        self.dt = sets.dt
        self.reset()

    def reset(self) -> None:
        self.inputs: np.ndarray | None = None
        """Inputs still to apply if the SMPC cannot be certified, (k, 2)."""
        self.refusal = ""
        """Why the last fallback found no failsafe ('' if it found one): the stored sequence's
        re-check, as :meth:`refusal_of_stored` gives it. Diagnostics only."""

    # --- the store ---------------------------------------------------------------------------
    def store(self, inputs: np.ndarray) -> None:
        """Keep ``inputs`` as the failsafe; the first is the one to apply at the next fallback."""
        self.inputs = np.array(inputs, dtype=float)

    def remaining(self) -> np.ndarray:
        return np.zeros((0, 2)) if self.inputs is None else self.inputs

    def pop(self, x0) -> tuple[str, np.ndarray]:
        """The next stored input (shifting the store), or the terminal law past its end."""
        if self.inputs is not None and len(self.inputs) > 0:
            u = self.inputs[0]
            self.inputs = self.inputs[1:]
            return "failsafe", u
        return "terminal_law", self.terminal_law(x0)

    # --- the fallback ------------------------------------------------------------------------
    def fallback(self, x0, scene: Scene) -> tuple[str, np.ndarray, bool]:
        """(applied, input, certified) when the SMPC's input has no failsafe behind it."""
        self.refusal = ""
        if self.settings.replan_failsafe:
            replan = self.replan(x0, scene)
            if replan is not None:
                self.store(replan.u[1:])  # u_0 is applied now
                return "failsafe_replan", replan.u[0], True
        if float(self.model.speed(x0)) <= STANDSTILL:
            self.inputs = None
            return "terminal_law", self.terminal_law(x0), True
        refusal = self.refusal_of_stored(x0, scene)
        if refusal and len(self.remaining()) > 0:
            # Braking in the lane from here is a sequence too: with the store empty, the re-check
            # checks the terminal law from x_0, exactly as it checks a stored one (an empty store
            # has just been checked so). An EV that crept up to a stopped car on a plan ending on
            # the terminal set's row may find that plan a centimetre past the row a step later,
            # and braking at once stops it short of it (rl_hard seed 11053; 59 of the 74 steps
            # that lost the certificate on 11000-11099, 58 such creeps, are certified so, with
            # the same inputs: the terminal law, which the emergency law is wherever the
            # terminal law keeps the body on the road).
            self.inputs = None
            braking = self.refusal_of_stored(x0, scene)
            if not braking:
                return "terminal_law", self.terminal_law(x0), True
            refusal = f"{refusal}; braking now: {braking}"
        if refusal:
            self.inputs, self.refusal = None, refusal
            return "emergency", self.emergency_law(x0), False
        applied, u = self.pop(x0)
        return applied, u, True

    def certify(self, x0, u0, grids: PlannerGrids, scene: Scene) -> tuple[MPCSolution, PlannerGrids]:
        """The FMPC from x_1 = f(x_0, u0) that certifies the SMPC's first input u0, ending
        ``acceptance_margin`` inside the terminal set (and the grids it was solved on). Where
        none avoids every TV's worst case, the in-lane failsafe: the stored one's tail if it
        still holds in the lane (:meth:`reused_in_lane`), else an in-lane FMPC."""
        x1 = self.model.step(x0, u0)
        guess = self.rollout(x1, 1)
        margin = self.settings.acceptance_margin
        s_now = float(x0[0])
        obstacles = scene.obstacles(grids, 1)
        fmpc = self.solve(x1, grids.fmpc_regions, guess, obstacles, s_now, margin)
        if fmpc.feasible:
            return fmpc, grids
        end = guess[0][-1]
        terminal = self.sets.terminal(x1, end, obstacles, s_now, margin)
        outside = max(terminal.s_excess(end[0], end[1]), terminal.min_s - end[0]) > self.settings.regions.rear_margin
        off_centre = not terminal.d_band[0] <= end[2] <= terminal.d_band[1]
        if outside or off_centre:
            # The regions follow the guess, which ends too far outside the terminal set (a TV
            # started to cut in, a lane change is under way): once more around a plan that
            # brakes into it, toward its lane's centre.
            braking = self.braking_rollout(x1, self.settings.horizon_fmpc, terminal)
            retry = scene.grids(braking, 1)
            fmpc = self.solve(x1, retry.fmpc_regions, braking, scene.obstacles(retry, 1), s_now, margin)
            grids = grids._replace(fmpc_strips=retry.fmpc_strips, worst=retry.worst, fmpc_regions=retry.fmpc_regions)
        if not fmpc.feasible:
            in_lane = self.reused_in_lane(x1, guess, scene, s_now, margin)
            if in_lane is None:
                in_lane = self.solve_in_lane(x1, scene, 1, s_now, margin)
            if in_lane is not None and in_lane.feasible:
                fmpc = in_lane
        return fmpc, grids

    def reused_in_lane(
        self, x1, candidate: Trajectory, scene: Scene, s_now: float, margin: float
    ) -> MPCSolution | None:
        """``candidate``, the stored failsafe after its first input from x_1 and extended by
        the terminal law (``rollout(x1, 1)``), if it certifies x_1 in the lane
        (``reuse_in_lane_failsafe``): the shifted sequence of the recursive-feasibility
        argument (3.6), checked as :meth:`recheck` checks a stored one, ``margin`` inside the
        terminal set; None if it does not."""
        if not (self.settings.reuse_in_lane_failsafe and self.settings.responsible_followers) or self.inputs is None:
            return None
        start = time.perf_counter()
        if not self.holds_in_lane(x1, candidate, scene, 1, s_now, margin):
            return None
        return MPCSolution(True, candidate[1], candidate[0], "", (time.perf_counter() - start) * 1e3, 0)

    def replan(self, x0, scene: Scene) -> MPCSolution | None:
        """An FMPC from x_0: if feasible, its first input is as safe as the stored failsafe's
        (its tail is a failsafe from x_1) and, planned on today's TVs, usually gentler; before
        any failsafe exists it certifies the EV from here on. It is warm-started by the stored
        failsafe (else the terminal law), then, if that fails, by a braking plan into the
        terminal set: the regions follow the guess, and a state too close behind a car needs
        a plan that drops back."""
        guess = self.rollout(x0, 0)
        for attempt in range(2):
            grids = scene.grids(guess, 0)
            obstacles = scene.obstacles(grids, 0)
            # ``acceptance_margin`` inside the set first, as the FMPC that certifies the SMPC:
            # a plan to its very edge (a creep up to a stopped car) leaves the next step none.
            replan = self._margin_first(functools.partial(self.solve, x0, grids.fmpc_regions, guess, obstacles))
            if replan is not None and replan.feasible:
                return replan
            if attempt == 0:
                terminal = self.sets.terminal(x0, guess[0][-1], obstacles)
                guess = self.braking_rollout(x0, self.settings.horizon_fmpc, terminal)
        # The in-lane FMPC as well. The set's stopping rows are tangents, so an end between
        # two of them may lie up to a few decimetres past the true stopping limit, and the
        # terminal law carries that end out of the rows a step later: the re-check refuses
        # it (rl_hard seed 7047).
        in_lane = self._margin_first(functools.partial(self.solve_in_lane, x0, scene, 0))
        return in_lane if in_lane is not None and in_lane.feasible else None

    def _margin_first(self, solve: Callable[..., MPCSolution | None]) -> MPCSolution | None:
        """``solve(margin=acceptance_margin)``, else (None or infeasible) ``solve(margin=0)``."""
        found = solve(margin=self.settings.acceptance_margin)
        if (found is None or not found.feasible) and self.settings.acceptance_margin > 0:
            found = solve(margin=0.0)
        return found

    def recheck(self, x0, scene: Scene) -> bool:
        """Whether the stored failsafe, extended by the terminal law to the FMPC's horizon,
        still avoids the worst-case occupancy of the TVs seen now and ends in today's
        terminal set (phantoms included); or, if it brings the EV's body into one lane and
        keeps it there, does so leaving out the TVs beside and behind it from then on
        (``responsible_followers``).

        The check is against the occupied cells themselves (eq. 3.17-3.18), not the convex
        regions around the sequence: a failsafe that bends back across a lane line (a lane
        change undone) may leave the convex region of a step that its path keeps clear of
        every occupied cell, and refusing it then leaves nothing but braking in mid-change."""
        return self.refusal_of_stored(x0, scene) == ""

    def refusal_of_stored(self, x0, scene: Scene) -> str:
        """Why :meth:`recheck` refuses the stored failsafe ('' if it holds): what the sequence
        violates against every TV's worst case, then (``responsible_followers``) in its lane."""
        states, inputs = self.rollout(x0, 0)
        grids = scene.grids((states, inputs), 0)
        obstacles = scene.obstacles(grids, 0, self.stops_within(states, 0))
        terminal = self.sets.terminal(x0, states[-1], obstacles, exact=True)
        every = self.refusal_unsolved(x0, (states, inputs), terminal, grids)
        if not every or not self.settings.responsible_followers:
            return every
        in_lane = self.refusal_in_lane(x0, (states, inputs), scene, 0)
        return f"every TV: {every}; in lane: {in_lane}" if in_lane else ""

    def holds_in_lane(self, x_start, trajectory: Trajectory, scene: Scene, offset: int, s_now=None, margin=0.0) -> bool:
        """Whether ``trajectory`` from x_start (``offset`` steps from now) brings the EV's body
        into one lane (:meth:`lane_entry`) and avoids the worst-case occupancy of every TV
        but those beside and behind it once it is inside, ending ``margin`` inside today's
        terminal set: a stored failsafe the responsible-followers rule accepts."""
        return self.refusal_in_lane(x_start, trajectory, scene, offset, s_now, margin) == ""

    def refusal_in_lane(
        self, x_start, trajectory: Trajectory, scene: Scene, offset: int, s_now=None, margin=0.0
    ) -> str:
        """Why :meth:`holds_in_lane` refuses ``trajectory`` ('' if it holds)."""
        states = trajectory[0]
        entry = self.lane_entry(states)
        if entry is None:
            return "the body does not end inside one lane"
        grids = scene.grids(trajectory, offset, self.behind(scene, entry[0]))
        obstacles = scene.obstacles(grids, offset, self.stops_within(states, offset))
        terminal = self.sets.terminal(x_start, states[-1], obstacles, s_now, margin, exact=True)
        return self.refusal_unsolved(x_start, trajectory, terminal, grids)

    def stops_within(self, states: np.ndarray, offset: int) -> float:
        """Seconds from now until a plan of ``states`` (from ``offset`` steps from now) stands
        still: its steps, then the terminal law's braking from its last speed."""
        return (offset + len(states) - 1) * self.dt + float(self.model.speed(states[-1])) / self.sets.terminal_brake

    def refusal_unsolved(self, x_start, trajectory: Trajectory, terminal: Terminal, grids: PlannerGrids) -> str:
        """Why a sequence not solved on this observation (stored, or reused) is not a failsafe
        here ('' if it is): the exact model's path must avoid the worst-case occupied cells of
        ``grids`` and end in ``terminal`` (:meth:`GridMPC.verify`), and settle there
        (:meth:`settles`)."""
        states, inputs = trajectory
        violation = self.fmpc.verify(x_start, inputs, None, terminal, (grids.worst, grids.fmpc_strips))
        if violation:
            return violation
        return "" if self.settles(states[-1], terminal) else "the terminal law drifts out of the set's band"

    def settles(self, end, terminal: Terminal) -> bool:
        """Whether the terminal law, braking from a failsafe's last state to a standstill,
        keeps d inside the terminal set's band (to ``constraint_tolerance``): the set is
        invariant under the law only from a state that no longer drifts across the road.
        The FMPC pins its last state's heading (v_d) to the lane's; a sequence re-checked or
        reused without a solve is not pinned (its end may still move across the road: a
        proposal that turned the EV, followed by the stored tail, ends in the band but drifts
        out of it, and out of its lane, after the horizon)."""
        low, high = terminal.d_band
        if not (np.isfinite(low) or np.isfinite(high)):
            return True  # the thesis' set leaves d free
        tail = self.terminal_law_rollout(end, self.steps_to_stand(end))[0][1:, 2]
        tol = self.settings.solver.constraint_tolerance
        return bool(np.all((tail >= low - tol) & (tail <= high + tol)))

    def solve_in_lane(self, x_start, scene: Scene, offset: int, s_now=None, margin=0.0) -> MPCSolution | None:
        """The in-lane failsafe (``responsible_followers``): an FMPC that brings the EV's body
        into one lane and keeps it there, on regions that leave out the TVs beside and behind
        it from the step its body is inside (before, while it spans two lanes, they count:
        a TV may touch a side that sticks into its lane), warm-started by braking into that
        lane. From inside a lane, that lane; from across a line, the lane of the EV's centre,
        then the other. None if it does not apply (the setting is off)."""
        if not self.settings.responsible_followers:
            return None
        n = self.settings.horizon_fmpc
        solution = None
        inside = self.lane_band(x_start) is not None
        for centre in self.lanes_touched(x_start):
            guess = self.terminal_law_rollout(x_start, n) if inside else self.braking_into(x_start, n, centre)
            entry = self.lane_entry(guess[0])
            if entry is None:
                continue  # its lateral bounds cannot bring the body into this lane in time
            first, band = entry
            skip = self.behind(scene, first)
            for attempt in range(2):
                grids = scene.grids(guess, offset, skip)
                obstacles = scene.obstacles(grids, offset)
                terminal = self.sets.terminal(x_start, guess[0][-1], obstacles, s_now, margin)
                d_band = (max(terminal.d_band[0], band[0]), min(terminal.d_band[1], band[1]))
                terminal = terminal._replace(lane=band, lane_from=max(first, 1), d_band=d_band)
                v_ref = min(self.reference_speed, terminal.max_speed)
                solution = self.fmpc.solve(x_start, grids.fmpc_regions, float(np.mean(band)), v_ref, guess, terminal,
                                           rng=self.rng())  # fmt: skip
                if solution.feasible and (first == 0 or self.in_lane_holds(x_start, solution, scene, offset, terminal)):
                    return solution
                if solution.feasible:
                    # Solved, but the TVs behind reach the body before it is inside the lane: not
                    # a failsafe. Returned as it was, it would count as one if the loop ended
                    # here (development seed 922003: a side violation, then emergency braking
                    # across the line with a faster car behind).
                    solution = self.fmpc.refused("in-lane: the cars behind reach the body before it is in the lane")
                if attempt == 0:
                    guess = self.braking_rollout(x_start, n, terminal)
                    if self.lane_entry(guess[0]) != entry:
                        break  # the braking guess enters the lane later: its regions would not fit
        return solution

    def lanes_touched(self, x) -> list[float]:
        """Centres of the lanes the EV's body is in: its own lane's, then (across a line) the
        neighbour's on the side it sticks into."""
        d = float(x[2])
        own = self.lane_centre(d)
        if self.lane_band(x) is not None:
            return [own]
        side = np.sign(d - own)
        other = own + side * self.sets.geometry.lane_width
        inside = self.sets.ego_width / 2 <= other <= self.sets.geometry.width - self.sets.ego_width / 2
        return [own, other] if inside and side != 0 else [own]

    def lane_entry(self, states: np.ndarray) -> tuple[int, tuple[float, float]] | None:
        """(k, band): the first state x_k from which the EV's body (turned as the model turns
        it) stays inside the lane the last state is in, ``LANE_MARGIN`` inside its lines, and
        band, the range of d that keeps the upright body inside that lane; None if the last
        state is not inside."""
        band = self.lane_band(states[-1])
        if band is None:
            return None
        _, half_d = self.model.footprint_half(states, 0.0)
        centre = self.lane_centre(float(states[-1, 2]))
        lo, hi = centre - self.sets.geometry.lane_width / 2, centre + self.sets.geometry.lane_width / 2
        inside = (states[:, 2] - half_d >= lo + LANE_MARGIN) & (states[:, 2] + half_d <= hi - LANE_MARGIN)
        if not inside[-1]:
            return None
        first = len(inside) - int(np.argmin(inside[::-1])) if not inside.all() else 0
        return first, band

    def in_lane_holds(self, x_start, solution: MPCSolution, scene: Scene, offset: int, terminal: Terminal) -> bool:
        """Whether an in-lane FMPC's solution is certified as the rule that lets it leave out
        the TVs behind asks: its body is inside the lane from some state x_k on, and it avoids
        their worst case up to and with x_k (the interval before x_k the body may still span
        two lanes). The QP bounds the upright body from ``terminal.lane_from``; the turned body
        may enter a step later, and the TVs behind are then held one step longer."""
        entry = self.lane_entry(solution.x)
        if entry is None:
            return False
        first = entry[0]
        if first + 1 <= terminal.lane_from:
            return True  # the regions it was solved on held them that long
        grids = scene.grids((solution.x, solution.u), offset, self.behind(scene, first))
        check = terminal._replace(lane=None)  # lane_entry: in the lane from x_first
        return self.fmpc.verify(x_start, solution.u, None, check, (grids.worst, grids.fmpc_strips)) == ""

    def lane_band(self, x) -> tuple[float, float] | None:
        """The range of d that keeps the EV's body inside the lane it is in, if it is inside now.
        Inside means within the band up to the solver's ``constraint_tolerance``, as the
        verification of the in-lane FMPC, which holds d in this band, accepts it: a failsafe
        certified at the band's edge must still count as in the lane when it is re-checked a
        step later (the body's own test, :meth:`lane_entry`, keeps ``LANE_MARGIN``)."""
        centre = self.lane_centre(float(x[2]))
        slack = (self.sets.geometry.lane_width - self.sets.ego_width) / 2 - LANE_SLACK
        tol = self.settings.solver.constraint_tolerance
        if slack <= 0 or abs(float(x[2]) - centre) > slack + tol:
            return None
        return centre - slack, centre + slack

    def behind(self, scene: Scene, entry: int = 0) -> np.ndarray:
        """TV rows (then phantom rows) beside or behind the EV now (rear behind its front): while the EV holds its
        lane, such a TV may only run into its side or rear, which is on that TV. With
        ``entry`` > 0 (the first state x_entry whose body is inside the lane), per FMPC step
        (rows x steps): held up to and with x_entry, left out after it (before, the body spans
        two lanes; x_entry closes the interval in which it may still)."""
        rows = np.concatenate([scene.tvs, scene.phantoms.astype(scene.tvs.dtype)])
        present = rows[:, TV_COLUMN["presence"]] > 0
        behind = present & ~self.sets.ahead_of_front(rows, scene.s_now)
        if entry <= 0:
            return behind
        steps = np.arange(1, self.settings.horizon_fmpc + 1) > entry
        return behind[:, None] & steps[None, :]

    def solve(self, x_start, regions, guess: Trajectory, obstacles: Obstacles, s_now=None, margin=0.0) -> MPCSolution:
        """The FMPC toward the terminal set of the lane its guess ends in, ``margin`` inside it."""
        terminal = self.sets.terminal(x_start, guess[0][-1], obstacles, s_now, margin)
        v_ref = min(self.reference_speed, terminal.max_speed)
        d_ref = self.target_d(x_start, terminal)
        return self.fmpc.solve(x_start, regions, d_ref, v_ref, guess, terminal, rng=self.rng())

    def target_d(self, x_start, terminal: Terminal) -> float:
        """Where the failsafe heads across the road: the centre of its terminal set's band, or,
        with none (the thesis' set), the centre of the lane it starts in."""
        if np.all(np.isfinite(terminal.d_band)):
            return float(np.mean(terminal.d_band))
        return self.lane_centre(float(x_start[2]))

    # --- rollouts (guesses and the terminal law) ---------------------------------------------
    def rollout(self, x_start, skip: int) -> Trajectory:
        """The stored failsafe's inputs after the first ``skip``, rolled out from x_start and
        extended to the FMPC's horizon by the terminal law."""
        n = self.settings.horizon_fmpc
        u = self.remaining()[skip : skip + n]
        x = self.model.rollout(x_start, u)
        if len(u) < n:
            tail_x, tail_u = self.terminal_law_rollout(x[-1], n - len(u))
            x, u = np.concatenate([x, tail_x[1:]]), np.concatenate([u, tail_u])
        return x, u

    def terminal_law(self, x) -> np.ndarray:
        """Keep the lane and brake to a standstill at ``terminal_brake`` (the safe state)."""
        return np.array([self.terminal_accel(x), self.model.lateral_hold(x, self.lane_centre(float(x[2])))])

    def emergency_law(self, x) -> np.ndarray:
        """The terminal law, unless its gentle lateral hold would carry the EV's body over a
        road edge before it stands; then braking as it does but seeking the lane's centre
        briskly (``lateral_seek``). Nothing is certified on an emergency step, so nothing else
        keeps the body on the road (stock seed 21000, shielded SAC: highway-env's traffic broke
        the certificate at d = 10.6 m on a 12 m road, the EV heading for the edge at 1.1 m/s,
        and the hold's -0.01 rad of steering let it leave the road)."""
        d = self.terminal_law_rollout(x, self.steps_to_stand(x))[0][:, 2]
        half, width = self.sets.ego_width / 2, self.sets.geometry.width
        if np.all((d >= half) & (d <= width - half)):
            return self.terminal_law(x)
        return np.clip(self.seek_law(x, self.lane_centre(float(x[2]))), self.model.u_min, self.model.u_max)

    def seek_law(self, x, centre: float) -> np.ndarray:
        """Braking as the terminal law does, heading for ``centre`` briskly (``lateral_seek``)."""
        return np.array([self.terminal_accel(x), self.model.lateral_seek(x, centre)])

    def steps_to_stand(self, x) -> int:
        """Steps of the terminal law's braking from x to a standstill (one more: it stands)."""
        return math.ceil(float(self.model.speed(x)) / (self.sets.terminal_brake * self.dt)) + 1

    def terminal_accel(self, x) -> float:
        """The terminal law's braking: ``terminal_brake``, or what stops the EV within the step."""
        return -min(self.sets.terminal_brake, float(self.model.speed(x)) / self.dt)

    def terminal_law_rollout(self, x_start, n: int) -> Trajectory:
        return self.braking_into(x_start, n, None)

    def braking_into(self, x_start, n: int, centre: float | None) -> Trajectory:
        """The terminal law from x_start for n steps; with ``centre``, braking as it does but
        heading for that lane's centre briskly (``lateral_seek``), as a failsafe from across a
        lane line must, into the lane within its horizon."""
        if isinstance(self.model, PointMassModel) and not plain_loops:
            geometry = self.sets.geometry
            return _point_mass_braking(
                self.model.a, self.model.b, self.model.u_min, self.model.u_max, np.asarray(x_start, dtype=float), n,
                0.0 if centre is None else float(centre), centre is not None, float(self.sets.terminal_brake),
                float(self.dt), float(geometry.lane_width), int(geometry.lanes),
            )  # fmt: skip
        x = np.empty((n + 1, 4))
        u = np.empty((n, 2))
        x[0] = x_start
        for k in range(n):
            law = self.terminal_law(x[k]) if centre is None else self.seek_law(x[k], centre)
            u[k] = np.clip(law, self.model.u_min, self.model.u_max)
            x[k + 1] = self.model.step(x[k], u[k])
        return x, u

    def braking_rollout(self, x_start, n: int, terminal: Terminal) -> Trajectory:
        """Constant deceleration (at most the EV's) that ends 2 m inside the terminal set's rear
        bound at no more than ``terminal.max_speed``, toward the set's lane: an FMPC guess."""
        horizon = n * self.dt
        s0, v0 = float(x_start[0]), float(self.model.speed(x_start))
        accel = (min(terminal.max_speed, v0) - v0) / horizon
        rear = terminal.rear_at(max(v0 + accel * horizon, 0.0))
        if np.isfinite(rear):
            accel = min(accel, 2.0 * (rear - 2.0 - s0 - v0 * horizon) / horizon**2)
        accel = float(np.clip(accel, self.model.u_min[0], 0.0))
        d_lane = self.target_d(x_start, terminal)
        if isinstance(self.model, PointMassModel) and not plain_loops:
            model = self.model
            x0 = np.asarray(x_start, dtype=float)
            return _point_mass_decelerating(model.a, model.b, model.u_min, model.u_max, x0, n, accel, float(d_lane),
                                            float(self.dt))  # fmt: skip
        x = np.empty((n + 1, 4))
        u = np.empty((n, 2))
        x[0] = x_start
        for k in range(n):
            lateral = self.model.lateral_hold(x[k], d_lane)
            a_k = accel if self.model.speed(x[k]) + accel * self.dt >= 0 else -float(self.model.speed(x[k])) / self.dt
            u[k] = np.clip([a_k, lateral], self.model.u_min, self.model.u_max)
            x[k + 1] = self.model.step(x[k], u[k])
        return x, u


plain_loops = False
"""Run the point mass's braking rollouts as the Python loops (the compiled ones' reference)."""


@njit(cache=True)
def _clip(value: float, low: float, high: float) -> float:
    """np.clip of one number."""
    return low if value < low else (high if value > high else value)


@njit(cache=True)
def _point_mass_braking(a, b, u_min, u_max, x_start, n, centre, seek, terminal_brake, dt, lane_width, lanes):
    """Failsafe.braking_into's loop for the point mass, compiled: the terminal law (braking at
    ``terminal_brake`` to a standstill, PointMassModel.lateral_hold toward the centre of the
    lane the EV is in, or lateral_seek toward ``centre``), clipped, then A x + B u with
    numpy's sums (``linear_step``); the same floats as the loop (tested)."""
    x = np.empty((n + 1, 4))
    u = np.empty((n, 2))
    x[0] = x_start
    for k in range(n):
        s_dot, d, d_dot = x[k, 1], x[k, 2], x[k, 3]
        accel = -min(terminal_brake, s_dot / dt)
        if seek:
            lateral = -1.5 * (d - centre) - 2.4 * d_dot
        else:
            lane = min(max(math.floor(d / lane_width), 0), lanes - 1)
            lateral = -0.2 * (d - (lane + 0.5) * lane_width) - 0.8 * d_dot
        u[k, 0], u[k, 1] = _clip(accel, u_min[0], u_max[0]), _clip(lateral, u_min[1], u_max[1])
        linear_step(a, b, x[k], u[k], x[k + 1])
    return x, u


@njit(cache=True)
def _point_mass_decelerating(a, b, u_min, u_max, x_start, n, accel, d_lane, dt):
    """Failsafe.braking_rollout's loop for the point mass, compiled: ``accel`` until the next
    step would reverse, then the stop within it; PointMassModel.lateral_hold toward d_lane."""
    x = np.empty((n + 1, 4))
    u = np.empty((n, 2))
    x[0] = x_start
    for k in range(n):
        speed = x[k, 1]
        a_k = accel if speed + accel * dt >= 0 else -speed / dt
        lateral = -0.2 * (x[k, 2] - d_lane) - 0.8 * x[k, 3]
        u[k, 0], u[k, 1] = _clip(a_k, u_min[0], u_max[0]), _clip(lateral, u_min[1], u_max[1])
        linear_step(a, b, x[k], u[k], x[k + 1])
    return x, u
