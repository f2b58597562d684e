"""gridmpc-train and SB3 agents: the CLI, the manifest, and refusing mismatched models."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from agents import benchmark, make_agent, train
from agents.rl import ModelError, check_model, interface_digest
from gridmpc_env.env import unwrap


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory) -> Path:
    """A PPO policy trained for one rollout (the CLI smoke test of gridmpc-train)."""
    out = tmp_path_factory.mktemp("model") / "ppo_tiny.zip"
    argv = ["--algo", "ppo", "--scenario", "random_two_lane", "--timesteps", "64", "--seed", "1",
            "--eval-freq", "64", "--eval-episodes", "1", "--out", str(out), *SMALL_PPO]  # fmt: skip
    assert train.main(argv) == 0
    return out


SMALL_PPO = ["--set", "n_envs=2", "--set", "n_steps=32", "--set", "batch_size=32", "--set", "n_epochs=2"]
"""A PPO rollout of 64 steps: the CLI smoke tests' budget."""


def test_train_writes_model_manifest_and_curve(tiny_model: Path) -> None:
    manifest = json.loads(tiny_model.with_suffix(".json").read_text())
    env = gym.make("gridmpc-highway-v0", scenario="random_two_lane")
    assert manifest["interface_digest"] == interface_digest(env, "road") and manifest["observation_kind"] == "road"
    assert manifest["algo"] == "ppo" and manifest["seed"] == 1 and manifest["timesteps"] >= 64
    assert manifest["command"].startswith("gridmpc-train --algo ppo")
    assert {"stable-baselines3", "torch", "gymnasium", "highway-env"} <= set(manifest["versions"])
    assert manifest["eval"]["history"] and "collision_rate" in manifest["best"]
    assert tiny_model.with_suffix(".png").stat().st_size > 10_000
    assert manifest["onnx"]["file"] == "ppo_tiny.onnx" and tiny_model.with_suffix(".onnx").is_file()


def test_interface_digest_ignores_traffic_but_not_the_ev_model() -> None:
    digest = lambda name: interface_digest(gym.make("gridmpc-highway-v0", scenario=name))  # noqa: E731
    assert digest("random_two_lane") == digest("thesis_linear_lk")  # same EV, road lanes, dt
    assert digest("random_curved_bicycle") == digest("thesis_curved_two_tv") == digest("thesis_bicycle_lc")
    assert digest("random_two_lane") != digest("thesis_bicycle_lc")


def test_sb3_agent_drives_and_is_deterministic(tiny_model: Path) -> None:
    env = gym.make("gridmpc-highway-v0", scenario="thesis_linear_lk")
    agent = make_agent(f"sb3:{tiny_model}", env)
    obs, _ = env.reset(seed=0)
    first, _ = agent.predict(obs)
    again, _ = agent.predict(obs)
    assert first.shape == (2,) and np.array_equal(first, again)
    obs, *_ = env.step(first)


@pytest.mark.parametrize(
    ("corrupt", "message"),
    [
        (lambda o: o.pop("tvs"), "observation lacks 'tvs'"),
        (lambda o: o.__setitem__("tvs", o["tvs"][:2]), r"observation\['tvs'\] has shape \(2, 10\)"),
        (lambda o: o["ego"].__setitem__(2, np.nan), r"observation\['ego'\] holds NaN or inf"),
        (lambda o: o["occupancy"].__setitem__((0, 0), np.inf), r"observation\['occupancy'\] holds NaN or inf"),
    ],
)
def test_agents_refuse_bad_observations(tiny_model: Path, corrupt, message: str) -> None:
    env = gym.make("gridmpc-highway-v0", scenario="thesis_linear_lk")
    obs, _ = env.reset(seed=0)
    corrupt(obs)
    for name in (f"sb3:{tiny_model}", "smpc_fmpc"):
        if name == "smpc_fmpc" and "occupancy" in message:
            continue  # the planner does not read the occupancy channel
        with pytest.raises(ValueError, match=message):
            make_agent(name, env).predict(obs)


