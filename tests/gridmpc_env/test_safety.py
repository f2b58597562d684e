"""The simulator's safety judges: reachable sets, the monitor, at-fault contacts, body
distances. Checked against closed forms, brute-force simulation and constructed cases;
none of them shares code with the planner."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import gridmpc_env.safety
from gridmpc_env.env import unwrap
from gridmpc_env.safety import Fallback, SafetyMonitor, reach
from gridmpc_env.safety.geometry import polygon_distance, time_to_contact

LONG = (-3.0, 2.0, 0.0, 40.0)  # the default TV model: a in [-3, 2] m/s^2, v in [0, 40] m/s
LANE = 1.75


def _env(ego_speed: float, tvs: list[dict], model: str = "point_mass", lanes: int = 2, **config):
    data = {"traffic": None, "duration": 20.0, "road": {"lanes": lanes}, "tv_behaviour": {"responsible": False},
            "ego": {"model": model, "s": 100.0, "d": LANE, "speed": ego_speed, "reference_speed": ego_speed},
            "tvs": [{"maneuver": "lk", **tv} for tv in tvs], **config}  # fmt: skip
    env = gym.make("gridmpc-highway-v0", config=data)
    env.reset(seed=0)
    return env, unwrap(env)


def _check(base, inputs=None, brake: float = 6.0):
    """The monitor's verdict on holding ``inputs`` (physical, (k, 2); none: brake now)."""
    inputs = np.zeros((0, 2)) if inputs is None else np.asarray(inputs, dtype=float)
    return SafetyMonitor(base).check(Fallback(inputs, brake))


# --- reachable sets ---------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(
    v0=st.floats(0.0, 40.0),
    inputs=st.lists(st.floats(-3.0, 2.0), min_size=30, max_size=30),
    t=st.floats(0.0, 6.0),
)
def test_every_bounded_motion_stays_in_the_interval_bounds(v0: float, inputs: list[float], t: float) -> None:
    """Simulate held inputs with the speed limits (as the TV model clips them) and check the
    closed-form bounds contain the result."""
    dt = 0.2
    x, v, elapsed = 0.0, v0, 0.0
    for a in inputs:
        step = min(dt, t - elapsed)
        if step <= 0:
            break
        a = min(max(a, (LONG[2] - v) / step), (LONG[3] - v) / step)  # stay within the speed bounds
        x, v, elapsed = x + v * step + 0.5 * a * step**2, v + a * step, elapsed + step
    lo, hi, v_lo, v_hi = reach.bounds(0.0, v0, elapsed, *LONG)
    assert lo - 1e-9 <= x <= hi + 1e-9 and v_lo - 1e-9 <= v <= v_hi + 1e-9


@settings(max_examples=40, deadline=None)
@given(v0=st.floats(0.0, 35.0), t=st.floats(0.2, 6.0), share=st.floats(0.0, 1.0))
@example(v0=12.0, t=4.0, share=2.220446049250313e-16)  # a CI draw: the target a hair past braking's
def test_the_least_speed_at_a_position_is_tight_and_no_motion_beats_it(v0: float, t: float, share: float) -> None:
    lo, hi, _, _ = reach.bounds(0.0, v0, t, *LONG)
    target = lo + share * (hi - lo)
    least = float(reach.least_speed_at(0.0, v0, t, target, *LONG))
    # Brute force: accelerate for t1, then coast (0), then brake; every split of the time.
    best = np.inf
    rng = np.random.default_rng(0)
    for t1 in np.linspace(0.0, t, 801):  # accelerate, coast, brake: every split of the time
        for t2 in (0.0, *rng.uniform(0.0, t - t1, 3)):
            dx1, v1 = reach.drive(v0, 2.0, 40.0, t1)
            dx3, v3 = reach.drive(v1, -3.0, 0.0, t - t1 - t2)
            if dx1 + v1 * t2 + dx3 >= target - 1e-9:
                best = min(best, float(v3))
    # The bisection's last switching-time interval, t / 2^24, moves the final speed by up to
    # (a_hi - a_lo) times that: its resolution (v0=12, t=4, share=2e-16 gave 1.19e-6 over 0).
    resolution = (2.0 - (-3.0)) * t / 2**24
    assert least <= best + resolution + 1e-9  # no motion reaches the target slower
    assert least >= best - 0.05  # and the bisection finds the accelerate-then-brake one


def test_a_target_beyond_reach_has_no_speed() -> None:
    _, hi, _, _ = reach.bounds(0.0, 20.0, 2.0, *LONG)
    assert math.isnan(float(reach.least_speed_at(0.0, 20.0, 2.0, hi + 1.0, *LONG)))


