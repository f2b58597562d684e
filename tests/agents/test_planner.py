"""The SMPC + FMPC agent: API, fallback logic, thesis scenarios (Fig. 3.16, chapter 4)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from agents import make_agent
from agents.episode import run_episode
from agents.mpc import MPCSolution


def _run(scenario: str, agent_name: str, seed: int = 0, config=None, **overrides):
    env = gym.make("gridmpc-highway-v0", scenario=scenario, config=overrides)
    agent = make_agent(agent_name, env, config)
    obs, info = env.reset(seed=seed)
    trace, done = [], False
    while not done:
        action, _ = agent.predict(obs)
        assert action.dtype == np.float32 and action.shape == (2,)
        assert np.all(np.isfinite(action)) and np.all(np.abs(action) <= 1.0)
        step = dict(agent.last_step_info)
        step["ego"] = obs["ego"].copy()
        step["tvs"] = obs["tvs"].copy()
        trace.append(step)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    return trace, info


@pytest.mark.parametrize("scenario", ["thesis_linear_lk", "thesis_bicycle_lc", "thesis_curved_two_tv"])
def test_thesis_scenarios_overtake_and_return_without_collision(scenario: str) -> None:
    outcomes = {}
    for name in ("smpc", "smpc_fmpc"):
        trace, info = _run(scenario, name)
        assert not info["crashed"] and not info["offroad"], (name, info)
        d = np.array([t["ego"][1] for t in trace])
        s = np.array([t["ego"][0] for t in trace])
        tv0 = np.array([t["tvs"][0, 1] for t in trace])
        assert d.max() > 4.5 and d.min() < 2.0  # used both lanes
        assert s[-1] > tv0[-1] + 15.0  # passed TV 1
        applied = [t["applied"] for t in trace]
        outcomes[name] = (d, applied, trace)
    _, applied, trace = outcomes["smpc_fmpc"]
    assert all(t["fmpc_feasible"] is not None for t in trace if t["smpc_feasible"])
    assert "emergency" not in applied
    # The thesis' SMPC (no speed governor) tracks the reference speed into a state the FMPC
    # refuses at some step, and a failsafe is applied (re-planned from x_0): Fig. 3.16 at work.
    trace, info = _run(scenario, "smpc_fmpc", config={"speed_governor": False})
    assert not info["crashed"] and not info["offroad"]
    assert {"failsafe", "failsafe_replan"} & {t["applied"] for t in trace}


def test_lane_change_of_the_point_mass_takes_about_twice_the_bicycles() -> None:
    def lc_duration(scenario: str) -> float:
        trace, _ = _run(scenario, "smpc")
        d = np.array([t["ego"][1] for t in trace])
        first = np.argmax(d > 1.75 + 0.1)
        done = first + np.argmax(d[first:] > 5.25 - 0.1)
        return (done - first) * 0.2

    point_mass, bicycle = lc_duration("thesis_linear_lk"), lc_duration("thesis_bicycle_lc")
    assert 1.4 < point_mass / bicycle < 3.5, (point_mass, bicycle)


def test_blocked_lanes_make_smpc_infeasible_and_the_failsafe_is_applied() -> None:
    # Two TVs side by side close ahead, both slower: no region ahead in either lane at some step.
    tvs = [
        {"s": 32.0, "d": 1.75, "speed": 18.0, "p_lk": 1.0, "p_lc": 0.0, "maneuver": "lk"},
        {"s": 32.0, "d": 5.25, "speed": 18.0, "p_lk": 1.0, "p_lc": 0.0, "maneuver": "lk"},
    ]
    trace, info = _run("thesis_linear_lk", "smpc_fmpc", tvs=tvs, duration=6.0)
    assert not info["crashed"]
    infeasible = [t for t in trace if not t["smpc_feasible"]]
    assert infeasible, "the blocked road never made the SMPC infeasible"
    assert all(t["applied"] in ("failsafe", "failsafe_replan", "terminal_law") for t in infeasible)
    assert any(t["applied"] in ("failsafe", "failsafe_replan") for t in infeasible)


def test_infeasible_fmpc_applies_the_stored_failsafe_input(monkeypatch, planner_under_way) -> None:
    env, agent, obs = planner_under_way
    assert agent.last_step_info["applied"] == "smpc"
    stored = agent.failsafe.remaining().copy()
    real_solve = agent.fmpc.solve

    def infeasible(*args, **kwargs) -> MPCSolution:
        sol = real_solve(*args, **kwargs)
        return sol._replace(feasible=False, reason="test: forced infeasible")

    monkeypatch.setattr(agent.fmpc, "solve", infeasible)
    monkeypatch.setattr(agent.failsafe, "reused_in_lane", lambda *a: None)  # nor does the stored one hold from x_1
    for k in range(3):  # the failsafe is applied in order and shifted
        action, _ = agent.predict(obs)
        assert agent.last_step_info["applied"] == "failsafe"
        np.testing.assert_allclose(env.unwrapped.actions.to_physical(action), stored[k], atol=1e-5)
        obs, *_ = env.step(action)


def test_injected_solver_faults_keep_the_agent_safe() -> None:
    trace, info = _run("thesis_linear_lk", "smpc_fmpc", config={"solver": {"fail_rate": 0.3}})
    assert not info["crashed"]
    assert any("injected" in t["smpc_reason"] or "injected" in t["fmpc_reason"] for t in trace)


def test_evaluate_policy_runs_the_agent() -> None:
    env = Monitor(gym.make("gridmpc-highway-v0", scenario="thesis_linear_lk", config={"duration": 4.0}))
    agent = make_agent("smpc_fmpc", env)
    mean, _ = evaluate_policy(agent, env, n_eval_episodes=2, deterministic=True)
    assert np.isfinite(mean) and mean > 0


def test_bad_names_and_observations_are_refused() -> None:
    env = gym.make("gridmpc-highway-v0", scenario="thesis_linear_lk")
    with pytest.raises(ValueError, match=r"unknown agent 'mpc'.*smpc_fmpc"):
        make_agent("mpc", env)
    with pytest.raises(ValueError, match=r"unknown config key 'solver\.tolerance'"):
        make_agent("smpc", env, {"solver": {"tolerance": 1.0}})
    agent = make_agent("smpc", env)
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match=r"observation\['tvs'\] has shape"):
        agent.predict({"ego": obs["ego"], "tvs": obs["tvs"][:3]})
    bad = dict(obs)
    bad["ego"] = obs["ego"].copy()
    bad["ego"][0] = np.nan
    with pytest.raises(ValueError, match="NaN or inf"):
        agent.predict(bad)


def test_idm_baseline_changes_lane_and_does_not_crash() -> None:
    for scenario in ("thesis_linear_lk", "thesis_bicycle_lc"):
        trace, info = _run(scenario, "idm")
        assert not info["crashed"] and not info["offroad"]
        d = np.array([t["ego"][1] for t in trace])
        assert d.max() - d.min() > 3.0  # MOBIL changed lane


def test_demo_cli_writes_the_figures(tmp_path, capsys) -> None:
    from agents import demo

    table = tmp_path / "demo.md"
    argv = ["--scenario", "thesis_linear_lk", "--agents", "smpc,smpc_fmpc", "--out", str(tmp_path),
            "--markdown", str(table)]  # fmt: skip
    assert demo.main(argv) == 0
    for kind in ("frames", "distances", "controls", "velocities"):
        png = tmp_path / f"thesis_linear_lk_{kind}.png"
        assert png.read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "thesis_linear_lk_smpc_fmpc.gif").read_bytes()[:3] == b"GIF"
    out = capsys.readouterr().out
    assert "smpc_fmpc  crashed=False" in out
    # the table holds what the summary lines print, one row per episode
    rows = [line for line in table.read_text().splitlines() if line.startswith("| `thesis_linear_lk`")]
    assert [r.split(" | ")[1] for r in rows] == ["smpc", "smpc_fmpc"]
    printed_lines = [line for line in out.splitlines() if line.startswith("thesis_linear_lk")]
    for row, printed in zip(rows, printed_lines, strict=True):
        steps = int(printed.split("failsafe steps=")[1].split()[0])
        gap = float(printed.split("gap=")[1].split()[0])
        assert row.split(" | ")[2:5] == ["no", str(steps), f"{gap:.1f}"]
    assert demo.main(["--agents", "mpc", "--out", str(tmp_path)]) == 2


def test_faults_hit_only_their_target_and_the_invariant_is_counted() -> None:
    from agents.metrics import episode_metrics

    # Every SMPC solve fails: the EV lives on the initial failsafe, then the terminal law.
    log = run_episode("thesis_linear_lk", "smpc_fmpc", 0, agent_config={"solver": {"fail_rate": 1.0,
                      "fault_target": "smpc"}})  # fmt: skip
    m = episode_metrics(log)
    assert not log.crashed and "smpc" not in log.applied and m["uncertified_steps"] == 0
    assert all(s["fmpc_feasible"] is None for s in log.steps[1:])  # no SMPC, so no FMPC after it
    # Every FMPC solve fails, the initial one too: no failsafe is ever planned. The EV brakes
    # in its lane by the terminal law, certified wherever the re-check verifies it on the
    # observation, an emergency (uncertified) where not.
    log = run_episode("thesis_linear_lk", "smpc_fmpc", 0, agent_config={"solver": {"fail_rate": 1.0,
                      "fault_target": "fmpc", "fault_kind": "timeout"}})  # fmt: skip
    assert set(log.applied) <= {"terminal_law", "emergency"} and "terminal_law" in log.applied
    assert episode_metrics(log)["uncertified_steps"] == log.applied.count("emergency")
    assert not log.crashed and log.ego[-1][2] < 0.1  # it stood still at the end
    assert all("injected solver timeout" in s["fmpc_reason"] for s in log.steps if s["fmpc_feasible"] is False)


def test_a_stale_failsafe_is_refused_and_the_ev_brakes_in_an_emergency(monkeypatch, planner_under_way) -> None:
    """The stored failsafe was certified on the last observation and passes its re-check on
    an unchanged one. A stopped car now stands in the EV's lane just ahead: the re-check
    refuses the stored sequence, no FMPC is found (forced here), so the EV brakes in its
    lane at once, uncertified and counted, and the step says why the stored one failed."""
    env, agent, obs = planner_under_way
    assert len(agent.failsafe.remaining()) > 0
    blocked = {k: v.copy() for k, v in obs.items()}
    row = blocked["tvs"][0]
    row[1], row[2], row[3] = blocked["ego"][0] + 12.0, 0.0, blocked["ego"][1]  # 7 m bumper gap, stopped
    x0 = agent.model.state_from_obs(obs["ego"])
    guess = agent._guess(agent.previous_smpc, x0, agent.settings.horizon_smpc, 1.75, 30.0)
    assert agent.failsafe.recheck(x0, agent._scene(x0, obs["tvs"], guess))
    assert agent.failsafe.refusal_of_stored(x0, agent._scene(x0, obs["tvs"], guess)) == ""
    assert not agent.failsafe.recheck(x0, agent._scene(x0, blocked["tvs"], guess))
    refusal = agent.failsafe.refusal_of_stored(x0, agent._scene(x0, blocked["tvs"], guess))
    assert refusal.startswith("every TV: ") and "; in lane: " in refusal  # both checks, each with its reason
    real_solve = agent.fmpc.solve
    monkeypatch.setattr(agent.fmpc, "solve", lambda *a, **k: real_solve(*a, **k)._replace(feasible=False))
    action, _ = agent.predict(blocked)
    info = agent.last_step_info
    assert info["applied"] == "emergency" and info["invariant_holds"] is False
    assert info["failsafe_refusal"].startswith(refusal + "; braking now: ")  # braking cannot stop in 7 m either
    u = env.unwrapped.actions.to_physical(action)
    assert u[0] == pytest.approx(-agent.terminal_brake, abs=1e-6)  # brakes at once, at the terminal law's bound
    assert len(agent.failsafe.remaining()) == 0 and len(info["fallback"]["inputs"]) == 1


def test_where_the_stored_failsafe_fails_braking_now_is_checked_like_one(monkeypatch, planner_under_way) -> None:
    """The stored failsafe accelerates at full throttle over the whole horizon and a stopped car
    stands 90 m ahead in the EV's lane (28.75 m/s): that sequence cannot stop behind it, braking
    at the terminal law's bound from here can (69 m). With no FMPC (forced here) the EV brakes
    by the terminal law, certified by the re-check that refused the stored one, not as an
    emergency."""
    env, agent, obs = planner_under_way
    blocked = {k: v.copy() for k, v in obs.items()}
    row = blocked["tvs"][0]
    row[1], row[2], row[3] = blocked["ego"][0] + 90.0, 0.0, blocked["ego"][1]
    agent.failsafe.store(np.tile([agent.model.u_max[0], 0.0], (agent.settings.horizon_fmpc, 1)))
    x0 = agent.model.state_from_obs(blocked["ego"])
    guess = agent.failsafe.rollout(x0, 0)
    assert agent.failsafe.refusal_of_stored(x0, agent._scene(x0, blocked["tvs"], guess)) != ""
    real_solve = agent.fmpc.solve
    monkeypatch.setattr(agent.fmpc, "solve", lambda *a, **k: real_solve(*a, **k)._replace(feasible=False))
    action, _ = agent.predict(blocked)
    info = agent.last_step_info
    assert info["applied"] == "terminal_law" and info["invariant_holds"] is True and info["failsafe_refusal"] == ""
    u = env.unwrapped.actions.to_physical(action)
    assert u[0] == pytest.approx(-agent.terminal_brake, abs=1e-6)
    assert len(agent.failsafe.remaining()) == 0  # the terminal law from here on, until a plan is certified


def test_with_a_fast_car_close_behind_the_in_lane_failsafe_keeps_the_ev_certified() -> None:
    """A car 13 m behind at 34 m/s in the EV's lane (25 m/s) and one alongside in the next:
    no failsafe avoids both worst cases, the thesis' FMPC finds none and the EV brakes in an
    emergency. The in-lane failsafe leaves the cars beside and behind to avoid the EV (they
    must not run into it) and stays certified."""
    cfg = {"traffic": None, "duration": 1.0, "road": {"lanes": 2}, "tv_behaviour": {"responsible": False},
           "ego": {"model": "point_mass", "s": 100.0, "d": 1.75, "speed": 25.0},
           "tvs": [{"s": 82.0, "d": 1.75, "speed": 34.0, "maneuver": "lk"},
                   {"s": 100.0, "d": 5.25, "speed": 25.0, "maneuver": "lk"}]}  # fmt: skip
    applied = {}
    for followers in (True, False):
        trace, _ = _run("random_two_lane", "smpc_fmpc", config={"responsible_followers": followers}, **cfg)
        applied[followers] = [t["applied"] for t in trace]
        assert all(t["invariant_holds"] == (followers is True) for t in trace)
    assert "emergency" not in applied[True] and set(applied[False]) == {"emergency"}


@pytest.mark.parametrize("model", ["point_mass", "bicycle"])
def test_a_stored_in_lane_failsafe_that_still_holds_certifies_the_step_without_a_solve(monkeypatch, model) -> None:
    """Eight TVs around the EV (``scripts/bench_planner.py``'s traffic), some behind it: no
    failsafe avoids every worst case, the in-lane one certifies the SMPC's input on most
    steps. Where the stored one, after its first input, still holds in the lane from x_1
    (the shifted sequence of thesis 3.6's recursive feasibility), it certifies the step
    with no in-lane FMPC solved, and it is what is stored. The independent safety monitor
    accepts every step's fallback either way."""
    from agents.failsafe import Failsafe

    cfg = {"duration": 3.0, "ego": {"model": model, "s": 60.0, "speed": 27.0}, "observation": {"max_tvs": 8},
           "traffic": {"count": [8, 8], "s_ahead": [-45.0, 95.0], "speed": [24.0, 28.0], "p_lc": [0.1, 0.4],
                       "maneuver_start": [2.0, 10.0], "min_gap": 8.0}}  # fmt: skip
    calls: list[tuple] = []
    real_reuse, real_solve = Failsafe.reused_in_lane, Failsafe.solve_in_lane

    def reuse(self, x1, *args):
        stored = None if self.inputs is None else self.inputs.copy()
        found = real_reuse(self, x1, *args)
        calls.append(("reuse", stored, found))
        return found

    monkeypatch.setattr(Failsafe, "reused_in_lane", reuse)

    def solve(self, *args, **kwargs):
        calls.append(("solve",))
        return real_solve(self, *args, **kwargs)

    monkeypatch.setattr(Failsafe, "solve_in_lane", solve)
    for reused in (True, False):
        calls.clear()
        log = run_episode("random_two_lane", "smpc_fmpc", 0, env_config=cfg,
                          agent_config={"reuse_in_lane_failsafe": reused})  # fmt: skip
        assert all(verdict.safe for verdict in log.monitor) and not log.crashed
        assert all(step["invariant_holds"] for step in log.steps)
        hits = [c for c in calls if c[0] == "reuse" and c[2] is not None]
        if not reused:
            assert not hits and calls.count(("solve",)) >= len(log.steps) // 2
            continue
        assert len(hits) >= len(log.steps) // 2
        for _, stored, found in hits:
            assert found.feasible and found.iterations == 0
            n_kept = min(len(stored) - 1, len(found.u))
            np.testing.assert_array_equal(found.u[:n_kept], stored[1 : 1 + n_kept])  # the shifted sequence
        assert calls.count(("solve",)) <= len(log.steps) - len(hits)  # none where it was reused


def test_the_point_mass_footprint_is_the_envs_turned_body() -> None:
    """The planner bounds the body the env collides: turned along the velocity's course
    (``RoadFrameVehicle.heading_error``), half a metre wider at 5 m/s in a lane change."""
    env = gym.make("gridmpc-highway-v0", scenario="random_two_lane")
    env.reset(seed=0)
    base = env.unwrapped
    model = make_agent("smpc_fmpc", env).model
    assert model.name == "point_mass"
    for v_s, v_d in ((25.0, 0.0), (25.0, 1.0), (5.0, -1.2), (0.5, 0.4)):
        ego = base.ego
        ego.state[1], ego.state[3] = v_s, v_d
        phi = ego.heading_error
        corners = np.array([[sx * ego.LENGTH / 2, sy * ego.WIDTH / 2] for sx in (-1, 1) for sy in (-1, 1)])
        rot = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
        extent = np.abs(corners @ rot.T).max(axis=0)
        half_s, half_d = model.footprint_half(np.array([[0.0, v_s, 1.75, v_d]]), 0.0)
        assert (half_s[0], half_d[0]) == pytest.approx(tuple(extent), abs=1e-9)
    env.close()


def test_lane_entry_is_where_the_turned_body_stays_inside_the_last_lane(planner_under_way) -> None:
    _, agent, _ = planner_under_way
    failsafe = agent.failsafe
    states = np.zeros((6, 4))
    states[:, 1] = 20.0
    states[:, 2] = [3.3, 3.6, 4.0, 4.4, 4.7, 5.0]  # across the line at 3.5 into the lane at 5.25
    states[:, 3] = [1.0, 1.5, 1.5, 1.2, 0.8, 0.4]
    first, band = failsafe.lane_entry(states)
    _, half_d = agent.model.footprint_half(states, 0.0)
    assert states[first, 2] - half_d[first] >= 3.5 + 0.05 > states[first - 1, 2] - half_d[first - 1]
    assert band[0] <= 5.25 <= band[1]
    assert failsafe.lane_entry(states[:3]) is None  # ends across the line
    assert failsafe.lanes_touched(states[0]) == [1.75, 5.25] and failsafe.lanes_touched(states[-1]) == [5.25]


@pytest.mark.parametrize(
    ("scenario", "seed", "certified"),
    [("family:braking:tv_bounds=thesis:tv_behaviour=non_reactive", 900051, True),  # failsafe left its regions
     ("family:braking:tv_bounds=thesis:tv_behaviour=non_reactive", 900093, True),  # a corner cut between samples
     ("family:dense:tv_bounds=thesis:tv_behaviour=non_reactive", 900138, True),  # the turned body spanned lanes
     # an overtaker in the EV's band; later, creeping at 1 m/s into a jam, two steps brake uncertified
     ("family:braking:tv_bounds=realistic:tv_behaviour=non_reactive", 900083, False)],
)  # fmt: skip
def test_a_lane_change_with_a_car_behind_or_beside_stays_safe(scenario: str, seed: int, certified: bool) -> None:
    """Development seeds (900000 on) of the classes the campaign found: the EV brakes across
    a lane line while a car closes from behind in the next lane, or moves over beside a car
    that overtook it. The failsafe brings the body into a lane first, holding the cars
    behind until it is inside, and holds a car in the EV's band against it; the independent
    monitor finds nothing to blame the EV for."""
    from gridmpc_env.families import load_family, parse_family

    family, options = load_family(scenario), parse_family(scenario)
    log = run_episode(family.base, "smpc_fmpc", seed, env_config=family.sample(seed, options.behaviour, options.bounds))
    assert all(verdict.safe for verdict in log.monitor)
    assert ("emergency" not in log.applied) == certified
    assert not (log.contact and log.contact["at_fault"])


def test_an_emergency_keeps_the_body_on_the_road_where_the_gentle_hold_would_not() -> None:
    """Nothing is certified on an emergency step, so the emergency law alone must keep the
    EV on the road. The state of stock seed 21000 (shielded SAC): 0.4 m inside the left
    edge, heading for it at 1.1 m/s. Simulated on the env's own bicycle (Euler sub-steps,
    sharing no code with the planner's model): the terminal law's gentle hold leaves the
    road; the emergency law brakes as hard and stays on it to a standstill."""
    from gridmpc_env.ev_models import bicycle_step, speed_limited_accel

    env = gym.make("gridmpc-highway-v0", scenario="thesis_bicycle_lc")
    agent = make_agent("smpc_fmpc", env)
    failsafe, config = agent.failsafe, env.unwrapped.config
    width, half = failsafe.sets.geometry.width, config.ego.width / 2
    l_r = l_f = config.ego.length / 2
    x0 = np.array([0.0, 20.8, width - half - 0.4, 0.075])  # s, v, d, phi

    def drive(law) -> float:
        """The highest d the body's centre reaches, braking to a standstill under ``law``."""
        x, top, h = x0.copy(), x0[2], 1.0 / config.simulation_frequency
        for _ in range(100):
            u = np.clip(law(x), failsafe.model.u_min, failsafe.model.u_max)
            for _ in range(config.substeps):
                accel = speed_limited_accel(float(u[0]), float(x[1]), (0.0, 1e3), h)
                x = bicycle_step(x, np.array([accel, u[1]]), h, 0.0, l_r, l_f)
                top = max(top, x[2])
            if x[1] <= 0.0:
                break
        assert x[1] <= 0.0  # it stood still
        return float(top)

    assert drive(failsafe.terminal_law) > width - half  # the premise: the hold leaves the road
    assert failsafe.emergency_law(x0)[0] == failsafe.terminal_law(x0)[0]  # braking as hard
    assert drive(failsafe.emergency_law) <= width - half
    x_mid = np.array([0.0, 20.8, width / 4, 0.0])  # mid lane: the emergency is the terminal law
    np.testing.assert_array_equal(failsafe.emergency_law(x_mid), failsafe.terminal_law(x_mid))