def test_mismatched_and_broken_models_are_refused(tiny_model: Path, tmp_path: Path) -> None:
    bicycle = gym.make("gridmpc-highway-v0", scenario="thesis_bicycle_lc")
    with pytest.raises(ModelError, match=r"another env interface .*ego_model: model 'point_mass' vs env 'bicycle'"):
        check_model(tiny_model, bicycle)
    with pytest.raises(ModelError, match="model file not found"):
        check_model(tmp_path / "none.zip", bicycle)
    orphan = tmp_path / "orphan.zip"
    orphan.write_bytes(tiny_model.read_bytes())
    with pytest.raises(ModelError, match="manifest not found"):
        check_model(orphan, bicycle)
    broken = tmp_path / "broken.zip"
    broken.write_bytes(b"not a zip")
    manifest = json.loads(tiny_model.with_suffix(".json").read_text())
    broken.with_suffix(".json").write_text(json.dumps(manifest))
    point_mass = gym.make("gridmpc-highway-v0", scenario="random_two_lane")
    with pytest.raises(ModelError, match="cannot load ppo model"):
        make_agent(f"sb3:{broken}", point_mass)


def test_bench_runs_an_sb3_model_and_refuses_a_mismatch(tiny_model: Path, tmp_path: Path, capsys) -> None:
    argv = ["--scenarios", "random_two_lane", "--agents", f"sb3:{tiny_model}", "--episodes", "1"]
    assert benchmark.main([*argv, "--out", str(tmp_path / "ok")]) == 0
    with (tmp_path / "ok" / "episodes.csv").open() as f:
        (row,) = list(csv.DictReader(f))
    assert row["status"] == "ok" and row["agent"] == f"sb3:{tiny_model}" and float(row["planner_ms_p50"]) > 0
    capsys.readouterr()
    argv[1] = "thesis_bicycle_lc"
    assert benchmark.main([*argv, "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err
    assert "on scenario 'thesis_bicycle_lc'" in err and "another env interface" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "bad" / "episodes.csv").exists()
    assert benchmark.main([*argv[:3], "sb3:nowhere.zip", "--out", str(tmp_path / "bad")]) == 2
    assert "model file not found" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--algo", "dqn"], "unknown --algo 'dqn'"),
        (["--timesteps", "0"], "--timesteps must be > 0"),
        (["--scenario", "nowhere"], "unknown scenario 'nowhere'"),
        (["--out", "model.pt"], "--out must end in .zip"),
        (["--out", "/proc/forbidden/m.zip"], "cannot write to"),
        (["--set", "n_step=8"], "--set n_step: not a hyperparameter of ppo"),
        (["--set", "n_steps"], "--set expects KEY=VALUE, got 'n_steps'"),
        (["--set", "policy_kwargs.activation_fn=gelu"], "'gelu' is not one of relu, tanh"),
    ],
)
def test_train_bad_input_is_one_line_and_exit_2(capsys, argv, message) -> None:
    base = {"--algo": "ppo", "--timesteps": "64", "--out": "/tmp/never-written.zip"}
    base.update(dict(zip(argv[::2], argv[1::2], strict=True)))
    code = train.main([x for kv in base.items() for x in kv])
    err = capsys.readouterr().err
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1


def test_committed_baselines_fit_every_default_scenario(tmp_path: Path) -> None:
    """The models under models/ load for every scenario of the default suite (the main job)."""
    suite = benchmark.load_suite("default")
    assert {"ppo", "sac"} <= set(suite.agents)
    for scenario in suite.scenarios:
        env = gym.make("gridmpc-highway-v0", scenario=scenario)
        for algo in ("ppo", "sac"):
            agent = make_agent(algo, env)
            assert agent.manifest["timesteps"] > 0
    argv = ["--suite", "default", "--agents", "ppo,sac", "--episodes", "1", "--out", str(tmp_path), "--no-plots"]
    assert benchmark.main(argv) == 0
    rows = benchmark.read_rows(tmp_path / "episodes.csv")
    assert len(rows) == 2 * len(suite.scenarios) and {r["status"] for r in rows} == {"ok"}


