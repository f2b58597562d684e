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
from agents.terminal_set import Obstacles
from gridmpc_env.observation import TV_COLUMN, TV_FEATURES

STOCK = "highway-v0:lanes_count=3"


def _tv_rows(*tvs: tuple[float, float, float]) -> np.ndarray:
    """Observation rows for TVs given as (s, v_s, d)."""
    rows = np.zeros((len(tvs), len(TV_FEATURES)), dtype=np.float32)
    c = TV_COLUMN
    for row, (s, v, d) in zip(rows, tvs, strict=True):
        row[[c["presence"], c["s"], c["v_s"], c["d"], c["length"], c["width"], c["p_lk"]]] = (
            1.0, s, v, d, 5.0, 2.0, 1.0,
        )  # fmt: skip
    return rows


@pytest.mark.parametrize("terminal_brake", [None, 4.0])  # b_EV = 8 > b_TV = 6.3, and 4 < 6.3
def test_the_stopping_gap_equals_a_simulation_and_the_rows_bound_it(terminal_brake) -> None:
    env = gym.make("gridmpc-stock-highway-v0", scenario=STOCK)
    agent = make_agent("smpc_fmpc", env, {"terminal_brake": terminal_brake})
    sets = agent.terminal_sets
    b_tv, b_ev = sets.b_tv, sets.terminal_brake
    steps = agent.settings.horizon_fmpc
    tvs = _tv_rows((100.0, 21.0, 6.0))
    v_tv = max(21.0 - b_tv * steps * agent.dt, 0.0)  # the TV's slowest speed at the horizon's end
    speeds = np.linspace(0.0, 30.0, 31)
    shrink = np.array([sets.braking_margin(tvs, steps, v)[0] for v in speeds])
    # The stock env's EV is the bicycle, which the env integrates by explicit Euler sub-steps:
    # the bound covers the simulated loss and gives away at most the sub-steps' v h / 2.
    h = 1.0 / env.unwrapped.config.simulation_frequency
    simulated = np.array([_simulated_shrink(v, v_tv, b_ev, b_tv, ev_substep=h) for v in speeds])
    assert np.all(shrink >= simulated - 5e-3)  # the simulation's own resolution
    assert np.all(shrink - simulated <= speeds * h / 2 + b_ev * h**2 / 8 + 0.02)
    assert shrink[0] == pytest.approx(b_ev * h**2 / 8)  # a standing EV: the last sub-step's bound
    # The rows imply the condition s_N + D(v_N) <= rear at every speed up to the cap (a
    # guarantee), and give little away (within the chord's error of D).
    rear = np.array([150.0])
    rows = sets.stopping_rows(tvs, rear, steps, v_cap=30.0)
    fine = np.linspace(0.0, 30.0, 3001)
    largest_s = np.min(rows[:, 1][None, :] - rows[:, 0][None, :] * fine[:, None], axis=1)
    exact = rear[0] - sets.braking_margin(tvs, steps, fine)[0]
    assert np.all(largest_s <= exact + 1e-9)
    assert np.max(exact - largest_s) < 1.5


@pytest.mark.parametrize("terminal_brake", [None, 4.0])
def test_the_compiled_stopping_rows_equal_their_numpy_statement(terminal_brake) -> None:
    """The kernel behind ``stopping_rows`` against ``stopping_rows_numpy`` (braking_margin's
    chords), bit for bit, for random TVs, rears, horizons and speed caps, both cases of
    b_EV against b_TV."""
    env = gym.make("gridmpc-stock-highway-v0", scenario=STOCK)
    sets = make_agent("smpc_fmpc", env, {"terminal_brake": terminal_brake}).terminal_sets
    rng = np.random.default_rng(2)
    for _ in range(500):
        n = int(rng.integers(1, 9))
        tvs = _tv_rows(*((float(rng.uniform(0, 200)), float(rng.uniform(-1.0, 40.0)), 1.75) for _ in range(n)))
        rear, steps, v_cap = rng.uniform(0.0, 150.0, n), int(rng.integers(1, 14)), float(rng.uniform(0.0, 45.0))
        compiled = sets.stopping_rows(tvs, rear, steps, v_cap)
        assert np.array_equal(compiled, sets.stopping_rows_numpy(tvs, rear, steps, v_cap))


