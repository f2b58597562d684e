"""``gridmpc-train``: train a PPO, SAC or TQC baseline on a scenario through an RL observation
(``--observation road``, the default, or ``slots``, the committed baselines').

Vectorized training envs, a periodic deterministic evaluation on fixed held-out seeds
(return, collision and off-road rate, mean speed) that keeps the best checkpoint, a
learning-curve PNG and a JSON manifest (command, seed, budget, hyperparameters,
versions, env interface digest, evaluation history). Outputs, all written atomically:
``PATH.zip`` (the best checkpoint), ``PATH.json``, ``PATH.png`` and ``PATH.onnx`` (the
policy exported for onnxruntime, :mod:`agents.onnx_policy`).

Run: ``gridmpc-train --algo ppo --scenario random_two_lane --timesteps 1000000 --seed 0
--out models/ppo_point_mass.zip``.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import shlex
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np

import gridmpc_env
from agents.atomic import atomic_path, write_text_atomic
from agents.bench_plots import save_figure
from agents.provenance import git_state
from agents.rl import (
    ALGORITHMS,
    OFF_POLICY,
    RL_EXTRA_HINT,
    action_bounds,
    algorithm_class,
    interface,
    interface_digest,
    manifest_path,
    versions,
)
from agents.settings import parse_overrides
from gridmpc_env.families import is_family
from gridmpc_env.mixture import (
    EGO_MODELS,
    MIXTURE_ALIAS,
    TRAINING_ENV,
    TRAINING_MIXTURE,
    TRAINING_SEEDS,
    FamilyMixture,
)
from gridmpc_env.stock import is_stock
from gridmpc_env.wrappers import OBSERVATIONS, rl_observation

EVAL_SEED = 100_000
"""Evaluation episodes use seeds EVAL_SEED + i: disjoint from the benchmark's (0, 1, ...)."""

HYPERPARAMETERS: dict[str, dict[str, Any]] = {
    # rl-zoo's tuned values for PyBullet locomotion (hyperparams/ppo.yml,
    # HalfCheetahBulletEnv-v0: gSDE, ReLU, separate 256 x 256 nets, 20 epochs, lambda 0.9),
    # changed: 8 envs instead of 16 (one core per training); no VecNormalize (our features
    # are normalized by construction, and the ONNX policy stays a plain forward pass). Its
    # learning rate beat SB3's 3e-4 on the validation seeds (docs/rl.md).
    "ppo": {
        "n_envs": 8, "n_steps": 512, "batch_size": 128, "n_epochs": 20, "learning_rate": 3e-5,
        "gamma": 0.99, "gae_lambda": 0.9, "clip_range": 0.4, "ent_coef": 0.0, "max_grad_norm": 0.5,
        "vf_coef": 0.5, "use_sde": True, "sde_sample_freq": 4,
        "policy_kwargs": {"log_std_init": -2.0, "ortho_init": False, "activation_fn": "relu",
                          "net_arch": {"pi": [256, 256], "vf": [256, 256]}},
    },
    # rl-zoo's tuned values for PyBullet (hyperparams/sac.yml, HalfCheetahBulletEnv-v0: gSDE,
    # 400 x 300, gamma 0.98, tau 0.02, 8 gradient steps every 8 steps), changed: 4 envs, so
    # 8 gradient steps per 32 transitions (rl-zoo: 8 per 8), which keeps a 300k-step budget
    # within an hour on one core.
    "sac": {
        "n_envs": 4, "buffer_size": 300_000, "batch_size": 256, "learning_rate": 7.3e-4, "gamma": 0.98,
        "tau": 0.02, "learning_starts": 10_000, "train_freq": 8, "gradient_steps": 8, "ent_coef": "auto",
        "use_sde": True, "policy_kwargs": {"log_std_init": -3.0, "net_arch": [400, 300]},
    },
    # rl-zoo's tuned values for PyBullet (hyperparams/tqc.yml, HalfCheetahBulletEnv-v0: SAC's, with
    # sb3-contrib's default 2 critics of 25 quantiles, 2 dropped per net), changed as SAC's.
    "tqc": {
        "n_envs": 4, "buffer_size": 300_000, "batch_size": 256, "learning_rate": 7.3e-4, "gamma": 0.98,
        "tau": 0.02, "learning_starts": 10_000, "train_freq": 8, "gradient_steps": 8, "ent_coef": "auto",
        "use_sde": True, "top_quantiles_to_drop_per_net": 2,
        "policy_kwargs": {"log_std_init": -3.0, "net_arch": [400, 300], "n_quantiles": 25, "n_critics": 2},
    },
}  # fmt: skip
ACTIVATIONS = ("relu", "tanh")
"""``policy_kwargs.activation_fn`` by name (the manifest is JSON)."""


