"""``gridmpc-train``: train a PPO or SAC baseline on a scenario through an RL observation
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
import json
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import gridmpc_env
from agents.atomic import atomic_path, write_text_atomic
from agents.bench_plots import save_figure
from agents.rl import ALGORITHMS, interface, interface_digest, manifest_path, versions
from gridmpc_env.families import is_family
from gridmpc_env.mixture import EGO_MODELS, FamilyMixture
from gridmpc_env.wrappers import OBSERVATIONS, rl_observation

EVAL_SEED = 100_000
"""Evaluation episodes use seeds EVAL_SEED + i: disjoint from the benchmark's (0, 1, ...)."""

HYPERPARAMETERS: dict[str, dict[str, Any]] = {
    # SB3's defaults where they work; a wider net and longer rollouts for 200-step episodes.
    "ppo": {
        "n_envs": 8, "n_steps": 256, "batch_size": 256, "n_epochs": 10, "learning_rate": 3e-4,
        "gamma": 0.99, "gae_lambda": 0.95, "clip_range": 0.2, "ent_coef": 0.0,
        "policy_kwargs": {"net_arch": [128, 128]},
    },
    # Four envs share one replay buffer; one gradient step per four env steps keeps a
    # 300k-step budget under 30 min on one core.
    "sac": {
        "n_envs": 4, "buffer_size": 300_000, "batch_size": 256, "learning_rate": 3e-4, "gamma": 0.99,
        "tau": 0.005, "learning_starts": 5_000, "train_freq": 1, "gradient_steps": 1,
        "policy_kwargs": {"net_arch": [256, 256]},
    },
}  # fmt: skip


class UserError(ValueError):
    """Bad input: one line, exit code 2, no traceback."""


def make_env(scenario: str, observation: str = "road", ego_model: str = "point_mass") -> gym.Env:
    """The scenario's env behind the RL observation ``observation`` (``wrappers.OBSERVATIONS``).
    A comma-separated list of families (``family:safety,family:cut_in,...``) is their
    mixture at ``ego_model`` (:class:`gridmpc_env.mixture.FamilyMixture`), which needs the
    ``road`` observation: its lanes change from episode to episode."""
    if is_family(scenario.split(",")[0]):
        if observation != "road":
            raise ValueError(f"a mixture of families needs --observation road (its roads vary), got '{observation}'")
        return rl_observation(FamilyMixture(scenario.split(","), ego_model), observation)
    return rl_observation(gridmpc_env.make_env(scenario), observation)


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


def train(
    algo: str, scenario: str, timesteps: int, seed: int, out: Path, eval_freq: int = 50_000, eval_episodes: int = 10,
    threads: int = 1, progress: bool = False, command: str = "", observation: str = "road",
    ego_model: str = "point_mass",
) -> dict[str, Any]:  # fmt: skip
    """Train, keep the best evaluated checkpoint at ``out`` and write its manifest and curve."""
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(threads)
    params = dict(HYPERPARAMETERS[algo])
    n_envs = params.pop("n_envs")
    kwargs = {"scenario": scenario, "observation": observation, "ego_model": ego_model}
    vec_env = make_vec_env(make_env, n_envs=n_envs, seed=seed, env_kwargs=kwargs)
    eval_env = make_env(**kwargs)
    cls = {"ppo": PPO, "sac": SAC}[algo]
    model = cls("MlpPolicy", vec_env, seed=seed, device="cpu", verbose=0, **params)
    history: list[dict[str, float]] = []
    best: dict[str, float] = {}
    start = time.perf_counter()

    def checkpoint() -> None:
        result = {"timesteps": int(model.num_timesteps), "wall_s": time.perf_counter() - start}
        result.update(evaluate(model, eval_env, eval_episodes))
        history.append(result)
        if not best or result["mean_return"] > best["mean_return"]:
            best.clear()
            best.update(result)
            save_model_atomic(model, out)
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
            self.next_eval = eval_freq

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_eval:
                self.next_eval += eval_freq
                checkpoint()
            return True

    if algo == "ppo" and timesteps < n_envs * params["n_steps"] and progress:
        print(f"note: PPO collects whole rollouts of {n_envs} x {params['n_steps']} steps; "
              f"--timesteps {timesteps} becomes {n_envs * params['n_steps']}", file=sys.stderr)  # fmt: skip
    model.learn(total_timesteps=timesteps, callback=Periodic())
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
        "hyperparameters": HYPERPARAMETERS[algo],
        "best": best,
        "eval": {
            "episodes": eval_episodes,
            "seeds": f"{EVAL_SEED}..{EVAL_SEED + eval_episodes - 1}",
            "every_timesteps": eval_freq,
            "history": history,
        },
        "observation_kind": observation,
        "interface": interface(eval_env, observation),
        "interface_digest": interface_digest(eval_env, observation),
        "observation_space": str(eval_env.observation_space),
        "action_space": str(eval_env.action_space),
        "versions": versions(),
    }
    write_text_atomic(manifest_path(out), json.dumps(manifest, indent=2) + "\n")
    plot_learning_curve(history, out.with_suffix(".png"), f"{algo.upper()} on {scenario}")
    from agents.onnx_policy import export

    export(out)  # the policy for runs without torch; it records itself in the manifest
    return json.loads(manifest_path(out).read_text())


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description="Train a PPO or SAC baseline on a gridmpc scenario.")
    parser.add_argument("--algo", required=True, help=f"algorithm, one of {', '.join(ALGORITHMS)} (required)")
    parser.add_argument("--scenario", default="random_two_lane",
                        help="scenario preset name or YAML path, or a comma-separated list of families (their "
                        "mixture at --ego-model) (default: %(default)s)")  # fmt: skip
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
    return parser.parse_args(argv)


def _validate(args: argparse.Namespace) -> Path:
    if args.algo not in ALGORITHMS:
        raise UserError(f"unknown --algo '{args.algo}' (available: {', '.join(ALGORITHMS)})")
    for name in ("timesteps", "eval_freq", "eval_episodes", "threads"):
        if getattr(args, name) <= 0:
            raise UserError(f"--{name.replace('_', '-')} must be > 0, got {getattr(args, name)}")
    if is_family(args.scenario.split(",")[0]):
        make_env(args.scenario, args.observation, args.ego_model).close()  # a ConfigError names the problem
    else:
        gridmpc_env.check_scenario(args.scenario)  # a ConfigError names the problem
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
    try:
        out = _validate(args)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    command = "gridmpc-train " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    manifest = train(
        args.algo, args.scenario, args.timesteps, args.seed, out, args.eval_freq, args.eval_episodes, args.threads,
        progress=True, command=command, observation=args.observation, ego_model=args.ego_model,
    )  # fmt: skip
    best = manifest["best"]
    print(
        f"{out}: best at {best['timesteps']} steps, return {best['mean_return']:.1f}, "
        f"collisions {best['collision_rate']:.0%}, speed {best['mean_speed']:.1f} m/s "
        f"({manifest['train_wall_s']:.0f} s); manifest {manifest_path(out)}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