COMMITTED = sorted((Path(__file__).parents[2] / "models").glob("*.zip"))


def _env_of(manifest: dict) -> gym.Env:
    """The env a committed model is checked on: its training scenario, or for a model of the
    mixture a 4-lane draw of the ``safety`` family with the model's EV."""
    from gridmpc_env.families import load_family
    from gridmpc_env.mixture import MIXTURE_ALIAS
    from gridmpc_env.registration import make_env

    if manifest["scenario"] != MIXTURE_ALIAS:
        return make_env(manifest["scenario"])
    family = load_family("family:safety")
    overrides = family.sample(2, None, None)
    assert overrides["road"]["lanes"] == 4
    overrides["ego"] = {**overrides["ego"], "model": manifest["interface"]["ego_model"]}
    return make_env(family.base, overrides)


def test_models_readme_gives_each_committed_models_training_command() -> None:
    """The retraining commands of models/README.md are the committed manifests' (a
    ``--resume`` aside; the README may add flags after them): a new selection must update
    them."""
    import shlex

    readme = (Path(__file__).parents[2] / "models" / "README.md").read_text()
    documented = [shlex.split(line) for line in readme.splitlines() if line.startswith("gridmpc-train ")]
    for model in COMMITTED:
        command = json.loads(model.with_suffix(".json").read_text())["command"]
        argv = [a for a in shlex.split(command) if a != "--resume"]
        assert any(doc[: len(argv)] == argv for doc in documented), f"models/README.md lacks {shlex.join(argv)}"


@pytest.mark.parametrize("model", COMMITTED, ids=[p.stem for p in COMMITTED])
def test_each_onnx_policy_gives_the_torch_policys_action(model: Path) -> None:
    """The committed ONNX export against SB3's own deterministic predict, on 1000
    observations: 200 seen driving the model's scenario, 800 drawn across the feature box."""
    from agents.onnx_policy import OnnxAgent
    from agents.rl import SB3Agent, read_manifest

    manifest = read_manifest(model)
    env = _env_of(manifest)
    onnx, torch_agent = OnnxAgent(model, env), SB3Agent(model, env)
    seen, (obs, _) = [], env.reset(seed=0)
    while len(seen) < 200:
        seen.append(onnx.features.observation(obs))
        action, _ = onnx.predict(obs)
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            obs, _ = env.reset(seed=len(seen))
    space = onnx.features.observation_space
    drawn = np.random.default_rng(0).uniform(
        np.maximum(space.low, -5), np.minimum(space.high, 5), (800, space.shape[0])
    )
    features = np.concatenate([np.array(seen), drawn]).astype(np.float32)
    expected, _ = torch_agent.model.predict(features, deterministic=True)
    # float32 both ways, summed in another order: up to 1.5e-5 seen on SAC's wider layers
    # (1e-4 of the action box is under 1e-3 m/s^2), far below any policy difference.
    np.testing.assert_allclose(onnx.act(features), expected, atol=1e-4, rtol=0)
    env.close()


def test_a_tampered_onnx_file_is_refused(tmp_path: Path) -> None:
    import shutil

    from agents.onnx_policy import OnnxAgent

    for suffix in (".zip", ".json", ".onnx"):
        shutil.copy(Path(__file__).parents[2] / "models" / f"ppo_point_mass{suffix}", tmp_path / f"m{suffix}")
    env = gym.make("gridmpc-highway-v0", scenario="random_two_lane")
    OnnxAgent(tmp_path / "m.zip", env)  # as committed: fine
    with (tmp_path / "m.onnx").open("ab") as f:
        f.write(b"\0")
    with pytest.raises(ModelError, match="not the file its manifest records"):
        OnnxAgent(tmp_path / "m.zip", env)
    (tmp_path / "m.onnx").unlink()
    with pytest.raises(ModelError, match="ONNX policy not found"):
        OnnxAgent(tmp_path / "m.zip", env)