@pytest.mark.parametrize(
    "env_id, scenario", [("gridmpc-highway-v0", "thesis_linear_lk"), ("gridmpc-stock-highway-v0", STOCK)]
)
def test_the_compiled_relevance_mask_equals_its_numpy_statement(env_id: str, scenario: str) -> None:
    """The kernel behind ``relevant_ahead`` against ``relevant_ahead_numpy``, for random rows
    (float32 as observed, values on and off the float32 grid so that the comparisons meet
    ties and roundings), reaches with absent (NaN) rows, overtakers and EV bands."""
    sets = make_agent("smpc_fmpc", gym.make(env_id, scenario=scenario)).terminal_sets
    if env_id != "gridmpc-highway-v0":
        sets.noise_s, sets.noise_d = 0.3, 0.1  # a measurement error's margins (float64 meeting float32)
    rng = np.random.default_rng(5)
    c = TV_COLUMN
    hits = 0
    for trial in range(3000):
        n = int(rng.integers(1, 10))
        rows = np.zeros((n, len(TV_FEATURES)), dtype=np.float32)
        grid = trial % 2 == 0  # on a coarse grid: exact ties between the terms
        draw = (lambda lo, hi, size: np.round(rng.uniform(lo, hi, size) * 8) / 8) if grid else rng.uniform
        rows[:, c["presence"]] = rng.random(n) < 0.8
        rows[:, c["s"]], rows[:, c["d"]] = draw(80.0, 160.0, n), draw(0.0, 8.0, n)
        rows[:, c["length"]], rows[:, c["width"]] = draw(4.0, 5.5, n), draw(1.6, 2.2, n)
        rows[:, c["v_s"]], rows[:, c["v_d"]] = draw(0.0, 30.0, n), draw(-1.5, 1.5, n)  # turned bodies
        reach = np.sort(np.stack([draw(-1.0, 9.0, n), draw(-1.0, 9.0, n)], axis=1), axis=1)
        reach[rows[:, c["presence"]] == 0] = np.nan
        s_now, centre = float(draw(90.0, 150.0, 1)[0]), float(rng.choice([1.75, 5.25]) + (0 if grid else rng.normal()))
        band = None if trial % 3 == 0 else (float(draw(0.0, 6.0, 1)[0]), float(draw(2.0, 8.0, 1)[0]))
        if trial % 5 == 1:  # rows a float32 ulp or two from a threshold: where float64 would differ
            half, length = rows[:, c["width"]].astype(float) / 2, rows[:, c["length"]].astype(float)
            at = {
                "s": [s_now, s_now + sets.ego_length / 2 + length / 2 - sets.noise_s - sets.settings.beside_margin],
                "d": [centre + sets.geometry.lane_width / 2 + half + sets.noise_d,
                      (band or (0.0, 0.0))[0] - sets.half_across(rows).astype(float) - sets.noise_d],
            }  # fmt: skip
            for key, values in at.items():
                value = np.broadcast_to(values[int(rng.integers(2))], n).astype(np.float32)
                rows[:, c[key]] = value + rng.integers(-2, 3, n) * np.spacing(value)
        obstacles = Obstacles(rows, np.zeros((n, 2)), reach, n, rng.random(n) < 0.3)
        compiled = sets.relevant_ahead(s_now, centre, obstacles, band)
        assert np.array_equal(compiled, sets.relevant_ahead_numpy(s_now, centre, obstacles, band)), trial
        hits += int(compiled.sum())
    assert hits > 1000  # the masks are not all empty


