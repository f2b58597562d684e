"""Planner settings: frozen dataclasses with units; ``configs/agents/*.yaml`` override them."""

from __future__ import annotations

import contextlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from gridmpc_env._validation import as_dict, build, check, deep_merge
from gridmpc_env.grid.settings import RegionSettings
from gridmpc_env.scenarios import read_yaml, resolve_config


@dataclass(frozen=True)
class MPCWeights:
    """Cost weights of one MPC (eq. 2.14a / 2.15a); states [s, v, d, v_d or phi]."""

    speed: float = 1.0
    """Weight on (v - v_ref)^2 [(m/s)^-2]."""
    lateral: float = 0.6
    """Weight on (d - d_ref)^2 [m^-2]."""
    lateral_rate: float = 1.0
    """Weight on v_d^2 (point mass) or phi^2 (bicycle) [(m/s)^-2 or rad^-2]."""
    accel: float = 0.5
    """Weight on the longitudinal input squared [(m/s^2)^-2]."""
    lateral_input: float = 4.0
    """Weight on a_d^2 (point mass) [(m/s^2)^-2]; for the bicycle it multiplies delta^2 by 1e4."""
    terminal: float = 5.0
    """Terminal weight S = terminal * Q [-]."""

    def __post_init__(self) -> None:
        for name in ("speed", "lateral", "lateral_rate", "accel", "lateral_input", "terminal"):
            check(getattr(self, name) >= 0, name, f"must be >= 0, got {getattr(self, name)}")
        check(self.accel > 0 and self.lateral_input > 0, "accel", "input weights must be > 0 (strictly convex QP)")


@dataclass(frozen=True)
class SolverSettings:
    """OSQP options (the QPs of both MPCs, and each SQP iteration of the nonlinear ones)."""

    eps_abs: float = 1e-5
    """Absolute tolerance [-]."""
    eps_rel: float = 1e-5
    """Relative tolerance [-]."""
    max_iter: int = 4000
    """Iteration limit; reaching it counts as infeasible [-]."""
    polish: bool = True
    """Polish the solution (accurate active constraints)."""
    infeasibility_certificate: bool = True
    """Refuse a point-mass FMPC's QP without OSQP when plane geometry proves it infeasible
    (:mod:`agents.infeasibility`): the same verdict in microseconds instead of hundreds of
    OSQP iterations. The solves after it start from another OSQP iterate, so a few later
    solutions that end at the verification's tolerance come out the other way (off: the
    decisions of the failsafe campaign's planner, ``c368504``)."""
    constraint_tolerance: float = 1e-3
    """A solution is accepted only if its simulated trajectory violates no constraint by
    more than this [m, m/s] (a solver status alone is not trusted)."""
    sqp_iterations: int = 3
    """SQP iterations of the nonlinear (bicycle) problems [-]."""
    fail_rate: float = 0.0
    """Fault injection: fraction of solves that fail [-] (robustness studies)."""
    fault_kind: Literal["fail", "timeout"] = "fail"
    """``fail``: the solve reports failure at once; ``timeout``: it runs, and its result is
    discarded as if it came after the deadline."""
    fault_target: Literal["both", "smpc", "fmpc"] = "both"
    """Which MPC the faults hit."""

    def __post_init__(self) -> None:
        check(self.eps_abs > 0 and self.eps_rel > 0, "eps_abs", "tolerances must be > 0")
        check(self.max_iter >= 10, "max_iter", f"must be >= 10, got {self.max_iter}")
        check(self.constraint_tolerance > 0, "constraint_tolerance", "must be > 0")
        check(self.sqp_iterations >= 1, "sqp_iterations", f"must be >= 1, got {self.sqp_iterations}")
        check(0.0 <= self.fail_rate <= 1.0, "fail_rate", f"must lie in [0, 1], got {self.fail_rate}")


@dataclass(frozen=True)
class LanePolicySettings:
    """The thesis' reference-lane rules (4.1)."""

    occupied_ahead: float = 20.0
    """Change lane when a TV's centre is less than this far ahead in the reference lane [m]."""
    passed_by: float = 15.0
    """Return in front of a passed TV once the EV's centre is this far ahead of it [m]."""
    clear_behind: float = 10.0
    """A target lane must also be free this far behind the EV's centre [m]."""
    headway: float = 0.0
    """Also change lane for a TV slower than the reference speed closer than ``occupied_ahead``
    plus this time gap at the EV's speed [s]. 0 is the thesis' rule. The FMPC's terminal
    set keeps the EV a stopping distance behind a TV that may brake at its bound (about 2 s
    at 20 m/s in highway-env's traffic), so behind such a TV the thesis' 20 m rule never fires."""
    speed_gain: float = 1.0
    """With ``headway``: a lane is worth changing to only if its nearest TV within that
    reach is faster than the one ahead by this much (or there is none) [m/s]."""

    def __post_init__(self) -> None:
        for name in ("occupied_ahead", "passed_by", "clear_behind"):
            check(getattr(self, name) >= 0, name, f"must be >= 0 m, got {getattr(self, name)}")
        check(self.headway >= 0, "headway", f"must be >= 0 s, got {self.headway}")
        check(self.speed_gain >= 0, "speed_gain", f"must be >= 0 m/s, got {self.speed_gain}")