def test_the_road_observation_is_the_same_on_any_road() -> None:
    """2, 3 and 4 lanes, straight and curved, our traffic and highway-env's: the same
    features, lane-relative (the EV centred in its lane reads 0 offset)."""
    from gridmpc_env.registration import make_env
    from gridmpc_env.wrappers import RoadObservation

    shapes = set()
    for scenario, config in [("random_two_lane", None), ("random_two_lane", {"road": {"lanes": 4}}),
                             ("random_curved_bicycle", None), ("highway-fast-v0:lanes_count=3", None)]:  # fmt: skip
        env = RoadObservation(make_env(scenario, config))
        obs, _ = env.reset(seed=3)
        assert env.observation_space.contains(obs)
        shapes.add(obs.shape)
        lanes = unwrap(env).geometry.lanes
        left, right = obs[4] * 2, obs[5] * 2
        assert left + right == min(lanes - 1, 2) or (left == 2 or right == 2)
        env.close()
    assert len(shapes) == 1


def test_a_road_observation_model_drives_any_lane_count(tiny_model: Path) -> None:
    """The tiny model was trained on 2 straight lanes with the road observation: it loads
    and drives on 4 lanes and on 3 curved ones; a slots model is refused there, and on a
    bicycle EV (highway-env's traffic) the error names the EV model."""
    from gridmpc_env.registration import make_env

    for config in (
        {"road": {"lanes": 4}},
        {"road": {"lanes": 3, "curvature": 0.002, "length": 1500.0, "curve_start": 200.0}},
    ):
        env = make_env("random_two_lane", config)
        agent = make_agent(f"sb3:{tiny_model}", env)
        obs, _ = env.reset(seed=0)
        for _ in range(5):
            action, _ = agent.predict(obs)
            obs, *_ = env.step(action)
    make_agent("ppo", make_env("random_two_lane", {"road": {"lanes": 4}}))  # the committed baseline too
    with pytest.raises(ModelError, match="another env interface"):  # a slots model fits its lane count only
        make_agent("sb3:models/ppo_stock_3lanes.zip", make_env("highway-fast-v0:lanes_count=4"))
    with pytest.raises(ModelError, match="ego_model: model 'point_mass' vs env 'bicycle'"):
        make_agent(f"sb3:{tiny_model}", make_env("highway-fast-v0:lanes_count=3"))


def test_a_model_trains_on_a_mixture_of_families_and_drives_any_of_them(tmp_path: Path) -> None:
    out = tmp_path / "ppo_mix.zip"
    argv = ["--algo", "ppo", "--scenario", "family:safety,family:cut_in", "--timesteps", "64", "--seed", "2",
            "--eval-freq", "64", "--eval-episodes", "1", *SMALL_PPO, "--out", str(out)]  # fmt: skip
    assert train.main(argv) == 0
    manifest = json.loads(out.with_suffix(".json").read_text())
    assert manifest["observation_kind"] == "road" and manifest["interface"]["ego_model"] == "point_mass"
    from gridmpc_env.registration import make_env

    for lanes in (2, 3, 4):
        make_agent(f"sb3:{out}", make_env("random_two_lane", {"road": {"lanes": lanes}}))
    assert train.main([*argv[:-1], str(tmp_path / "x.zip"), "--observation", "slots"]) == 2