def _simulated_shrink(v_ev: float, v_tv: float, b_ev: float, b_tv: float, dt: float = 1e-4,
                      ev_substep: float = 0.0) -> float:  # fmt: skip
    """The gap lost while the EV brakes at b_ev to a stop and the TV brakes at b_tv to a stop
    (the terminal law against a TV braking at its bound): forward Euler at dt, independent
    of the closed form. With ``ev_substep`` h the EV moves as the env integrates the bicycle
    (``gridmpc_env.ev_models.bicycle_step``, straight, its braking speed-limited at 0): at
    the speed it has at the start of each sub-step of h."""
    from gridmpc_env.ev_models import bicycle_step, speed_limited_accel

    gap = lost = t = sub_end = 0.0
    x, ev_speed = np.array([0.0, v_ev, 0.0, 0.0]), v_ev
    while ev_speed > 0.0 or v_tv > 0.0:
        if not ev_substep:
            ev_speed = max(ev_speed - b_ev * dt, 0.0)
        elif t >= sub_end - 1e-12:  # a sub-step starts: the EV moves at its speed now
            ev_speed = float(x[1])
            accel = speed_limited_accel(-b_ev, ev_speed, (0.0, 1e3), ev_substep)
            x = bicycle_step(x, np.array([accel, 0.0]), ev_substep, 0.0, 2.5, 2.5)
            sub_end += ev_substep
        v_tv = max(v_tv - b_tv * dt, 0.0)
        gap += (v_tv - ev_speed) * dt
        lost = max(lost, -gap)
        t += dt
    return lost


def test_the_lateral_reach_agrees_with_the_monitors_reachable_set() -> None:
    """The planner's closed-form lateral reach and the monitor's interval bounds share no
    code; they must agree on where a TV centre can get to."""
    from gridmpc_env.safety import reach

    env = gym.make("gridmpc-highway-v0", scenario="random_two_lane")
    agent = make_agent("smpc_fmpc", env)
    sets, tv = agent.terminal_sets, env.unwrapped.tv_dynamics
    rows = _tv_rows((50.0, 20.0, 1.75), (60.0, 25.0, 5.25))
    rows[:, TV_COLUMN["v_d"]] = [0.4, -0.9]
    for t in (0.5, 2.0, 6.0):
        planner = sets.lateral_reach(rows, t)
        d, vd = rows[:, 3:4].astype(float), rows[:, 4:5].astype(float)
        bounds = (float(tv.u_min[1]), float(tv.u_max[1]), float(tv.v_min[1]), float(tv.v_max[1]))
        lo, hi, _, _ = reach.bounds(d, vd, np.array([[t]]), *bounds)
        half = rows[:, TV_COLUMN["width"]] / 2
        road = env.unwrapped.geometry.width
        np.testing.assert_allclose(planner[:, 0], np.maximum(lo[:, 0], half), atol=1e-6)
        np.testing.assert_allclose(planner[:, 1], np.minimum(hi[:, 0], road - half), atol=1e-6)


def test_the_rear_phantoms_cover_every_car_the_ev_cannot_see_behind() -> None:
    """A car just behind the rear range (its measured centre beyond it), at any speed the TVs
    may have, stays inside the worst case of that lane's rear phantom over the FMPC's
    horizon: the phantom's boxes (the planner's pipeline) hold the monitor's closed-form
    reach of the car, which shares no code with them. None where the range is known free."""
    from gridmpc_env.safety import reach

    env = gym.make("gridmpc-highway-v0", scenario="random_two_lane")
    agent = make_agent("smpc_fmpc", env)
    sets, tv = agent.terminal_sets, env.unwrapped.tv_dynamics
    s_now = 300.0
    phantoms = sets.rear_phantoms(s_now)
    assert len(phantoms) == env.unwrapped.geometry.lanes
    assert np.allclose(phantoms[:, TV_COLUMN["s"]], s_now - sets.range_back)
    plan = np.tile([s_now, 1.75, 20.0], (12, 1))
    grids = agent.pipeline.compute(np.zeros((8, len(TV_FEATURES))), plan, plan, agent.dt, 0, phantoms=phantoms)
    assert grids.worst.any()
    # The phantom's reach, from the pipeline's own extremes (the boxes it fills cells from).
    from gridmpc_env.grid.worst_case import reachable_boxes

    boxes = reachable_boxes(phantoms[:, [1, 2, 3, 4]].astype(float), tv, 12, agent.pipeline.w_max)
    t = agent.dt * np.arange(13)
    for v0 in (0.0, 22.0, float(tv.v_max[0])):
        s0 = s_now - sets.range_back - 0.01  # just unseen
        _, hi, _, _ = reach.bounds(s0, v0, t, float(tv.u_min[0]), float(tv.u_max[0]),
                                    float(tv.v_min[0]), float(tv.v_max[0]))  # fmt: skip
        assert np.all(hi <= boxes[0, :, 0, 1] + 1e-6), v0  # never farther ahead than the phantom may be
    free = make_agent("smpc_fmpc", gym.make("gridmpc-highway-v0", scenario="random_two_lane",
                                            config={"observation": {"beyond_range": "free"}}))  # fmt: skip
    assert len(free.terminal_sets.rear_phantoms(s_now)) == 0
    assert len(make_agent("smpc_fmpc", env, {"rear_phantoms": False}).terminal_sets.rear_phantoms(s_now)) == 0


