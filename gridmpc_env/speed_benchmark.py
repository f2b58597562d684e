"""Env throughput: steps/s of gridmpc-highway-v0 next to highway-env's highway-fast-v0, and
of RL training's mixture with and without its lean overrides (:data:`TRAINING_ENV`: no
occupancy channel, no body distances; the same episodes).

All envs are timed in the same run, without rendering, with random actions from a
seeded generator. Run: ``gridmpc-env-bench`` or ``python scripts/env_speed.py``.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import gridmpc_env  # noqa: F401  (registers the env)
from gridmpc_env.mixture import TRAINING_ENV, TRAINING_MIXTURE, FamilyMixture


def steps_per_second(env: gym.Env, steps: int, seed: int) -> float:
    """Mean env steps/s over ``steps`` steps with seeded random actions (resets included)."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    start = time.perf_counter()
    episode = 0
    for _ in range(steps):
        action = rng.uniform(-1.0, 1.0, size=env.action_space.shape).astype(np.float32)
        action[0] = abs(action[0])  # mostly hold speed so episodes are not all crashes
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            episode += 1
            env.reset(seed=seed + episode)
    return steps / (time.perf_counter() - start)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="steps per env (default 2000)")
    parser.add_argument("--tvs", type=int, default=4, help="TVs in random_two_lane (default 4)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rounds", type=int, default=2, help="turns of the mixture's full and lean runs (best kept)")
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    if args.steps <= 0 or args.tvs < 1 or args.rounds < 1:
        parser.error("--steps and --rounds must be > 0 and --tvs >= 1")
    ours = gym.make(
        "gridmpc-highway-v0",
        scenario="random_two_lane",
        config={"traffic": {"count": [args.tvs, args.tvs]}},
    )
    stock = gym.make("highway-fast-v0", config={"action": {"type": "ContinuousAction"}})
    results: dict[str, Any] = {
        f"gridmpc-highway-v0 (random_two_lane, {args.tvs} TVs)": steps_per_second(ours, args.steps, args.seed),
        "highway-fast-v0 (ContinuousAction)": steps_per_second(stock, max(args.steps // 10, 50), args.seed),
    }
    names = list(results)
    ratio = results[names[0]] / results[names[1]]
    # the training mixture, full and lean, taking turns so that machine load hits both alike
    mixture = {
        "full": FamilyMixture(list(TRAINING_MIXTURE)),
        "lean": FamilyMixture(list(TRAINING_MIXTURE), config=TRAINING_ENV),
    }
    rates: dict[str, list[float]] = {name: [] for name in mixture}
    for _ in range(args.rounds):
        for name, env in mixture.items():
            rates[name].append(steps_per_second(env, args.steps, args.seed))
    for name in mixture:
        results[f"training mixture (point mass), {name}"] = max(rates[name])
    lean_ratio = max(rates["lean"]) / max(rates["full"])
    for name, rate in results.items():
        print(f"{name:50s} {rate:9.1f} steps/s")
    print(f"{'ratio to highway-fast-v0':50s} {ratio:9.1f} x")
    print(f"{'training mixture: lean / full':50s} {lean_ratio:9.2f} x")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({**results, "ratio": ratio, "lean_ratio": lean_ratio}, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