class UserError(ValueError):
    """Bad input: one line, exit code 2, no traceback."""


def make_env(scenario: str, observation: str = "road", ego_model: str = "point_mass", shield: bool = False) -> gym.Env:
    """The scenario's env behind the RL observation ``observation`` (``wrappers.OBSERVATIONS``).
    A comma-separated list of families (``family:safety,family:cut_in,...``) is their
    mixture at ``ego_model`` (:class:`gridmpc_env.mixture.FamilyMixture`), which needs the
    ``road`` observation: its lanes change from episode to episode; ``mixture`` is
    :data:`gridmpc_env.mixture.TRAINING_MIXTURE`. ``shield``: the FMPC between the policy
    and the env (:class:`agents.shield.ShieldWrapper`), the shield in the training loop."""
    if scenario == MIXTURE_ALIAS:
        scenario = ",".join(TRAINING_MIXTURE)
    lean = TRAINING_ENV if observation == "road" else {}  # what the road observation does not read
    if is_family(scenario.split(",")[0]):
        if observation != "road":
            raise ValueError(f"a mixture of families needs --observation road (its roads vary), got '{observation}'")
        env: gym.Env = FamilyMixture(scenario.split(","), ego_model, config=lean)
    else:
        env = gridmpc_env.make_env(scenario, None if is_stock(scenario) else lean)
    if shield:
        from agents.shield import ShieldWrapper

        env = ShieldWrapper(env)
    return rl_observation(env, observation)


def evaluate(model: Any, env: gym.Env, episodes: int) -> dict[str, float]:
    """Deterministic episodes on seeds EVAL_SEED + i: mean return, collision / off-road rate, speed."""
    returns, crashes, offroads, speeds = [], 0, 0, []
    for i in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED + i)
        done, total, ep_speeds = False, 0.0, []
        info: dict[str, Any] = {}
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            ep_speeds.append(float(info["v_s"]))
            done = terminated or truncated
        returns.append(total)
        crashes += bool(info.get("crashed"))
        offroads += bool(info.get("offroad"))
        speeds.append(float(np.mean(ep_speeds)))
    return {
        "mean_return": float(np.mean(returns)),
        "collision_rate": crashes / episodes,
        "offroad_rate": offroads / episodes,
        "mean_speed": float(np.mean(speeds)),
    }


def save_model_atomic(model: Any, path: Path) -> None:
    with atomic_path(path) as tmp:
        model.save(tmp)


def plot_learning_curve(history: list[dict[str, float]], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [h["timesteps"] for h in history]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.2))
    ax1.plot(steps, [h["mean_return"] for h in history], marker="o")
    ax1.set(xlabel="timesteps", ylabel="mean eval return", title=title)
    ax2.plot(steps, [h["collision_rate"] for h in history], marker="o", label="collision")
    ax2.plot(steps, [h["offroad_rate"] for h in history], marker="s", label="off road")
    ax2.set(xlabel="timesteps", ylabel="rate over eval episodes", ylim=(-0.05, 1.05))
    ax2.legend()
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)


def hyperparameters(
    algo: str, overrides: dict[str, Any] | None = None, base: dict[str, Any] | None = None
) -> dict[str, Any]:
    """``base`` (default ``HYPERPARAMETERS[algo]``; ``--hyperparameters-from`` a manifest's)
    with ``overrides`` (``--set KEY=VALUE``; ``policy_kwargs.KEY`` reaches into the
    policy's); an unknown key is a UserError that names it."""
    params = json.loads(json.dumps(HYPERPARAMETERS[algo] if base is None else base))
    for key, value in (overrides or {}).items():
        head, _, sub = key.partition(".")
        if head not in params or (sub and not isinstance(params[head], dict)):
            known = ", ".join(sorted(params))
            raise UserError(f"--set {key}: not a hyperparameter of {algo} (known: {known}; policy_kwargs.KEY)")
        if sub:
            params[head][sub] = value
        else:
            params[head] = value
    activation = params.get("policy_kwargs", {}).get("activation_fn")
    if activation is not None and activation not in ACTIVATIONS:
        raise UserError(f"--set policy_kwargs.activation_fn: '{activation}' is not one of {', '.join(ACTIVATIONS)}")
    return params


