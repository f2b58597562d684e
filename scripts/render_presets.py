"""Render one frame of each thesis preset to docs/img/ (the README's pictures).

Usage: ``python scripts/render_presets.py [--out docs/img] [--time 3.0]``
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import gridmpc_env  # noqa: F401
from gridmpc_env.demo import LaneKeepingDriver

PRESETS = ("thesis_linear_lk", "thesis_bicycle_lc", "thesis_curved_two_tv")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/img")
    parser.add_argument("--time", type=float, default=3.0, help="time of the frame [s]")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for name in PRESETS:
        env = gym.make("gridmpc-highway-v0", scenario=name, render_mode="rgb_array")
        driver = LaneKeepingDriver(env)
        obs, info = env.reset(seed=0)
        while info["time"] < args.time - 1e-9:
            obs, _, _, _, info = env.step(driver(obs))
        plt.imsave(out / f"{name}.png", env.render())
        env.close()
        print(out / f"{name}.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