def test_an_interrupted_training_resumes_from_its_last_evaluation(tmp_path: Path, monkeypatch) -> None:
    """SAC (its replay buffer is part of the state), killed in its second evaluation, then
    resumed: the history, the best checkpoint and the step count carry over."""
    out = tmp_path / "sac_tiny.zip"
    argv = ["--algo", "sac", "--scenario", "random_two_lane", "--seed", "3", "--timesteps", "64", "--out", str(out),
            "--eval-freq", "32", "--eval-episodes", "1", "--set", "n_envs=1", "--set", "learning_starts=8",
            "--set", "buffer_size=256", "--set", "batch_size=8",
            "--set", "policy_kwargs.net_arch=[16, 16]"]  # fmt: skip
    evaluate = train.evaluate
    calls: list[int] = []

    def killed_in_the_second(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return evaluate(*args, **kwargs)

    monkeypatch.setattr(train, "evaluate", killed_in_the_second)
    with pytest.raises(KeyboardInterrupt):
        train.main(argv)
    progress = json.loads((train.state_dir(out) / "progress.json").read_text())
    assert [h["timesteps"] for h in progress["history"]] == [32] and out.is_file()
    monkeypatch.setattr(train, "evaluate", evaluate)
    assert train.main([*argv, "--resume"]) == 0
    manifest = json.loads(out.with_suffix(".json").read_text())
    assert manifest["timesteps"] == 64 and manifest["resumed_at"] == [32]
    # each process's checkout, so that a reproduction can check the same code out
    from agents.provenance import git_state

    assert manifest["code"] == [{"from_timesteps": 0, "git": git_state()}, {"from_timesteps": 32, "git": git_state()}]
    assert [h["timesteps"] for h in manifest["eval"]["history"]] == [32, 64]
    assert not train.state_dir(out).exists()  # finished: the manifest holds the history
    # a state of other settings is refused, naming it
    train.state_dir(out).mkdir()
    progress["settings"]["seed"] = 4
    (train.state_dir(out) / "progress.json").write_text(json.dumps(progress))
    assert train.main([*argv, "--resume"]) == 2


def test_a_model_commands_the_same_physical_input_where_the_env_allows_more() -> None:
    """highway-env's ego brakes at up to 8 m/s^2, ours at 6: a model trained on ours drives
    there with its normalized action mapped to the same physical input (closed form)."""
    from agents.rl import action_bounds, action_map
    from gridmpc_env.registration import make_env

    ours, stock = make_env("thesis_bicycle_lc"), make_env("highway-fast-v0:lanes_count=3")
    manifest = {"action_bounds": action_bounds(ours)}
    scale, offset = action_map(manifest, stock)
    np.testing.assert_allclose(scale * -1.0 + offset, [2 * (-6 + 8) / 11 - 1, -1.0])  # -6 m/s^2 in [-8, 3]
    rng = np.random.default_rng(0)
    for a in rng.uniform(-1, 1, (50, 2)):
        np.testing.assert_allclose(unwrap(stock).actions.to_physical(scale * a + offset),
                                   unwrap(ours).actions.to_physical(a), atol=1e-12)  # fmt: skip
    assert action_map(manifest, ours) is None  # the same bounds: nothing to map
    assert action_map({"action_bounds": action_bounds(stock)}, ours) is None  # ours cannot brake at 8


def test_a_bicycle_road_model_drives_highway_envs_traffic(tmp_path: Path) -> None:
    out = tmp_path / "ppo_bike.zip"
    argv = ["--algo", "ppo", "--scenario", "family:safety", "--ego-model", "bicycle", "--timesteps", "64",
            "--eval-freq", "64", "--eval-episodes", "1", *SMALL_PPO, "--out", str(out)]  # fmt: skip
    assert train.main(argv) == 0
    from gridmpc_env.registration import make_env

    env = make_env("highway-fast-v0:lanes_count=4")
    for name in (f"sb3:{out}",):
        agent = make_agent(name, env)
        obs, _ = env.reset(seed=0)
        action, _ = agent.predict(obs)
        assert agent._action_map is not None and np.all(np.abs(action) <= 1.0)
        env.step(action)
    with pytest.raises(ModelError, match="ego_model: model 'bicycle' vs env 'point_mass'"):
        make_agent(f"sb3:{out}", make_env("random_two_lane"))


def test_a_baseline_without_a_model_for_the_ev_names_the_ev_model(tmp_path: Path, monkeypatch, capsys) -> None:
    """Where no model of a baseline exists for the env's EV model (ours or highway-env's
    bicycle), the agent and the runner refuse it with an error that names that EV model
    and the EV models the baseline has."""
    import agents.rl
    from gridmpc_env.registration import make_env

    for ext in ("zip", "json", "onnx"):  # only the point-mass SAC
        committed = agents.rl.models_dir() / f"sac_point_mass.{ext}"
        (tmp_path / committed.name).write_bytes(committed.read_bytes())
    monkeypatch.setattr(agents.rl, "models_dir", lambda: tmp_path)
    assert make_agent("sac", make_env("random_two_lane")).manifest["interface"]["ego_model"] == "point_mass"
    for scenario, where in (("thesis_bicycle_lc", ""), ("highway-v0:lanes_count=3", " (highway-env's stock")):
        with pytest.raises(ModelError, match=rf"no committed sac model for the bicycle EV model{re.escape(where)}"
                                             r".*\(sac has models for: point_mass\)"):  # fmt: skip
            make_agent("sac", make_env(scenario))
    argv = ["--scenarios", "thesis_bicycle_lc", "--agents", "sac", "--episodes", "1", "--out", str(tmp_path / "r")]
    assert benchmark.main(argv) == 2
    err = capsys.readouterr().err
    assert "agent 'sac' on scenario 'thesis_bicycle_lc': no committed sac model for the bicycle EV model" in err
    assert not (tmp_path / "r").exists()


def test_hyperparameters_from_a_manifest_retrain_a_model_as_it_was(tiny_model: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "again.zip"
    argv = ["--algo", "ppo", "--scenario", "random_two_lane", "--timesteps", "64", "--eval-freq", "64",
            "--eval-episodes", "1", "--out", str(out),
            "--hyperparameters-from", str(tiny_model.with_suffix(".json"))]  # fmt: skip
    assert train.main(argv) == 0
    first, again = (json.loads(p.with_suffix(".json").read_text()) for p in (tiny_model, out))
    assert again["hyperparameters"] == first["hyperparameters"] and again["hyperparameters"]["n_steps"] == 32
    assert train.main([*argv[:-1], str(tmp_path / "nowhere.json")]) == 2
    assert "cannot read it" in capsys.readouterr().err
    assert train.main([*argv[:1], "sac", *argv[2:]]) == 2
    assert "not a manifest of a sac model (algo 'ppo')" in capsys.readouterr().err


def test_without_the_rl_extra_training_and_sb3_agents_say_what_to_install(
    tiny_model: Path, monkeypatch, capsys
) -> None:
    import importlib.util
    import sys

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "torch" else find_spec(name, *a))
    assert train.main(["--algo", "ppo", "--timesteps", "64", "--out", "/tmp/never-written.zip"]) == 2
    err = capsys.readouterr().err
    assert "needs the rl extra (torch missing): pip install '.[rl]'" in err and len(err.strip().splitlines()) == 1
    monkeypatch.undo()
    monkeypatch.setitem(sys.modules, "torch", None)  # import torch now raises ImportError
    from gridmpc_env.registration import make_env

    with pytest.raises(ModelError, match=r"needs the rl extra .* torch is missing"):
        make_agent(f"sb3:{tiny_model}", make_env("random_two_lane"))


def test_a_tqc_policy_trains_exports_and_drives_like_its_torch_policy(tmp_path: Path) -> None:
    """sb3-contrib's TQC through the same trainer, manifest, ONNX export and agent API."""
    pytest.importorskip("sb3_contrib")
    from agents.onnx_policy import OnnxAgent
    from agents.rl import SB3Agent
    from gridmpc_env.registration import make_env

    out = tmp_path / "tqc_tiny.zip"
    argv = ["--algo", "tqc", "--scenario", "random_two_lane", "--timesteps", "32", "--eval-freq", "32",
            "--eval-episodes", "1", "--out", str(out), "--set", "n_envs=1", "--set", "learning_starts=8",
            "--set", "buffer_size=256", "--set", "batch_size=8",
            "--set", "policy_kwargs.net_arch=[16, 16]"]  # fmt: skip
    assert train.main(argv) == 0
    manifest = json.loads(out.with_suffix(".json").read_text())
    assert manifest["algo"] == "tqc" and manifest["onnx"]["squashed"] and "sb3-contrib" in manifest["versions"]
    env = make_env("random_two_lane")
    onnx, torch_agent = OnnxAgent(out, env), SB3Agent(out, env)
    obs, _ = env.reset(seed=0)
    for _ in range(20):
        a, _ = onnx.predict(obs)
        b, _ = torch_agent.predict(obs)
        np.testing.assert_allclose(a, b, atol=1e-5)
        obs, *_ = env.step(b)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_the_same_command_trains_the_same_model_bit_for_bit(tmp_path: Path, algo: str) -> None:
    """Training is reproducible: the manifest's command with its seed, run twice, gives the
    same policy weights and the same validation history (CPU, one thread), on the mixture."""
    import torch
    from stable_baselines3 import PPO, SAC

    small = SMALL_PPO if algo == "ppo" else ["--set", "n_envs=2", "--set", "learning_starts=32",
                                             "--set", "batch_size=16", "--set", "buffer_size=1000"]  # fmt: skip
    runs = []
    for name in ("first", "again"):
        out = tmp_path / f"{name}.zip"
        argv = ["--algo", algo, "--scenario", "mixture", "--timesteps", "128", "--seed", "3", "--eval-freq", "64",
                "--eval-episodes", "1", "--out", str(out), *small]  # fmt: skip
        assert train.main(argv) == 0
        model = (PPO if algo == "ppo" else SAC).load(out, device="cpu")
        manifest = json.loads(out.with_suffix(".json").read_text())
        history = [{k: v for k, v in entry.items() if k != "wall_s"} for entry in manifest["eval"]["history"]]
        runs.append((model.policy.state_dict(), history))
    (weights, history), (weights_again, history_again) = runs
    assert history == history_again
    assert weights.keys() == weights_again.keys()
    assert all(torch.equal(weights[k], weights_again[k]) for k in weights)


def test_the_committed_road_models_fit_every_scenario_of_every_suite_and_family() -> None:
    """Issue 16's acceptance, through the runner's own up-front check: each committed
    ``road``-observation baseline loads for every scenario of every suite and for every
    family (per EV model it draws, at its fewest and most lanes), and the mixture PPO also
    for highway-env's stock traffic; there ``ppo`` finds its per-lane models and ``sac``,
    which has none, the mixture-trained bicycle model."""
    from agents.rl import models_dir, observation_kind, read_manifest
    from gridmpc_env.families import FAMILY_PREFIX, expand_families
    from gridmpc_env.stock import is_stock

    root = Path(__file__).parents[2] / "configs"
    scenarios = {s for path in (root / "benchmarks").glob("*.yaml")
                 for s in expand_families(list(benchmark.load_suite(str(path)).scenarios))}  # fmt: skip
    scenarios |= {f"{FAMILY_PREFIX}{path.stem}" for path in (root / "families").glob("*.yaml")}
    ours, stock = sorted(s for s in scenarios if not is_stock(s)), sorted(filter(is_stock, scenarios))
    road = [algo for algo in ("ppo", "sac")
            if all(observation_kind(read_manifest(models_dir() / f"{algo}_{ev}.zip")) == "road"
                   for ev in ("point_mass", "bicycle"))]  # fmt: skip
    assert road == ["ppo", "sac"] and len(ours) > 20 and len(stock) == 4
    benchmark._check_models(ours, road)
    benchmark._check_models(stock, ["ppo", "sac", "sb3:models/ppo_bicycle.zip", "sb3:models/sac_bicycle.zip"])
    from agents.rl import baseline_path
    from gridmpc_env.registration import make_env

    env = make_env(stock[0])
    assert baseline_path("ppo", env).name.startswith("ppo_stock_")
    assert baseline_path("sac", env).name == "sac_bicycle.zip"


def test_every_suite_runs_its_own_agents_on_its_own_scenarios() -> None:
    """What a newcomer runs first, ``gridmpc-bench --suite NAME``: no suite lists an agent
    whose model the runner would refuse on one of the suite's scenarios."""
    from gridmpc_env.families import expand_families

    for path in sorted((Path(__file__).parents[2] / "configs" / "benchmarks").glob("*.yaml")):
        suite = benchmark.load_suite(str(path))
        benchmark._check_models(expand_families(list(suite.scenarios)), list(suite.agents))