def _sb3_kwargs(params: dict[str, Any]) -> dict[str, Any]:
    """The SB3 constructor's keyword arguments of a JSON hyperparameter set."""
    import torch

    kwargs = {k: v for k, v in params.items() if k != "n_envs"}
    policy = dict(kwargs.get("policy_kwargs", {}))
    if "activation_fn" in policy:
        policy["activation_fn"] = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh}[policy["activation_fn"]]
    kwargs["policy_kwargs"] = policy
    return kwargs


def state_dir(out: Path) -> Path:
    """Where an unfinished training keeps what ``--resume`` needs: ``NAME.state/``."""
    return out.with_suffix(".state")


class Saved(NamedTuple):
    """What an unfinished training left in its state folder."""

    model: Any
    history: list[dict[str, float]]
    best: dict[str, float]
    resumed: list[int]
    """The timesteps at which the training was resumed, this time included."""
    wall_s: float
    code: list[dict[str, Any]]
    """The checkout each process ran (:func:`code_record`), in order; empty for a state
    written before trainings recorded it."""


def code_record(timesteps: int) -> dict[str, Any]:
    """The checkout a training process runs from ``timesteps`` on: its commit and whether
    tracked files differ (None outside a git checkout), so that a reproduction can check
    the same code out."""
    return {"from_timesteps": timesteps, "git": git_state()}


def _restore(cls: Any, state: Path, vec_env: Any, settings: dict[str, Any]) -> Saved | None:
    """What an unfinished training left in ``state``; None if there is none; a UserError
    if it was trained with other settings."""
    if not (state / "progress.json").is_file():
        return None
    saved = json.loads((state / "progress.json").read_text())
    if saved["settings"] != settings:
        differ = [f"{k}: {saved['settings'].get(k)!r} vs {v!r}" for k, v in settings.items()
                  if saved["settings"].get(k) != v]  # fmt: skip
        raise UserError(f"--resume: {state} holds a training with other settings ({'; '.join(differ)})")
    model = cls.load(str(state / "last.zip"), env=vec_env, device="cpu")
    if settings["algo"] in OFF_POLICY:
        model.load_replay_buffer(str(state / "replay_buffer.pkl"))
    resumed = [*saved["resumed"], int(model.num_timesteps)]
    code = [*saved.get("code", []), code_record(int(model.num_timesteps))]
    return Saved(model, saved["history"], saved["best"], resumed, float(saved["wall_s"]), code)