def test_the_terminal_set_holds_the_ev_behind_a_phantom_and_a_car_that_may_cut_in_later() -> None:
    env = gym.make("gridmpc-highway-v0", scenario="random_two_lane", config={"traffic": None, "tvs": []})
    env.reset(seed=0)
    agent = make_agent("smpc_fmpc", env)
    sets = agent.terminal_sets
    x0 = np.array([100.0, 25.0, 1.75, 0.0])
    # next lane, 40 m ahead, keeping its lane now: it may move over long after the horizon
    tvs = np.concatenate([_tv_rows((140.0, 15.0, 5.25)), np.zeros((7, len(TV_FEATURES)), dtype=np.float32)])
    s_end = np.full((8, 2), np.nan)
    s_end[0] = (160.0, 190.0)
    phantom_centre = 100.0 + env.unwrapped.config.observation.grid.range_front
    # the observed TVs' worst-case ends, then one stopped phantom per lane (as obstacles() builds them)

    rows = np.concatenate([tvs, _tv_rows(*[(phantom_centre, 0.0, c) for c in (1.75, 5.25)])])
    rows[8:, TV_COLUMN["v_s"]] = 0.0
    ends = np.concatenate([s_end, [[phantom_centre] * 2] * 2])
    reach = np.concatenate([sets.lateral_reach(tvs, sets.stop_window(25.0)), rows[8:, [3, 3]]])
    scene = Obstacles(rows, ends, reach, 8, np.zeros(len(rows), dtype=bool))
    terminal = sets.terminal(x0, np.array([160.0, 20.0, 1.75, 0.0]), scene)
    relevant = sets.relevant_ahead(100.0, 1.75, scene)
    assert relevant[0] and relevant[8] and not relevant[9]  # the car next door and our lane's phantom
    assert len(terminal.rows) and terminal.d_band[0] > 1.0 and terminal.d_band[1] < 2.5
    # standing still just behind the nearest bound is inside; 20 m/s there is not
    rear = 160.0 - (5.0 + 5.0) / 2 - agent.settings.terminal_gap
    assert terminal.s_excess(rear - 0.1, 0.0) <= 0.0 < terminal.s_excess(rear - 0.1, 20.0)


def test_a_car_that_overtook_counts_once_it_is_in_the_evs_band() -> None:
    """A car that overtook the EV may not cut in ahead of it; but one that is in the road
    strip the EV's body covers already (the EV moves over from the lane beside it) is there,
    and the set of the lane the EV moves to holds the EV behind it (the monitor's rule)."""
    env = gym.make("gridmpc-highway-v0", scenario="random_two_lane", config={"traffic": None, "tvs": []})
    env.reset(seed=0)
    sets = make_agent("smpc_fmpc", env).terminal_sets
    tvs = _tv_rows((115.0, 6.0, 2.45))  # ahead in the EV's old lane, its body reaching the line
    reach = sets.lateral_reach(tvs, sets.stop_window(7.0))
    scene = Obstacles(tvs, np.array([[117.0, 130.0]]), reach, 1, np.ones(1, dtype=bool))  # an overtaker
    assert not sets.relevant_ahead(100.0, 5.25, scene)[0]  # without the EV's band: never held
    assert not sets.relevant_ahead(100.0, 5.25, scene, (4.25, 6.25))[0]  # the EV in its new lane
    assert sets.relevant_ahead(100.0, 5.25, scene, (1.4, 4.0))[0]  # the EV across the line
    straddling = sets.terminal(np.array([100.0, 7.0, 2.7, 0.9]), np.array([112.0, 5.0, 5.25, 0.0]), scene)
    inside = sets.terminal(np.array([100.0, 7.0, 5.25, 0.0]), np.array([112.0, 5.0, 5.25, 0.0]), scene)
    assert len(straddling.rows) > len(inside.rows)