@dataclass(frozen=True)
class PlannerSettings:
    """Everything the SMPC + FMPC planner needs beyond the env's own config."""

    horizon_smpc: int = 12
    """N_SMPC [-]."""
    horizon_fmpc: int = 12
    """N_FMPC [-]."""
    smpc: MPCWeights = field(default_factory=MPCWeights)
    fmpc: MPCWeights = field(default_factory=lambda: MPCWeights(speed=0.5, terminal=2.0))
    solver: SolverSettings = field(default_factory=SolverSettings)
    regions: RegionSettings = field(default_factory=lambda: RegionSettings(rear_margin=4.0, front_margin=2.0))
    lane_policy: LanePolicySettings = field(default_factory=LanePolicySettings)
    p_threshold: float | None = None
    """Override of the env's grid p_th (the p_th sweep); None keeps the env's value."""
    heading_pad: float = 0.01
    """Extra heading error [rad] assumed when padding the bicycle's footprint."""
    terminal_brake: float | None = None
    """Largest deceleration of the terminal control law past the failsafe sequence [m/s^2];
    None: the EV's own braking bound (``ego.accel``). The terminal set's gap is sized for it
    (``TerminalSets.braking_margin``): the harder the EV brakes, the closer it may follow."""
    acceptance_margin: float = 2.0
    """The FMPC that certifies an SMPC input ends this far inside the terminal set's s-range
    [m], so that the state stays clear of the edge where the only failsafe brakes fully."""
    replan_failsafe: bool = True
    """When the SMPC's input is refused, re-plan the failsafe by an FMPC from x_0 and apply
    its first input; False applies the stored failsafe, as the thesis does."""
    shield_search: int = 0
    """``shield:<agent>`` only: where the FMPC refuses an agent's input, bisect this many times
    on the acceleration between the failsafe's first input and the proposal's (the lateral
    input stays the failsafe's) for the certified input closest to it, each candidate under
    the same certificate (a minimal intervention: 2 halves the shielded agents' jerk on hard
    traffic, docs/rl.md); 0 applies the failsafe's input as is. Opt-in until a declared run
    has checked it: on rl_hard's seeds 7000-7099 it led shield:sac once (seed 7047) to an
    in-lane replan at the terminal set's very edge, which the next re-check refused (an
    emergency braking the monitor flagged); that replan keeps ``acceptance_margin`` now."""
    smpc_rear_bound: bool = False
    """The SMPC's last state must be able to stop behind the TVs ahead (worst case, as the
    FMPC's terminal set): the EV follows a slower TV smoothly instead of closing in and
    being braked by the failsafe. False is the thesis' SMPC, which closes in to the lane
    policy's 20 m and swerves; use it with ``lane_policy.headway``."""
    responsible_followers: bool = True
    """When no failsafe avoids every TV's worst case, try one that keeps the EV's body in its
    lane and leaves out the TVs beside and behind it (rear behind its front): they must not
    run into it (nuPlan never blames an ego hit from behind or from the side while it holds
    its lane; RSS puts it on them). False is the thesis' FMPC, which avoids the worst case of
    every TV, and with a fast car behind or a car beside finds none."""
    reuse_in_lane_failsafe: bool = True
    """Before it solves an in-lane FMPC to certify the SMPC's input, try the stored failsafe's
    tail from x_1 (extended by the terminal law), as the re-check of a stored failsafe
    accepts it, ``acceptance_margin`` inside the terminal set: the candidate thesis 3.6's
    recursive feasibility rests on. With many TVs around (a car behind in the lane) the
    in-lane FMPC certifies nearly every step, and its QP is the largest part of the step;
    the stored sequence is then not re-optimized (a re-plan still is). False solves it."""
    speed_governor: bool = True
    """Lower the SMPC's speed reference to the fastest cruise whose end the FMPC's terminal set
    accepts (the EV slows in time for a car that may cut in or brake, or for the end of
    what it can see); False is the thesis' SMPC, which tracks the reference speed."""
    governor_brake: float = 1.5
    """The governor's speed is the fastest from which braking this hard through the SMPC's
    horizon ends in the terminal set [m/s^2]; 0 asks it of a cruise (more failsafe braking
    to spare, lower speed)."""
    keep_lane_retry: bool = False
    """If the SMPC toward another reference lane is infeasible, solve it once more keeping
    the EV's lane (the lane change waits); False gives such steps to the failsafe."""
    wait_uncertified_lane_change: bool = True
    """If the FMPC cannot certify the first input of an SMPC toward another lane, solve the
    SMPC once more keeping the EV's lane and apply it if the FMPC certifies that: the lane
    change waits. False (the thesis) gives such steps to the failsafe, which brakes; a lane
    change that is refused step after step then brakes the EV down."""
    lane_change_wait: float = 1.0
    """How long a lane change the FMPC refused waits before the SMPC heads for the other
    lane again (with ``wait_uncertified_lane_change``) [s]."""
    phantoms: bool = True
    """Hold the failsafe against a stopped obstacle just beyond the detection range in every
    lane (fail-safe planning's standard assumption: the sensors cannot tell that road free).
    False is the thesis', which plans on what it sees only."""
    rear_phantoms: bool = True
    """Hold the failsafe also against a car just behind the rear detection range in every
    lane, driving at the TVs' top speed (with ``phantoms``): a lane change needs room for what
    may come from behind unseen. False plans on the cars behind it sees only."""
    phantom_length: float = 5.0
    """Length assumed of an unseen obstacle [m]: its centre may be just beyond the range, its
    rear half this closer. 5 m: the longest vehicle of our scenarios; traffic with trucks
    needs more (16.5 m: the longest articulated vehicle EU Directive 96/53/EC allows)."""
    terminal_speed_cap: bool = False
    """Also bound v_N by the slowest TV the terminal set holds the EV behind (the thesis'
    v_N <= v_TV*, 3.3); False lets the stopping condition alone decide, which a failsafe
    can reach within its horizon whenever stopping is physically possible."""
    beside_margin: float = 0.5
    """A TV counts as beside the EV (it may not cut in ahead of it) only if its rear is this
    far behind the EV's front [m]: the road frame's scale on curves and the EV's heading move
    the bodies' extents by tenths of a metre."""
    terminal_gap: float = 1.0
    """Bumper gap the FMPC's terminal state keeps behind a TV that may cut in [m]."""
    cut_in_margin: float = 0.6
    """A TV may cut in if its worst-case body comes this close to an EV at its lane centre [m]."""
    edge_margin: float = 0.05
    """Distance the EV's body keeps from the road edges [m] (more than the constraint
    tolerance, so a solution at its bound never touches the edge)."""

    def __post_init__(self) -> None:
        check(self.horizon_smpc >= 2, "horizon_smpc", f"must be >= 2, got {self.horizon_smpc}")
        check(self.horizon_fmpc >= 2, "horizon_fmpc", f"must be >= 2, got {self.horizon_fmpc}")
        check(self.p_threshold is None or self.p_threshold > 0, "p_threshold", "must be > 0")
        check(self.heading_pad >= 0, "heading_pad", f"must be >= 0 rad, got {self.heading_pad}")
        brake = self.terminal_brake
        check(brake is None or brake > 0, "terminal_brake", f"must be > 0 m/s^2 or null, got {brake}")
        tol = self.solver.constraint_tolerance
        check(self.edge_margin > tol, "edge_margin", f"must exceed solver.constraint_tolerance ({tol})")
        check(self.acceptance_margin >= 0, "acceptance_margin", f"must be >= 0 m, got {self.acceptance_margin}")
        check(self.terminal_gap >= 0, "terminal_gap", f"must be >= 0 m, got {self.terminal_gap}")
        check(self.phantom_length > 0, "phantom_length", f"must be > 0 m, got {self.phantom_length}")
        check(self.lane_change_wait >= 0, "lane_change_wait", f"must be >= 0 s, got {self.lane_change_wait}")
        check(self.beside_margin >= 0, "beside_margin", f"must be >= 0 m, got {self.beside_margin}")
        check(self.governor_brake >= 0, "governor_brake", f"must be >= 0 m/s^2, got {self.governor_brake}")
        check(self.cut_in_margin >= 0, "cut_in_margin", f"must be >= 0 m, got {self.cut_in_margin}")
        check(self.shield_search >= 0, "shield_search", f"must be >= 0, got {self.shield_search}")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None) -> PlannerSettings:
        return build(cls, data)

    def to_dict(self) -> dict[str, Any]:
        return as_dict(self)


AgentKind = Literal["smpc", "smpc_fmpc"]


def load_agent_config(name_or_path: str | Path | None, overrides: Mapping[str, Any] | None = None) -> PlannerSettings:
    """Planner settings from ``configs/agents/<name>.yaml`` or a YAML path (None: defaults)."""
    data = {} if name_or_path is None else read_yaml(resolve_config("agents", name_or_path, "agent config"))
    if overrides:
        data = deep_merge(data, overrides)
    return PlannerSettings.from_dict(data)


def parse_overrides(items: Sequence[str], label: str = "--set") -> dict[str, Any]:
    """``KEY=VALUE`` strings to a dict, each VALUE read as YAML (``3e-4``, ``true``, ``[64, 64]``);
    a ValueError, starting with ``label``, names a bad item."""
    import yaml

    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"{label} expects KEY=VALUE, got '{item}'")
        try:
            parsed = yaml.safe_load(value)
        except yaml.YAMLError:
            raise ValueError(f"{label} {key}: '{value}' is not a valid value") from None
        if isinstance(parsed, str):  # YAML 1.1 reads 3e-4 as a string
            with contextlib.suppress(ValueError):
                parsed = float(parsed)
        out[key] = parsed
    return out
