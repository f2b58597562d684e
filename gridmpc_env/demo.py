"""Run one episode of a preset and save a PNG strip of rendered frames.

The EV is driven by :class:`LaneKeepingDriver`, a plain feedback controller that keeps
its lane and a time gap to the vehicle ahead: enough to show the env, not a planner.

Run: ``gridmpc-demo --scenario thesis_curved_two_tv --out results/demo``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np

import gridmpc_env
from gridmpc_env.env import unwrap
from gridmpc_env.observation import TV_COLUMN


class LaneKeepingDriver:
    """Keep the current lane centre and a 2 s time gap; track the reference speed otherwise."""

    TIME_GAP = 2.0
    """Desired time gap to the vehicle ahead [s]."""

    def __init__(self, env: gym.Env) -> None:
        base = unwrap(env)
        self.env = base
        self.lane = base.geometry.lane_index(base.config.ego.d)

    def physical_action(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        base = self.env
        s, d, v_s, v_d, _v, phi = obs["ego"].astype(float)
        target_speed = base.config.ego.reference_speed
        tvs = obs["tvs"]
        lane_of_tv = [base.geometry.lane_index(float(row[TV_COLUMN["d"]])) for row in tvs]
        for row, lane in zip(tvs, lane_of_tv, strict=False):
            gap = row[TV_COLUMN["s"]] - s - base.config.ego.length
            if row[TV_COLUMN["presence"]] > 0 and lane == self.lane and gap > -base.config.ego.length:
                target_speed = min(target_speed, row[TV_COLUMN["v_s"]] + (gap - self.TIME_GAP * v_s) / 4.0)
        accel = 0.8 * (target_speed - v_s)
        d_error = d - float(base.geometry.lane_centre(self.lane))
        if base.config.ego.model == "point_mass":
            return np.array([accel, -0.4 * d_error - 1.2 * v_d])
        kappa = float(base.geometry.curvature(s))
        length = base.config.ego.length
        steer = np.arctan(length * kappa) - 0.02 * d_error - 0.6 * phi  # curvature feedforward + feedback
        return np.array([accel, steer])

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return self.env.actions.to_normalized(self.physical_action(obs))


def frame_strip(frames: list[np.ndarray], times: list[float], path: Path, title: str) -> None:
    """Stack frames vertically with their times and save as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    height, width = frames[0].shape[:2]
    fig, axes = plt.subplots(len(frames), 1, figsize=(width / 100, len(frames) * height / 100 + 0.4))
    for ax, frame, t in zip(np.atleast_1d(axes), frames, times, strict=False):
        ax.imshow(frame)
        ax.set_axis_off()
        ax.text(4, 14, f"t = {t:4.1f} s", color="black", fontsize=9, backgroundcolor="white")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 1.0 - 0.35 / fig.get_figheight()))
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=100)
    plt.close(fig)
    tmp.replace(path)  # atomic: never a half-written PNG


def _render(env: gym.Env) -> np.ndarray:
    frame = env.render()
    if not isinstance(frame, np.ndarray):
        raise RuntimeError("the env must be made with render_mode='rgb_array'")
    return frame


def run_demo(scenario: str, out: Path, seed: int, frames: int) -> Path:
    env = gym.make("gridmpc-highway-v0", scenario=scenario, render_mode="rgb_array")
    driver = LaneKeepingDriver(env)
    obs, info = env.reset(seed=seed)
    duration = unwrap(env).config.duration
    shot_times = list(np.linspace(0.0, duration, max(frames, 2))[:-1])  # the last frame is taken at the end
    shots: list[np.ndarray] = []
    times: list[float] = []
    done = False
    while not done:
        if shot_times and info["time"] >= shot_times[0] - 1e-9:
            shots.append(_render(env))
            times.append(info["time"])
            shot_times.pop(0)
        obs, _, terminated, truncated, info = env.step(driver(obs))
        done = terminated or truncated
    shots.append(_render(env))
    times.append(info["time"])
    env.close()
    path = out / f"{scenario}_frames.png"
    status = "crashed" if info["crashed"] else "off road" if info["offroad"] else "ok"
    frame_strip(shots, times, path, f"{scenario} (lane-keeping demo driver, seed {seed}): {status}")
    print(f"{scenario}: {info['time']:.1f} s, {status}, frames in {path}")
    return path


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Run a demo episode of a scenario preset and save a frame strip.")
    parser.add_argument("--scenario", default="all", help="preset name or 'all' (default)")
    parser.add_argument("--out", default="results/demo", help="output folder (default results/demo)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frames", type=int, default=5, help="frames per strip, the last at the end (default 5)")
    args = parser.parse_args(argv)
    names = gridmpc_env.available_scenarios() if args.scenario == "all" else [args.scenario]
    if args.frames < 2:
        print("error: --frames must be >= 2", file=sys.stderr)
        return 2
    try:
        for name in names:
            run_demo(name, Path(args.out), args.seed, args.frames)
    except (ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