def test_an_overtakers_body_turned_by_its_heading_counts_in_the_evs_band() -> None:
    """rl_hard seed 9010's car: 3.2 m/s, moving over at 0.61 m/s, its centre 2.46 m across
    the road, an overtaker; the EV's body covers 3.751-5.761 m. Turned by its heading (as
    the env turns a body: atan(v_d / max(v_s, SLOW_SPEED))) the 5 x 2 m body reaches past
    3.751 m, so it is in the band and held; driving straight it is not. The reach across is
    the rotated rectangle's corners, computed here without the planner's formula."""
    from gridmpc_env.vehicles import SLOW_SPEED

    env = gym.make("gridmpc-highway-v0", scenario="random_two_lane", config={"traffic": None, "tvs": []})
    env.reset(seed=0)
    sets = make_agent("smpc_fmpc", env).terminal_sets
    band = (3.7507, 5.7611)
    for v_d, held in ((0.613, True), (0.0, False)):
        tvs = _tv_rows((355.5, 3.2, 2.46))
        tvs[0, TV_COLUMN["v_d"]] = v_d
        theta = np.arctan(v_d / max(3.2, SLOW_SPEED))
        corners = np.array([[2.5, 1.0], [2.5, -1.0], [-2.5, 1.0], [-2.5, -1.0]])
        across = np.max(corners @ np.array([np.sin(theta), np.cos(theta)]))  # the rotated corners' d
        assert sets.half_across(tvs)[0] == pytest.approx(across, abs=1e-6)
        assert (2.46 + across > band[0]) == held  # the premise: the car's body touches the band
        reach = sets.lateral_reach(tvs, sets.stop_window(8.0))
        scene = Obstacles(tvs, np.array([[357.0, 369.0]]), reach, 1, np.ones(1, dtype=bool))
        assert bool(sets.relevant_ahead(343.95, 5.25, scene, band)[0]) == held


@pytest.mark.parametrize("terminal_brake", [None, 4.0])
def test_the_exact_set_of_a_known_end_is_the_stopping_condition_itself(terminal_brake) -> None:
    """``terminal(exact=True)`` (the re-check of a known sequence) holds its end to the
    stopping condition at its own speed: s_N <= rear - D(v_N), D the gap the terminal law
    loses behind a car braking at its bound (here by simulation, no planner code). An end a
    few centimetres inside that, which the linear rows (an inner approximation) may refuse,
    is inside; one a few centimetres beyond it is not (rl_hard seed 9040: an end 0.14 m
    beyond the rows, inside the exact set, refused, and the EV braked as an emergency)."""
    env = gym.make("gridmpc-highway-v0", scenario="random_two_lane", config={"traffic": None, "tvs": []})
    env.reset(seed=0)
    agent = make_agent("smpc_fmpc", env, {"terminal_brake": terminal_brake, "phantoms": False})
    sets, steps = agent.terminal_sets, agent.settings.horizon_fmpc
    tvs = _tv_rows((160.0, 21.0, 1.75))  # ahead in the EV's lane
    ends = np.array([[180.0, 200.0]])
    scene = Obstacles(tvs, ends, tvs[:, [3, 3]].astype(float), 1, np.zeros(1, dtype=bool))
    rear = 180.0 - 5.0 - agent.settings.terminal_gap  # its worst-case rear less the bodies and the gap
    w = max(21.0 - sets.b_tv * steps * agent.dt, 0.0)
    x0 = np.array([120.0, 22.0, 1.75, 0.0])
    refused_by_rows = 0
    for v in np.linspace(0.0, 24.0, 25):
        bound = rear - _simulated_shrink(v, w, sets.terminal_brake, sets.b_tv)
        for s, inside in ((bound - 0.03, True), (bound + 0.03, False)):
            end = np.array([s, v, 1.75, 0.0])
            exact = sets.terminal(x0, end, scene, exact=True)
            assert (exact.s_excess(s, v) <= 0.0) == inside, (v, s)
            refused_by_rows += inside and sets.terminal(x0, end, scene).s_excess(s, v) > 0.0
    assert refused_by_rows > 0  # the premise: the rows refuse ends the exact set holds