def train(
    algo: str, scenario: str, timesteps: int, seed: int, out: Path, eval_freq: int = 50_000, eval_episodes: int = 10,
    threads: int = 1, progress: bool = False, command: str = "", observation: str = "road",
    ego_model: str = "point_mass", overrides: dict[str, Any] | None = None, resume: bool = False,
    base_hyperparameters: dict[str, Any] | None = None, shield: bool = False,
) -> dict[str, Any]:  # fmt: skip
    """Train, keep the best evaluated checkpoint at ``out`` and write its manifest and curve
    (``shield``: with the FMPC shield in the loop, in training and evaluation).

    At every evaluation the latest model (and an off-policy algorithm's replay buffer) and the history so far
    go to :func:`state_dir`; ``resume`` continues from there. A resumed training is not
    bit-identical to an uninterrupted one: the training envs restart their episodes."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(threads)
    params = hyperparameters(algo, overrides, base_hyperparameters)
    n_envs = params["n_envs"]
    kwargs: dict[str, Any] = {
        "scenario": scenario,
        "observation": observation,
        "ego_model": ego_model,
        "shield": shield,
    }
    # the training envs' first episodes too stay apart from every evaluation seed
    vec_env = make_vec_env(make_env, n_envs=n_envs, seed=TRAINING_SEEDS + 1000 * seed, env_kwargs=kwargs)
    eval_env = make_env(**kwargs)
    cls = algorithm_class(algo)
    settings = {"algo": algo, "scenario": scenario, "seed": seed, "observation": observation, "ego_model": ego_model,
                "hyperparameters": params, "shield": shield}  # fmt: skip
    state = state_dir(out)
    saved = _restore(cls, state, vec_env, settings) if resume else None
    if saved is None:
        if resume and progress:
            print(f"note: nothing to resume in {state}; training from the start", file=sys.stderr)
        model = cls("MlpPolicy", vec_env, seed=seed, device="cpu", verbose=0, **_sb3_kwargs(params))
        history: list[dict[str, float]] = []
        best: dict[str, float] = {}
        resumed: list[int] = []
        wall_before = 0.0
        code = [code_record(0)]
    else:
        model, history, best, resumed, wall_before, code = saved
    start = time.perf_counter() - wall_before

    def save_state(wall_s: float) -> None:
        state.mkdir(parents=True, exist_ok=True)
        save_model_atomic(model, state / "last.zip")
        if algo in OFF_POLICY:
            with atomic_path(state / "replay_buffer.pkl") as tmp:
                model.save_replay_buffer(tmp)
        progress_doc = {"settings": settings, "history": history, "best": best, "resumed": resumed, "wall_s": wall_s,
                        "code": code}  # fmt: skip
        write_text_atomic(state / "progress.json", json.dumps(progress_doc, indent=2) + "\n")

    def checkpoint() -> None:
        result = {"timesteps": int(model.num_timesteps), "wall_s": time.perf_counter() - start}
        result.update(evaluate(model, eval_env, eval_episodes))
        history.append(result)
        if not best or result["mean_return"] > best["mean_return"]:
            best.clear()
            best.update(result)
            save_model_atomic(model, out)
        save_state(result["wall_s"])
        if progress:
            print(
                f"{result['timesteps']:>9} steps  return {result['mean_return']:7.1f}  collisions "
                f"{result['collision_rate']:.0%}  off road {result['offroad_rate']:.0%}  "
                f"speed {result['mean_speed']:.1f} m/s  ({result['wall_s']:.0f} s)",
                file=sys.stderr,
            )

    class Periodic(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next_eval = (int(model.num_timesteps) // eval_freq + 1) * eval_freq

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_eval:
                self.next_eval += eval_freq
                checkpoint()
            return True

    if algo == "ppo" and timesteps < n_envs * params["n_steps"] and progress:
        print(f"note: PPO collects whole rollouts of {n_envs} x {params['n_steps']} steps; "
              f"--timesteps {timesteps} becomes {n_envs * params['n_steps']}", file=sys.stderr)  # fmt: skip
    remaining = timesteps - int(model.num_timesteps)
    if remaining > 0:
        model.learn(total_timesteps=remaining, callback=Periodic(), reset_num_timesteps=not resumed)
    if not history or history[-1]["timesteps"] != model.num_timesteps:
        checkpoint()
    manifest = {
        "algo": algo,
        "scenario": scenario,
        "seed": seed,
        "timesteps": int(model.num_timesteps),
        "requested_timesteps": timesteps,
        "train_wall_s": round(time.perf_counter() - start, 1),
        "threads": threads,
        "command": command,
        "hyperparameters": params,
        "resumed_at": resumed,
        "code": code,
        "best": best,
        "eval": {
            "episodes": eval_episodes,
            "seeds": f"{EVAL_SEED}..{EVAL_SEED + eval_episodes - 1}",
            "every_timesteps": eval_freq,
            "history": history,
        },
        "observation_kind": observation,
        "shield": shield,
        "interface": interface(eval_env, observation),
        "interface_digest": interface_digest(eval_env, observation),
        "action_bounds": action_bounds(eval_env),
        "observation_space": str(eval_env.observation_space),
        "action_space": str(eval_env.action_space),
        "versions": versions(),
    }
    write_text_atomic(manifest_path(out), json.dumps(manifest, indent=2) + "\n")
    plot_learning_curve(history, out.with_suffix(".png"), f"{algo.upper()} on {scenario}")
    from agents.onnx_policy import export

    export(out)  # the policy for runs without torch; it records itself in the manifest
    shutil.rmtree(state, ignore_errors=True)  # finished: the manifest holds the history
    return json.loads(manifest_path(out).read_text())


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description="Train a PPO, SAC or TQC baseline on a gridmpc scenario.")
    parser.add_argument("--algo", required=True, help=f"algorithm, one of {', '.join(ALGORITHMS)} (required)")
    parser.add_argument("--scenario", default="random_two_lane",
                        help="scenario preset name or YAML path, a comma-separated list of families (their "
                        f"mixture at --ego-model), or '{MIXTURE_ALIAS}' (the baselines' mixture: "
                        f"{', '.join(TRAINING_MIXTURE)}) (default: %(default)s)")  # fmt: skip
    parser.add_argument("--timesteps", type=int, required=True, help="training budget in env steps (required)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the training envs and the policy; evaluation "
                        "uses fixed held-out seeds (default: %(default)s)")  # fmt: skip
    parser.add_argument("--out", required=True,
                        help="model path, ending in .zip; the manifest goes beside it (required)")  # fmt: skip
    parser.add_argument("--eval-freq", type=int, default=50_000,
                        help="evaluate every this many env steps (default: %(default)s)")  # fmt: skip
    parser.add_argument("--eval-episodes", type=int, default=10,
                        help="episodes per evaluation (default: %(default)s)")  # fmt: skip
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default: %(default)s)")
    parser.add_argument("--ego-model", default="point_mass", choices=EGO_MODELS,
                        help="EV model of a mixture of families (default: %(default)s)")  # fmt: skip
    parser.add_argument("--observation", default="road", choices=sorted(OBSERVATIONS),
                        help="RL observation: road (the same on any road: lane-relative, the nearest TVs) or "
                        "slots (the committed baselines': per observation slot, road-absolute d) "
                        "(default: %(default)s)")  # fmt: skip
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                        help="override a hyperparameter of the algorithm's defaults (agents/train.py "
                        "HYPERPARAMETERS; policy_kwargs.KEY for the policy's); VALUE is read as YAML; "
                        "repeatable (default: none)")  # fmt: skip
    parser.add_argument("--hyperparameters-from", type=Path, metavar="MANIFEST",
                        help="start from the hyperparameters a model's manifest records (NAME.json; "
                        "retrains that model as it was), --set applies on top (default: agents/train.py "
                        "HYPERPARAMETERS)")  # fmt: skip
    parser.add_argument("--shield", action="store_true",
                        help="train with the FMPC shield in the loop (agents.shield.ShieldWrapper): an action is "
                        "applied only where the FMPC certifies a failsafe, else the failsafe; run the model as "
                        "shield:sb3:<zip> (default: no shield)")  # fmt: skip
    parser.add_argument("--resume", action="store_true",
                        help="continue the unfinished training at --out from its last evaluation "
                        "(NAME.state/, written at every evaluation) (default: start afresh)")  # fmt: skip
    return parser.parse_args(argv)


def _validate(args: argparse.Namespace) -> Path:
    if args.algo not in ALGORITHMS:
        raise UserError(f"unknown --algo '{args.algo}' (available: {', '.join(ALGORITHMS)})")
    for name in ("timesteps", "eval_freq", "eval_episodes", "threads"):
        if getattr(args, name) <= 0:
            raise UserError(f"--{name.replace('_', '-')} must be > 0, got {getattr(args, name)}")
    if args.scenario == MIXTURE_ALIAS or is_family(args.scenario.split(",")[0]):
        make_env(args.scenario, args.observation, args.ego_model).close()  # a ConfigError names the problem
    else:
        gridmpc_env.check_scenario(args.scenario)  # a ConfigError names the problem
    args.base_hyperparameters = None
    if args.hyperparameters_from is not None:
        try:
            recorded = json.loads(Path(args.hyperparameters_from).read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise UserError(f"--hyperparameters-from {args.hyperparameters_from}: cannot read it ({err})") from None
        if recorded.get("algo") != args.algo or "hyperparameters" not in recorded:
            raise UserError(f"--hyperparameters-from {args.hyperparameters_from}: not a manifest of a "
                            f"{args.algo} model (algo {recorded.get('algo')!r})")  # fmt: skip
        args.base_hyperparameters = recorded["hyperparameters"]
    args.overrides = parse_overrides(args.overrides)
    hyperparameters(args.algo, args.overrides, args.base_hyperparameters)  # names a bad key
    out = Path(args.out)
    if out.suffix != ".zip":
        raise UserError(f"--out must end in .zip, got '{out}'")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        probe = out.parent / f".{out.stem}.write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise UserError(f"cannot write to '{out.parent}': {err.strerror}") from None
    return out


def main(argv: Sequence[str] | None = None) -> int:
    args = _parse(argv)
    needed = ("torch", "stable_baselines3", "sb3_contrib") if args.algo == "tqc" else ("torch", "stable_baselines3")
    missing = [name for name in needed if importlib.util.find_spec(name) is None]
    if missing:
        print(f"error: gridmpc-train needs the rl extra ({', '.join(missing)} missing): {RL_EXTRA_HINT}",
              file=sys.stderr)  # fmt: skip
        return 2
    try:
        out = _validate(args)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    command = "gridmpc-train " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    try:
        manifest = train(
            args.algo, args.scenario, args.timesteps, args.seed, out, args.eval_freq, args.eval_episodes, args.threads,
            progress=True, command=command, observation=args.observation, ego_model=args.ego_model,
            overrides=args.overrides, resume=args.resume,
            base_hyperparameters=args.base_hyperparameters, shield=args.shield,
        )  # fmt: skip
    except UserError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    best = manifest["best"]
    print(
        f"{out}: best at {best['timesteps']} steps, return {best['mean_return']:.1f}, "
        f"collisions {best['collision_rate']:.0%}, speed {best['mean_speed']:.1f} m/s "
        f"({manifest['train_wall_s']:.0f} s); manifest {manifest_path(out)}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
