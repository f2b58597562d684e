"""``shield:<agent>``: the FMPC guarding any agent, as an agent and as a wrapper."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from agents import benchmark, check_agent_name, make_agent
from agents.episode import run_episode
from agents.shield import ShieldWrapper


def test_the_shield_keeps_the_smpc_alone_out_of_the_collision_it_runs_into() -> None:
    """random_two_lane seed 2: the SMPC alone runs into a TV, at fault (test_campaign).
    Behind the shield it does not, the monitor finds nothing, and where the shield did
    not intervene the SMPC's own action was applied."""
    alone = run_episode("random_two_lane", "smpc", 2)
    assert alone.crashed and alone.contact["at_fault"]
    log = run_episode("random_two_lane", "shield:smpc", 2)
    assert not log.crashed and all(v.safe for v in log.monitor)
    intervened = [bool(s["intervened"]) for s in log.steps]
    assert 0 < sum(intervened) < len(intervened)
    for step, applied, was in zip(log.steps, log.inputs, intervened, strict=True):
        if not was:
            np.testing.assert_allclose(applied, step["proposed"], atol=1e-5)


def test_the_wrapper_shields_a_reckless_policy_in_the_loop() -> None:
    """Full throttle straight ahead behind a slower TV: the wrapper lets the policy drive
    while the FMPC certifies it and brakes for it when not; the episode ends without a
    collision, and info says which steps it took over."""
    env = ShieldWrapper(gym.make("gridmpc-highway-v0", scenario="thesis_linear_lk"))
    env.reset(seed=0)
    done, shield = False, []
    while not done:
        _, _, terminated, truncated, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        shield.append(info["shield"])
        done = terminated or truncated
    assert not info["crashed"]
    assert any(s["intervened"] for s in shield) and any(not s["intervened"] for s in shield)
    assert all(s["invariant_holds"] for s in shield)
    with pytest.raises(RuntimeError, match="reset"):
        ShieldWrapper(gym.make("gridmpc-highway-v0", scenario="thesis_linear_lk")).step(np.zeros(2))


@pytest.mark.parametrize("model", ["point_mass", "bicycle"])
def test_the_shield_keeps_a_policy_that_steers_for_the_edge_on_the_road(model: str) -> None:
    """A policy that steers for the right road edge at full lateral input, on an empty road:
    unshielded it leaves the road; behind the shield it does not, and the shield lets it
    steer (in full or limited to the nearest certified input) while a failsafe is certified."""
    config = {"traffic": None, "duration": 8.0, "ego": {"model": model, "d": 1.75}}
    for shield in (False, True):
        env = gym.make("gridmpc-highway-v0", scenario="random_two_lane", config=config)
        env = ShieldWrapper(env) if shield else env
        env.reset(seed=0)
        done, steered, refused = False, [], []
        while not done:
            _, _, terminated, truncated, info = env.step(np.array([0.3, -1.0], dtype=np.float32))
            done = terminated or truncated
            if shield:
                steered.append(info["shield"]["applied"] in ("agent", "agent_limited"))
                refused.append(info["shield"]["applied"] not in ("agent", "agent_limited"))
                assert info["shield"]["invariant_holds"]
        assert info["offroad"] != shield
        if shield:
            assert not info["crashed"] and any(steered) and any(refused)


def test_the_shield_refuses_a_proposal_whose_own_step_leaves_the_road() -> None:
    """rl_hard's seed 5043 (now a development case): the committed PPO steers the bicycle
    toward the edge of a curved road. The FMPC from x_1 bounds only the states after x_1, and
    it certified a failsafe from an x_1 whose turned body was over the edge: the EV left the
    road behind the shield. The shield checks x_1 itself now: it refuses those proposals,
    the EV stays on the road, and the monitor finds nothing."""
    from gridmpc_env.families import load_family, parse_family

    scenario = "family:braking:tv_behaviour=responsible"
    family, options = load_family(scenario), parse_family(scenario)
    overrides = family.sample(5043, options.behaviour, options.bounds)
    assert overrides["ego"]["model"] == "bicycle" and overrides["road"]["curvature"] != 0  # the premise
    log = run_episode(family.base, "shield:ppo", 5043, env_config=overrides)
    reasons = [step["fmpc_reason"] for step in log.steps if step["intervened"]]
    assert any(r.startswith("proposal: the body leaves the road") for r in reasons)
    assert not log.offroad and not log.crashed and all(v.safe for v in log.monitor)