def test_the_qp_keeps_the_terminal_rows() -> None:
    """s_N + c_j v_N <= b_j, on a double integrator that would like to run at 30 m/s."""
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
    rows = np.array([[1.2, 40.0 + 1.2 * 15.0], [0.2, 40.0 + 0.2 * 25.0]])  # the first binds
    assert free.x[-1, 0] + rows[0, 0] * free.x[-1, 1] > rows[0, 1]  # the row cuts the free solution off
    held = qp.solve(*args, terminal_rows=rows)
    assert held.solved
    s_n, v_n = held.x[-1, 0], held.x[-1, 1]
    assert np.max(s_n + rows[:, 0] * v_n - rows[:, 1]) == pytest.approx(0.0, abs=1e-4)  # active, and kept
    assert not qp.solve(*args, terminal_rows=rows[:1] - [0.0, 48.0]).solved  # out of reach: infeasible
    with pytest.raises(ValueError, match="terminal rows"):
        qp.solve(*args, terminal_rows=np.zeros((9, 2)))


def test_a_refused_smpc_input_replans_the_failsafe_from_x0(monkeypatch, planner_under_way) -> None:
    env, agent, obs = planner_under_way
    real = agent.failsafe.solve
    plans: list[MPCSolution] = []

    def refuse_from_x1(x_start, regions, guess, obstacles, s_now=None, margin=0.0):
        solution = real(x_start, regions, guess, obstacles, s_now, margin)
        if s_now is not None:  # the FMPC from x_1 that would certify the SMPC's input
            return solution._replace(feasible=False, reason="test: refused")
        plans.append(solution)
        return solution

    monkeypatch.setattr(agent.failsafe, "solve", refuse_from_x1)
    real_in_lane = agent.failsafe.solve_in_lane

    def no_in_lane_from_x1(x, scene, offset, *args):
        return None if offset == 1 else real_in_lane(x, scene, offset, *args)

    monkeypatch.setattr(agent.failsafe, "solve_in_lane", no_in_lane_from_x1)
    monkeypatch.setattr(agent.failsafe, "reused_in_lane", lambda *a: None)  # nor the stored one's tail
    action, _ = agent.predict(obs)
    info = agent.last_step_info
    assert info["applied"] == "failsafe_replan" and info["invariant_holds"]
    replan = plans[-1]
    assert replan.feasible and np.allclose(replan.x[0], agent.model.state_from_obs(obs["ego"]))
    np.testing.assert_allclose(env.unwrapped.actions.to_physical(action), replan.u[0], atol=1e-5)
    np.testing.assert_allclose(agent.failsafe.remaining(), replan.u[1:])  # the rest is the next failsafe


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
    assert tuned.settings.lane_policy.headway == 1.5 and tuned.settings.keep_lane_retry
    mine = make_agent("smpc_fmpc", env, {"lane_policy": {"headway": 0.0}})
    assert mine.settings.lane_policy.headway == 0.0 and mine.settings.keep_lane_retry
    ours = make_agent("smpc_fmpc", gym.make("gridmpc-highway-v0", scenario="random_two_lane"))
    assert ours.settings.lane_policy.headway == 0.0 and not ours.settings.keep_lane_retry  # the thesis' rules
    bad = gym.make("gridmpc-stock-highway-v0", scenario=STOCK, settings={"planner": {"lane_policy": {"headwey": 1}}})
    with pytest.raises(ValueError, match="headwey"):
        make_agent("smpc_fmpc", bad)