# --- the monitor ------------------------------------------------------------------------------
@pytest.mark.parametrize("model", ["point_mass", "bicycle"])
def test_a_stopped_car_ahead_is_safe_exactly_beyond_the_stopping_distance(model: str) -> None:
    """Closed form: v^2 / (2 b) = 75 m at 30 m/s and 6 m/s^2; 30 m more after 1 s of coasting.
    The car 105 m ahead is beyond the 100 m detection range: it counts all the same.
    The bicycle's explicit Euler sub-steps (the env's integration) add v dt / 2 = 1 m."""
    slack = 1.0 if model == "bicycle" else 0.0
    for gap, inputs, distance in ((None, None, 75.0), (None, np.zeros((5, 2)), 105.0)):
        del gap
        for margin, safe in ((-1.0, False), (1.0 + slack, True)):
            _, base = _env(30.0, [{"s": 100.0 + 5.0 + distance + margin, "d": LANE, "speed": 0.0}], model)
            verdict = _check(base, inputs)
            assert verdict.safe is safe, (model, distance, margin, verdict)
            if not safe:
                assert verdict.kind == "front" and verdict.tv == 0 and verdict.seen == (distance < 100.0)


def test_a_car_beyond_the_detection_range_counts_and_is_reported_unseen() -> None:
    _, base = _env(30.0, [{"s": 100.0 + 5.0 + 110.0, "d": LANE, "speed": 0.0}])
    verdict = _check(base, np.zeros((12, 2)))  # coast 2.4 s (72 m), then brake (75 m): 147 m > 110 m
    assert not verdict.safe and not verdict.seen and verdict.gap == pytest.approx(110.0)


def test_cars_behind_and_beside_are_theirs_to_avoid_when_the_ev_brakes_in_its_lane() -> None:
    tvs = [
        {"s": 80.0, "d": LANE, "speed": 35.0},  # faster, behind in the EV's lane
        {"s": 100.0, "d": 5.25, "speed": 25.0},  # alongside in the next lane
        {"s": 70.0, "d": 5.25, "speed": 35.0},  # faster, behind in the next lane
    ]
    _, base = _env(25.0, tvs)
    assert _check(base).safe


def test_a_tv_ahead_that_may_cut_in_counts_unless_the_ev_keeps_room() -> None:
    """A TV 40 m ahead in the next lane at 15 m/s can reach the EV's lane after 3.5 s (1.5 m
    at 0.25 m/s^2) with its rear anywhere in 74-104 m; an EV coasting at 25 m/s is there at
    86 m. Braking at once, the EV stays behind all of it."""
    _, base = _env(25.0, [{"s": 100.0 + 5.0 + 40.0, "d": 5.25, "speed": 15.0}])
    coasting = _check(base, np.zeros((25, 2)))
    assert not coasting.safe and coasting.kind == "front" and coasting.time > 2.5
    assert _check(base).safe


def test_a_tv_that_overtook_the_ev_may_not_cut_in_on_it() -> None:
    """A faster TV beside the EV, its rear behind the EV's front, may overtake the braking EV
    and move in just ahead of it; it would cut in on the vehicle it overtakes (StVO 5(4)),
    so the monitor does not hold that against the EV. Once it has been beside, the monitor
    remembers it over the episode: ahead of the EV later, only its being in the EV's lane
    counts. A slower TV ahead in the next lane, seen ahead all along, still counts."""
    realistic = {"accel": [-8.0, 2.0], "lateral_accel": [-1.0, 1.0], "lateral_speed": [-1.5, 1.5]}
    _, base = _env(22.0, [{"s": 100.0 + 1.0, "d": 5.25, "speed": 22.0, "lateral_speed": -0.5}], tv_model=realistic)
    monitor = SafetyMonitor(base)
    assert monitor.check(Fallback(np.zeros((0, 2)), 6.0)).safe and monitor.overtakers == {0}
    base.tvs[0].state[0] += 5.5  # now just ahead of the EV's front in the next lane; it brakes harder than the EV
    assert monitor.check(Fallback(np.zeros((0, 2)), 6.0)).safe
    fresh = SafetyMonitor(base).check(Fallback(np.zeros((0, 2)), 6.0))  # a monitor that never saw it beside
    assert not fresh.safe and fresh.kind == "front"


def test_the_monitor_holds_the_ev_to_its_own_lane_changes() -> None:
    """Steering into a TV alongside in the next lane is the EV's fault (side); holding the lane
    beside it is not."""
    _, base = _env(25.0, [{"s": 100.0, "d": 5.25, "speed": 25.0}])
    left = np.tile([0.0, 1.0], (10, 1))  # a_d = 1 m/s^2 toward the TV for 2 s
    verdict = _check(base, left)
    assert not verdict.safe and verdict.kind == "side" and verdict.tv == 0
    assert _check(base, np.zeros((10, 2))).safe  # coasting beside it at its speed


def test_the_monitor_shares_no_code_with_the_planner() -> None:
    folder = Path(gridmpc_env.safety.__file__).parent
    for path in folder.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            names += [alias.name for alias in node.names] if isinstance(node, ast.Import) else []
            for name in names:
                assert not name.startswith(("agents", "gridmpc_env.grid")), (path.name, name)