@pytest.mark.parametrize(
    ("scenario", "seed"),
    [("family:mixed:tv_behaviour=responsible", 5032), ("family:dense:tv_behaviour=responsible", 5067)],
)
def test_a_failsafe_the_shield_certifies_still_holds_a_step_later(scenario: str, seed: int) -> None:
    """rl_hard's seeds 5032 and 5067 (now development cases): a failsafe certified behind a
    proposal failed its re-check one step later, no re-plan was found, and the emergency
    braking that followed was flagged by the monitor. In 5032 the in-lane failsafe ended on
    its lane band's edge, which the re-check's lane test refused by a rounding
    (:meth:`Failsafe.lane_band` now allows the solver's tolerance, as its verification
    does); in 5067 the stored tail, reused behind a proposal that turned the bicycle, ended
    in the band still drifting across the road, and the terminal law carried it out
    (:meth:`Failsafe.settles`). Now every step keeps a certified fallback the monitor accepts."""
    from gridmpc_env.families import load_family, parse_family

    family, options = load_family(scenario), parse_family(scenario)
    overrides = family.sample(seed, options.behaviour, options.bounds)
    log = run_episode(family.base, "shield:ppo", seed, env_config=overrides)
    assert not log.crashed and all(v.safe for v in log.monitor)
    assert all(step["applied"] != "emergency" for step in log.steps)


def _failsafe(scenario: str = "family:dense:tv_behaviour=responsible", seed: int = 5067):
    from gridmpc_env.families import load_family, parse_family
    from gridmpc_env.registration import make_env

    family, options = load_family(scenario), parse_family(scenario)
    env = make_env(family.base, family.sample(seed, options.behaviour, options.bounds))
    env.reset(seed=seed)
    return make_agent("smpc_fmpc", env).failsafe


def test_the_lane_band_allows_the_solvers_tolerance() -> None:
    failsafe = _failsafe()
    low, high = failsafe.lane_band(np.array([0.0, 20.0, 5.25, 0.0]))
    tol = failsafe.settings.solver.constraint_tolerance
    assert failsafe.lane_band(np.array([0.0, 20.0, high + tol / 2, 0.0])) == (low, high)
    assert failsafe.lane_band(np.array([0.0, 20.0, high + 2 * tol, 0.0])) is None


def test_a_failsafe_settles_only_if_the_terminal_law_keeps_it_in_the_band() -> None:
    """The terminal law from an end state in the band: aligned with the lane it stays there;
    still turned across the road (5067's reused tail: heading -0.056 rad at 27 m/s) it leaves."""
    from agents.mpc import Terminal

    failsafe = _failsafe()
    centre = 5.25
    low, high = failsafe.lane_band(np.array([0.0, 27.0, centre, 0.0]))
    terminal = Terminal(30.0, np.zeros((0, 2)), -np.inf, 0.0, 0.0, (low, high))
    aligned = np.array([300.0, 27.0, low + 0.05, 0.0])
    drifting = np.array([300.0, 27.0, low + 0.08, -0.056])
    assert failsafe.settles(aligned, terminal)
    assert not failsafe.settles(drifting, terminal)
    assert failsafe.settles(drifting, terminal._replace(d_band=(-np.inf, np.inf)))  # the thesis' set: d free
    tail = failsafe.terminal_law_rollout(drifting, 30)[0]
    assert tail[:, 2].min() < low  # the premise, by the law itself