def test_in_stock_traffic_the_speed_governor_makes_the_ev_follow_instead_of_pumping() -> None:
    """The thesis' SMPC closes in on the car ahead, the FMPC refuses it and the failsafe
    brakes: full throttle and full braking in turn. With the governor (or the older rear
    bound) the EV follows."""
    from agents.episode import run_episode
    from agents.metrics import episode_metrics

    figures = {}
    for name, cfg in {"thesis": {"speed_governor": False}, "rear_bound": {"speed_governor": False,
                      "smpc_rear_bound": True}, "governor": {}}.items():  # fmt: skip
        log = run_episode(f"{STOCK}:duration=16", "smpc_fmpc", 0, agent_config=cfg)
        figures[name] = episode_metrics(log)
        assert not log.crashed and not log.offroad
    # the log keeps the TV bounds the planner was given: the adapter's (configs/stock/highway.yaml)
    assert log.tv_bounds == {"accel": (-6.0, 3.0), "lateral_accel": (-0.25, 0.25), "lateral_speed": (-6.0, 6.0)}
    print({k: (round(m["rms_jerk"], 1), round(m["failsafe_rate"], 2)) for k, m in figures.items()})
    for smooth in ("rear_bound", "governor"):
        assert figures[smooth]["rms_jerk"] < 0.5 * figures["thesis"]["rms_jerk"]
        assert figures[smooth]["failsafe_rate"] < figures["thesis"]["failsafe_rate"]
        assert figures[smooth]["uncertified_steps"] == 0


def test_a_plans_reach_drops_no_car_the_monitors_turned_body_brings_into_the_band_before_the_stop() -> None:
    """A plan known to stop T s from now is asked only about TVs that reach its lane before
    T (``plan_reach``), not within the worst case over any plan. The monitor's TV body turns
    with its lateral speed (up to half its diagonal across the road when slow): for random
    TVs in the lane beside, every one that the monitor's closed-form reach and body
    (gridmpc_env.safety.reach with the env's true TV bounds, no planner code) bring into the
    EV's band before T, and that the worst case counts, the plan's reach counts too; and it
    leaves out cars the worst case counts (the premise)."""
    from gridmpc_env.safety import reach
    from gridmpc_env.vehicles import SLOW_SPEED

    env = gym.make("gridmpc-highway-v0", scenario="random_two_lane", config={"traffic": None, "tvs": []})
    env.reset(seed=0)
    sets = make_agent("smpc_fmpc", env, {"cut_in_margin": 0.0}).terminal_sets  # no margin to hide in
    tv = env.unwrapped.actual_tv_dynamics
    long = (float(tv.u_min[0]), float(tv.u_max[0]), float(tv.v_min[0]), float(tv.v_max[0]))
    lat = (float(tv.u_min[1]), float(tv.u_max[1]), float(tv.v_min[1]), float(tv.v_max[1]))
    rng = np.random.default_rng(5)
    centre, half_ev = 5.25, env.unwrapped.config.ego.width / 2  # the EV in the left lane
    t = np.linspace(0.0, 8.0, 801)
    worst_only = missed = 0
    for _ in range(400):
        d, vd, v, stop = rng.uniform(0.5, 3.5), rng.uniform(-1.0, 1.0), rng.uniform(0.0, 6.0), rng.uniform(0.5, 4.0)
        tvs = _tv_rows((150.0, v, d))
        tvs[0, TV_COLUMN["v_d"]] = vd
        _, _, v_lo, _ = reach.bounds(np.array([150.0]), np.array([v]), t, *long)
        _, d_hi, vd_lo, vd_hi = reach.bounds(np.array([d]), np.array([vd]), t, *lat)
        theta = np.arctan(np.maximum(np.abs(vd_lo), np.abs(vd_hi)) / np.maximum(v_lo, SLOW_SPEED))
        half_d = 2.5 * np.sin(theta) + 1.0 * np.cos(theta)  # the monitor's 5 x 2 m body, turned
        enters = bool(((d_hi + half_d > centre - half_ev) & (t < stop)).any())
        worst = sets.lateral_reach(tvs, sets.stop_window(20.0))

        def counted(lateral: np.ndarray, tvs: np.ndarray = tvs) -> bool:
            scene = Obstacles(tvs, np.array([[160.0, 180.0]]), lateral, 1, np.zeros(1, dtype=bool))
            return bool(sets.relevant_ahead(100.0, centre, scene)[0])

        by_worst, by_plan = counted(worst), counted(sets.plan_reach(tvs, stop, worst))
        assert by_worst or not by_plan  # never a car the worst case leaves out
        missed += enters and by_worst and not by_plan
        worst_only += by_worst and not by_plan
    assert missed == 0
    assert worst_only > 10  # the premise: the plan's own stop leaves cars out