# --- contacts ---------------------------------------------------------------------------------
def _crash(ego_speed: float, tvs: list[dict], action=(0.0, 0.0), steps: int = 100):
    """Drive with a constant physical input until the first contact; return it and the env."""
    env, base = _env(ego_speed, tvs)
    normalized = base.actions.to_normalized(np.array(action, dtype=float)).astype(np.float32)
    for _ in range(steps):
        _, _, terminated, _, info = env.step(normalized)
        if terminated:
            return info["contact"], info
    raise AssertionError("no contact")


def test_the_ev_running_into_a_car_ahead_is_a_rear_end_at_fault() -> None:
    contact, _ = _crash(25.0, [{"s": 130.0, "d": LANE, "speed": 0.0}])
    assert (contact["kind"], contact["at_fault"]) == ("rear_end", True)
    assert contact["delta_v"] == pytest.approx(0.5 * 25.0, abs=1.0)  # nuPlan's energy: half the closing speed


def test_a_faster_car_from_behind_is_at_fault() -> None:
    contact, _ = _crash(15.0, [{"s": 70.0, "d": LANE, "speed": 30.0}])
    assert (contact["kind"], contact["at_fault"]) == ("from_behind", False)


def test_running_into_a_car_that_cut_in_is_a_cut_in_at_fault() -> None:
    cut = {"s": 130.0, "d": 5.25, "speed": 22.0, "events": [{"kind": "lane_change", "to": "ego", "at": 0.0}]}
    contact, _ = _crash(25.0, [cut])
    assert (contact["kind"], contact["at_fault"]) == ("cut_in", True)


def test_a_car_swerving_into_the_side_of_an_ev_in_its_lane_is_at_fault() -> None:
    swerve = {"s": 100.0, "d": 5.25, "speed": 25.0, "events": [{"kind": "lane_change", "to": "ego", "at": 0.0}]}
    contact, _ = _crash(25.0, [swerve])
    assert (contact["kind"], contact["at_fault"]) == ("side", False)


def test_the_ev_steering_into_the_side_of_a_car_is_at_fault() -> None:
    contact, _ = _crash(25.0, [{"s": 100.0, "d": 5.25, "speed": 25.0}], action=(0.0, 1.0))
    assert (contact["kind"], contact["at_fault"]) == ("side", True)


def test_every_at_fault_contact_was_a_monitor_violation_first() -> None:
    """The bar of the issue, on the constructed cases: driving on, the EV's fallback (its held
    input, then braking) must have been flagged before an at-fault contact."""
    for tvs, action in (([{"s": 130.0, "d": LANE, "speed": 0.0}], (0.0, 0.0)),
                        ([{"s": 100.0, "d": 5.25, "speed": 25.0}], (0.0, 1.0))):  # fmt: skip
        env, base = _env(25.0, tvs)
        flagged = False
        for _ in range(100):
            flagged |= not SafetyMonitor(base).check(Fallback.braking(np.array(action), 6.0)).safe
            _, _, terminated, _, info = env.step(base.actions.to_normalized(np.array(action)).astype(np.float32))
            if terminated:
                break
        assert info["contact"]["at_fault"] and flagged


# --- bodies -----------------------------------------------------------------------------------
def test_rectangle_distance_and_contact_time_match_closed_forms() -> None:
    a = np.array([[0.0, 0.0], [5.0, 0.0], [5.0, 2.0], [0.0, 2.0]])
    behind = a + np.array([10.0, 0.0])
    assert polygon_distance(a, behind[None])[0] == pytest.approx(5.0)
    assert time_to_contact(a, behind[None], np.array([5.0, 0.0]), np.zeros((1, 2)))[0] == pytest.approx(1.0)
    corner = a + np.array([7.0, 3.0])
    assert polygon_distance(a, corner[None])[0] == pytest.approx(math.hypot(2.0, 1.0))
    assert polygon_distance(a, (a + np.array([1.0, 1.0]))[None])[0] == 0.0  # overlapping
    diverging = time_to_contact(a, behind[None], np.array([-1.0, 0.0]), np.zeros((1, 2)))[0]
    assert diverging == math.inf


def test_body_distance_and_ttc_of_an_episode() -> None:
    """Passing a car in the next lane: bodies 1.5 m apart across the road (3.5 m lanes, 2 m
    cars), which the centre-based gap cannot see; closing in on a car ahead: TTC = gap / dv."""
    env, base = _env(25.0, [{"s": 130.0, "d": 5.25, "speed": 20.0}, {"s": 150.0, "d": LANE, "speed": 20.0}])
    coast = base.actions.to_normalized(np.zeros(2)).astype(np.float32)
    distances, ttcs = [], []
    for _ in range(40):
        _, _, _, _, info = env.step(coast)
        distances.append(info["min_distance"])
        ttcs.append(info["min_ttc"])
    assert min(distances) == pytest.approx(1.5, abs=0.05)
    gap0 = 150.0 - 100.0 - 5.0
    assert ttcs[0] == pytest.approx((gap0 - 5.0 * 0.2) / 5.0, abs=0.2)
