"""The FMPC's terminal set against cars that brake (thesis 3.3 plus the stopping distance),
the terminal row of the QP, the re-planned failsafe and the traffic lane policy."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from agents import make_agent
from agents.lane_policy import ReferenceLanePolicy
from agents.mpc import MPCSolution
from agents.qp import MPCQP
from agents.settings import LanePolicySettings, SolverSettings
from gridmpc_env.observation import TV_FEATURES

_TV = {name: i for i, name in enumerate(TV_FEATURES)}
STOCK = "highway-v0:lanes_count=3"


def _tv_rows(*tvs: tuple[float, float, float]) -> np.ndarray:
    """Observation rows for TVs given as (s, v_s, d)."""
    rows = np.zeros((len(tvs), len(TV_FEATURES)), dtype=np.float32)
    for row, (s, v, d) in zip(rows, tvs, strict=True):
        row[[_TV["presence"], _TV["s"], _TV["v_s"], _TV["d"], _TV["length"], _TV["width"], _TV["p_lk"]]] = (
            1.0, s, v, d, 5.0, 2.0, 1.0,
        )  # fmt: skip
    return rows


def _simulated_shrink(v_ev: float, v_tv: float, b_ev: float, b_tv: float, dt: float = 1e-4) -> float:
    """The gap lost while the EV brakes at b_ev toward the TV's speed and the TV brakes at b_tv
    to a stop: a forward-Euler simulation, independent of the closed form."""
    gap = lost = 0.0
    while v_ev > 0.0:
        v_tv = max(v_tv - b_tv * dt, 0.0)
        v_ev = max(v_ev - b_ev * dt, 0.0) if v_ev > v_tv else v_ev  # the terminal law brakes only when faster
        gap += (v_tv - v_ev) * dt
        lost = max(lost, -gap)
        if v_tv == 0.0 and v_ev <= v_tv:
            break
    return lost


@pytest.mark.parametrize("terminal_brake", [None, 4.0])  # b_EV = 8 > b_TV = 6.3, and 4 < 6.3
def test_the_stopping_gap_equals_a_simulation_and_its_chord_bounds_it(terminal_brake) -> None:
    env = gym.make("gridmpc-stock-highway-v0", scenario=STOCK)
    agent = make_agent("smpc_fmpc", env, {"terminal_brake": terminal_brake})
    b_tv = -float(env.unwrapped.tv_dynamics.u_min[0])
    b_ev = agent.terminal_brake
    steps = agent.settings.horizon_fmpc
    tvs = _tv_rows((100.0, 21.0, 6.0))
    v_tv = max(21.0 - b_tv * steps * agent.dt, 0.0)  # the TV's slowest speed at the horizon's end
    speeds = np.linspace(0.0, 30.0, 31)
    shrink = np.array([agent._braking_margin(tvs, steps, v)[0] for v in speeds])
    simulated = np.array([_simulated_shrink(v, v_tv, b_ev, b_tv) for v in speeds])
    np.testing.assert_allclose(shrink, simulated, atol=0.02)
    assert shrink[0] == 0.0
    # the terminal row's line through 0 lies above D on [0, v_TV]: the row is a guarantee
    terminal = agent._terminal(np.array([60.0, 21.0, 6.0, 0.0]), np.array([110.0, 21.0, 6.0, 0.0]), tvs,
                               s_end=np.array([[150.0, 160.0]]))  # fmt: skip
    inside = speeds <= terminal.max_speed
    assert terminal.max_speed == 21.0 and terminal.speed_slope > 0
    assert np.all(terminal.speed_slope * speeds[inside] >= shrink[inside] - 1e-9)
    # ... and, where D is convex (b_EV > b_TV), it is D's chord: exact at v_TV
    if b_ev > b_tv:
        assert np.all(np.diff(shrink, 2) >= -1e-9)
        assert terminal.speed_slope * 21.0 == pytest.approx(shrink[21], abs=1e-6)


def test_the_qp_keeps_the_terminal_row() -> None:
    """s_N + c v_N <= b, on a double integrator that would like to run at 30 m/s."""
    n, dt = 6, 0.2
    a = np.array([[1, dt, 0, 0], [0, 1, 0, 0], [0, 0, 1, dt], [0, 0, 0, 1.0]])
    b = np.array([[0.5 * dt * dt, 0], [dt, 0], [0, 0.5 * dt * dt], [0, dt]])
    q = np.array([0.0, 1.0, 0.6, 1.0])
    qp = MPCQP(n, q, np.array([0.5, 4.0]), 5 * q, SolverSettings(eps_abs=1e-8, eps_rel=1e-8))
    x0 = np.array([0.0, 25.0, 1.75, 0.0])
    args = (
        x0, (np.tile(a, (n, 1, 1)), np.tile(b, (n, 1, 1)), np.zeros((n, 4))), np.tile([0.0, 30.0, 1.75, 0.0], (n, 1)),
        (np.tile([-np.inf, 0.0, 0.0, -2.0], (n, 1)), np.tile([np.inf, 40.0, 7.0, 2.0], (n, 1))),
        (np.tile([-8.0, -1.0], (n, 1)), np.tile([3.0, 1.0], (n, 1))),
        np.tile(np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]), (n, 1, 1)),
        np.tile([1e3, 1e3, 7.0, 0.0], (n, 1)),
    )  # fmt: skip
    free = qp.solve(*args)
    slope, bound = 1.2, 40.0 + 1.2 * 15.0
    assert free.x[-1, 0] + slope * free.x[-1, 1] > bound  # the row cuts the free solution off
    held = qp.solve(*args, terminal_row=(slope, bound))
    assert held.solved
    assert held.x[-1, 0] + slope * held.x[-1, 1] == pytest.approx(bound, abs=1e-4)  # active, and kept
    assert not qp.solve(*args, terminal_row=(slope, 10.0)).solved  # out of reach: infeasible, not raised


def test_a_refused_smpc_input_replans_the_failsafe_from_x0(monkeypatch, planner_under_way) -> None:
    env, agent, obs = planner_under_way
    real = agent._solve_fmpc
    plans: list[MPCSolution] = []

    def refuse_from_x1(x_start, regions, guess, tvs, s_end=None, s_now=None, margin=0.0):
        solution = real(x_start, regions, guess, tvs, s_end, s_now, margin)
        if s_now is not None:  # the FMPC from x_1 that would certify the SMPC's input
            return solution._replace(feasible=False, reason="test: refused")
        plans.append(solution)
        return solution

    monkeypatch.setattr(agent, "_solve_fmpc", refuse_from_x1)
    action, _ = agent.predict(obs)
    info = agent.last_step_info
    assert info["applied"] == "failsafe_replan" and info["invariant_holds"]
    replan = plans[-1]
    assert replan.feasible and np.allclose(replan.x[0], agent.model.state_from_obs(obs["ego"]))
    np.testing.assert_allclose(env.unwrapped.actions.to_physical(action), replan.u[0], atol=1e-5)
    np.testing.assert_allclose(agent.failsafe, replan.u[1:])  # the rest is the next failsafe


def test_the_traffic_lane_policy_leaves_a_slower_car_for_a_faster_neighbour_lane() -> None:
    lanes, width = 3, 4.0
    centre = [2.0, 6.0, 10.0]
    slow_ahead = (140.0, 20.0, centre[0])  # 40 m ahead of the EV at s = 100: beyond the thesis' 20 m

    def lane(headway: float, *others) -> int:
        policy = ReferenceLanePolicy(LanePolicySettings(headway=headway), lanes, width, 0)
        return policy.update(100.0, _tv_rows(slow_ahead, *others), ev_speed=21.0, reference_speed=30.0)

    assert lane(0.0) == 0  # the thesis' rule: nothing within 20 m
    assert lane(1.5) == 1  # 40 m < 20 m + 1.5 s * 21 m/s: to the free neighbour lane
    assert lane(1.5, (150.0, 20.5, centre[1])) == 0  # the neighbour lane is no faster: stay
    assert lane(1.5, (150.0, 24.0, centre[1])) == 1  # ... or it is
    policy = ReferenceLanePolicy(LanePolicySettings(headway=1.5), lanes, width, 0)
    at_reference = _tv_rows((140.0, 30.0, centre[0]))  # a car at the reference speed is not worth passing
    assert policy.update(100.0, at_reference, ev_speed=21.0, reference_speed=30.0) == 0
    # never two lanes over at once: a car 15 m ahead, the next lane taken beside the EV
    close, beside = (115.0, 20.0, centre[0]), (105.0, 20.0, centre[1])
    assert lane(0.0, close, beside) == 2  # the thesis: the nearest free lane, across the taken one
    assert lane(1.5, close, beside) == 0


def test_the_stock_config_tunes_the_planner_and_callers_override_it() -> None:
    env = gym.make("gridmpc-stock-highway-v0", scenario=STOCK)
    tuned = make_agent("smpc_fmpc", env)
    assert tuned.settings.lane_policy.headway == 1.5 and tuned.settings.smpc_rear_bound
    mine = make_agent("smpc_fmpc", env, {"lane_policy": {"headway": 0.0}})
    assert mine.settings.lane_policy.headway == 0.0 and mine.settings.smpc_rear_bound
    ours = make_agent("smpc_fmpc", gym.make("gridmpc-highway-v0", scenario="random_two_lane"))
    assert ours.settings.lane_policy.headway == 0.0 and not ours.settings.smpc_rear_bound  # the thesis' rules
    bad = gym.make("gridmpc-stock-highway-v0", scenario=STOCK, settings={"planner": {"lane_policy": {"headwey": 1}}})
    with pytest.raises(ValueError, match="headwey"):
        make_agent("smpc_fmpc", bad)


def test_in_stock_traffic_the_smpc_rear_bound_makes_the_ev_follow_instead_of_pumping() -> None:
    """Without the rear bound the SMPC closes in on the car ahead, the FMPC refuses it and
    the failsafe brakes: full throttle and full braking in turn. With it the EV follows."""
    from agents.episode import run_episode
    from agents.metrics import episode_metrics

    figures = {}
    for rear in (False, True):
        log = run_episode(f"{STOCK}:duration=16", "smpc_fmpc", 0, agent_config={"smpc_rear_bound": rear})
        figures[rear] = episode_metrics(log)
        assert not log.crashed and not log.offroad
    print({k: (round(m["rms_jerk"], 1), round(m["failsafe_rate"], 2)) for k, m in figures.items()})
    assert figures[True]["rms_jerk"] < 0.5 * figures[False]["rms_jerk"]
    assert figures[True]["failsafe_rate"] < figures[False]["failsafe_rate"]
    assert figures[True]["uncertified_steps"] == 0