@pytest.mark.parametrize(
    ("name", "message"),
    [("shield:", "takes an agent"), ("shield:smpc_fmpc", "takes an agent"), ("shield:shield:idm", "takes an agent"),
     ("shield:nosuch", "unknown agent 'nosuch'")],
)  # fmt: skip
def test_bad_shield_names_are_refused(name: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        check_agent_name(name)


def test_the_runner_reports_the_intervention_rate(tmp_path: Path) -> None:
    argv = ["--scenarios", "thesis_linear_lk", "--agents", "shield:idm,idm", "--episodes", "1", "--no-plots",
            "--out", str(tmp_path)]  # fmt: skip
    assert benchmark.main(argv) == 0
    rows = {r["agent"]: r for r in benchmark.read_rows(tmp_path / "episodes.csv")}
    assert 0.0 <= float(rows["shield:idm"]["intervention_rate"]) <= 1.0 and rows["idm"]["intervention_rate"] == "nan"
    env = gym.make("gridmpc-highway-v0", scenario="thesis_linear_lk")
    assert make_agent("shield:ppo", env).inner.name.startswith("ppo:")


def test_the_wrapper_follows_a_mixture_from_episode_to_episode() -> None:
    """A FamilyMixture builds each episode's env anew: the shield guards the one driven now."""
    from gridmpc_env.env import unwrap
    from gridmpc_env.mixture import FamilyMixture

    env = ShieldWrapper(FamilyMixture(["family:cut_in", "family:jam_tail"]))
    lanes = set()
    for seed in range(4):
        env.reset(seed=seed)
        assert env.guard.env is unwrap(env)
        lanes.add(unwrap(env).config.road.lanes)
        _, _, _, _, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
        assert set(info["shield"]) == {"applied", "intervened", "invariant_holds"}
    assert len(lanes) > 1  # the draws really changed the road


def test_a_policy_trains_with_the_shield_in_the_loop(tmp_path: Path) -> None:
    """gridmpc-train --shield on the mixture: the shield sits between the policy and every
    training and evaluation env, and the manifest says so (its command retrains it)."""
    pytest.importorskip("stable_baselines3", reason="the 'rl' extra is not installed")
    from agents import train

    out = tmp_path / "shielded.zip"
    argv = ["--algo", "ppo", "--scenario", "mixture", "--timesteps", "64", "--eval-freq", "64", "--eval-episodes",
            "1", "--out", str(out), "--shield", "--set", "n_envs=2", "--set", "n_steps=32", "--set", "batch_size=32",
            "--set", "n_epochs=2"]  # fmt: skip
    assert train.main(argv) == 0
    manifest = json.loads(out.with_suffix(".json").read_text())
    assert manifest["shield"] is True and "--shield" in manifest["command"]
    env = train.make_env("mixture", shield=True)
    assert isinstance(env.env, ShieldWrapper)


def test_a_refused_proposal_is_limited_to_the_nearest_certified_input() -> None:
    """The minimal intervention (``shield_search``): where the FMPC refuses a proposal (full
    steering for the road edge), the input applied is the failsafe's with its acceleration
    moved part of the way toward the proposal's, and the fallback committed behind it is
    safe by the monitor, which shares no code with the planner; with no search only the
    failsafe's own input is."""
    from agents import load_agent_config
    from agents.planner import GridMPCAgent
    from gridmpc_env.env import unwrap
    from gridmpc_env.safety import Fallback, SafetyMonitor

    config = {"traffic": None, "duration": 4.0, "ego": {"model": "bicycle", "d": 1.75}}
    applied = {}
    for search in (0, 2):
        env = gym.make("gridmpc-highway-v0", scenario="random_two_lane", config=config)
        base = unwrap(env)
        guard = GridMPCAgent(base, load_agent_config("smpc_fmpc", {"shield_search": search}), mode="smpc_fmpc")
        obs, _ = env.reset(seed=0)
        guard.reset(0)
        monitor, names = SafetyMonitor(base), []
        for _ in range(12):
            u = guard.shield(obs, base.actions.to_physical(np.array([0.3, -1.0])))
            step = guard.last_step_info
            committed = step["fallback"]
            assert monitor.check(Fallback(np.asarray(committed["inputs"]), float(committed["brake"]))).safe
            if step["applied"] == "agent_limited":
                alpha, u_fs = step["limited"], step["failsafe_input"]
                assert 0.0 < alpha < 1.0
                accel = u_fs[0] + alpha * (step["proposed"][0] - u_fs[0])
                np.testing.assert_allclose(u, np.clip([accel, u_fs[1]], guard.model.u_min, guard.model.u_max))
            names.append(step["applied"])
            obs, *_ = env.step(base.actions.to_normalized(u))
        applied[search] = names
    assert "agent_limited" not in applied[0] and "agent_limited" in applied[2]


def test_the_minimal_intervention_keeps_the_ev_in_its_lane_band() -> None:
    """rl_hard's seed 6060 (now a development case): IDM / MOBIL steers for the next lane
    with a fast car closing from behind. A search that blended the steering too drifted the
    body onto the lane line, where the in-lane failsafe no longer leaves the car behind out,
    and the failsafe ended in an emergency braking the monitor flagged. The search moves the
    acceleration only: no violation, and the contact is the follower's (from behind)."""
    from gridmpc_env.families import load_family, parse_family

    scenario = "family:dense:tv_behaviour=responsible"
    family, options = load_family(scenario), parse_family(scenario)
    overrides = family.sample(6060, options.behaviour, options.bounds)
    log = run_episode(family.base, "shield:idm", 6060, agent_config={"shield_search": 2}, env_config=overrides)
    assert any(step["applied"] == "agent_limited" for step in log.steps)
    assert all(v.safe for v in log.monitor) and all(step["applied"] != "emergency" for step in log.steps)
    assert not log.contact or not log.contact["at_fault"]


@pytest.mark.parametrize("search", [0, 2])
def test_the_shielded_sac_keeps_a_failsafe_behind_a_lane_change(search: int) -> None:
    """rl_hard's declared seed 7047 (now a development case): SAC changes lanes to the left
    on a curve, a non-reactive car 17 m behind in the lane beyond drifting toward the EV's
    target lane. With two bisections the shield accepted a gentler braking in mid-change; a
    step later only an in-lane failsafe was left, the replan's, solved to the very edge of
    the terminal set's stopping rows. Those rows are tangents to the stopping limit: an end
    between two of them lay 0.2 m past the limit, the terminal law carried it out of the
    rows, the next re-check refused it, and the emergency braking that followed was flagged
    by the monitor. The in-lane replan now ends ``acceptance_margin`` inside the set first,
    as the other replans do: with and without the search, no emergency, no violation."""
    from gridmpc_env.families import load_family, parse_family

    scenario = "family:mixed:tv_behaviour=non_reactive"
    family, options = load_family(scenario), parse_family(scenario)
    overrides = family.sample(7047, options.behaviour, options.bounds)
    assert overrides["ego"]["model"] == "bicycle"  # the premise
    log = run_episode(family.base, "shield:sac", 7047, agent_config={"shield_search": search}, env_config=overrides)
    assert search == 0 or any(step["applied"] == "agent_limited" for step in log.steps)
    assert all(step["applied"] != "emergency" for step in log.steps)
    assert all(v.safe for v in log.monitor)


def test_a_stored_failsafe_keeps_its_certificate_while_a_slow_queue_two_lanes_over_falls_behind() -> None:
    """rl_hard's declared seed 8018 (now a development case): the shielded SAC accelerates in
    the right lane past a braking queue two lanes over. The terminal set counts a TV ahead
    that can reach the EV's lane before the EV stands still; that window was the worst case
    over any plan from now, which slides a step further with every step. A queued car the
    certificate of step 58 rightly left out (it reaches the lane only after the certified
    braking has stopped the EV) was counted at step 59, the stored failsafe had to end ahead
    of it, and 12 steps braked uncertified. A known plan (the re-check, a reused tail) is now
    asked about its own stop and a step more, which comes a step nearer each step (with the
    TV's body turned by its lateral speed bound): no emergency, no violation."""
    from gridmpc_env.families import load_family, parse_family

    scenario = "family:braking:tv_behaviour=non_reactive"
    family, options = load_family(scenario), parse_family(scenario)
    overrides = family.sample(8018, options.behaviour, options.bounds)
    log = run_episode(family.base, "shield:sac", 8018, agent_config={"shield_search": 2}, env_config=overrides)
    assert sum(step["applied"] in ("agent", "agent_limited") for step in log.steps) > len(log.steps) / 2  # the premise
    assert all(step["applied"] != "emergency" for step in log.steps)
    assert all(v.safe for v in log.monitor) and not log.crashed


@pytest.mark.parametrize("search", [0, 2])
@pytest.mark.parametrize("behaviour, seed", [("responsible", 9040), ("non_reactive", 921000)])
def test_the_shielded_sac_keeps_the_bicycle_on_the_road_behind_a_braking_car(behaviour: str, seed: int,
                                                                           search: int) -> None:  # fmt: skip
    """rl_hard's declared seed 9040 (now a development case; both TV behaviours draw the same
    episode): the bicycle EV at 27 m/s behind a car that brakes, the failsafe a lane change
    to the left. With two bisections the shield applies the limited input at steps 11 and 13
    and the replanned failsafe at 12 and 14. Step 14's replan ended on a stopping row (no
    margin left); at step 15 its tail, a step further by the terminal law and still inside
    the exact stopping set, lay 0.14 m beyond that step's rows, whose chords had moved: the
    re-check refused it, and 4 emergency steps carried the bicycle, still heading left, over
    the left edge. The re-check of a known sequence now tests the exact condition at its end
    speed (``TerminalSets.terminal(exact=True)``). Development seed 921000 (non-reactive,
    4 lanes, a failsafe lane change to the right at 27 m/s) then still lost its certificate:
    the end of a replan on the exact set's edge lay 2.3 cm out of it a step later, because
    the env's Euler sub-steps carry the braking bicycle further than continuous braking
    (``braking_margin`` counts them now). No emergency, on the road, either way."""
    from agents.metrics import episode_metrics
    from gridmpc_env.families import load_family, parse_family

    scenario = f"family:braking:tv_behaviour={behaviour}"
    family, options = load_family(scenario), parse_family(scenario)
    overrides = family.sample(seed, options.behaviour, options.bounds)
    assert overrides["ego"]["model"] == "bicycle"  # the premise
    log = run_episode(family.base, "shield:sac", seed, agent_config={"shield_search": search}, env_config=overrides)
    assert episode_metrics(log)["offroad"] == 0.0
    assert all(step["applied"] != "emergency" for step in log.steps)


@pytest.mark.parametrize("search", [0, 2])
def test_the_shielded_ppos_replanned_failsafe_leaves_room_for_a_slow_car_in_the_next_lane(search: int) -> None:
    """rl_hard's declared seed 9010 (now a development case): dense traffic, non-reactive
    TVs, the bicycle EV at 8 m/s. With two bisections the shield applied a replanned
    failsafe at 12.0 s that the monitor found unsafe: a car 6.6 m ahead in the next lane at
    3.2 m/s, moving over at 0.61 m/s, that had overtaken the EV, so that it counts only once
    its body is in the EV's band. Turned by its heading its body reached 3.757 m, the EV's
    band began at 3.751 m; the terminal set measured it by its half width (3.46 m) and left
    it out. It now turns the body as the env does (``TerminalSets.half_across``)."""
    from gridmpc_env.families import load_family, parse_family

    scenario = "family:dense:tv_behaviour=non_reactive"
    family, options = load_family(scenario), parse_family(scenario)
    overrides = family.sample(9010, options.behaviour, options.bounds)
    log = run_episode(family.base, "shield:ppo", 9010, agent_config={"shield_search": search}, env_config=overrides)
    assert all(v.safe for v in log.monitor)


def test_the_shielded_ppo_never_takes_an_in_lane_plan_the_cars_behind_reach_for_a_failsafe() -> None:
    """Development seed 922003 (braking, non-reactive TVs, the point mass on 3 lanes): the
    shield's failsafe moves the EV back into the left lane, a car 9 m behind in that lane at
    18 m/s. The in-lane replan's solve was feasible but the car behind reached the body
    before it was inside the lane, and the loop that tried a second guess returned that
    solve anyway: applied as a failsafe, a step later its re-check failed, and the emergency
    braking across the line was a side violation. The in-lane FMPC now refuses such a solve."""
    from gridmpc_env.families import load_family, parse_family

    scenario = "family:braking:tv_behaviour=non_reactive"
    family, options = load_family(scenario), parse_family(scenario)
    overrides = family.sample(922003, options.behaviour, options.bounds)
    log = run_episode(family.base, "shield:ppo", 922003, env_config=overrides)
    assert all(v.safe for v in log.monitor)
    assert all(step["applied"] != "emergency" for step in log.steps)


def test_an_agent_name_sets_the_guards_planner_settings(tmp_path: Path) -> None:
    """``shield:idm:shield_search=2`` is the shielded IDM with its guard's search at 2 (as a
    family takes options), a row of its own in a run beside ``shield:idm``; a setting on an
    agent without a planner, an unknown key or a bad value is refused, naming it."""
    env = gym.make("gridmpc-highway-v0", scenario="random_two_lane")
    assert make_agent("shield:idm:shield_search=2", env).guard.settings.shield_search == 2
    assert make_agent("shield:idm", env).guard.settings.shield_search == 0
    assert make_agent("smpc_fmpc:acceptance_margin=1.5", env).settings.acceptance_margin == 1.5
    for name, message in (("idm:shield_search=2", "only smpc, smpc_fmpc and shield:<agent>"),
                          ("shield:idm:nosuch=1", "unknown config key 'nosuch'"),
                          ("shield:idm:shield_search=-1", "shield_search: must be >= 0")):  # fmt: skip
        with pytest.raises(ValueError, match=message):
            check_agent_name(name)
    env.close()
    agents = "shield:idm,shield:idm:shield_search=2"
    argv = ["--scenarios", "family:cut_in:tv_behaviour=non_reactive", "--agents", agents, "--episodes", "1",
            "--seed", "919001", "--out", str(tmp_path), "--no-plots"]  # fmt: skip
    assert benchmark.main(argv) == 0
    rows = {r["agent"]: r for r in benchmark.read_rows(tmp_path / "episodes.csv")}
    assert set(rows) == set(agents.split(",")) and all(r["status"] == "ok" for r in rows.values())
    assert float(rows["shield:idm"]["limited_rate"]) == 0.0 < float(rows["shield:idm:shield_search=2"]["limited_rate"])
