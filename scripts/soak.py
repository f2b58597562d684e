"""Soak test: one env and one SMPC + FMPC agent for many consecutive steps across resets.

The same env and agent objects are reset at every episode end (a leak in either shows
up as growth), RSS is sampled every ``--sample`` steps and every step's planner time is
kept. Reports the RSS slope over the second half (MB per 10k steps) and the ratio of
the median step time in the last quarter to the first; plots both against the step.

Usage: ``python scripts/soak.py [--steps 20000] [--scenario random_two_lane] --out results/soak``
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np

import gridmpc_env  # noqa: F401  (registers the env)
from agents import make_agent
from agents.atomic import write_text_atomic
from agents.bench_plots import save_figure


def rss_mb() -> float:
    """Current resident set size [MB] (Linux /proc; elsewhere the peak from getrusage)."""
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
        return pages * resource.getpagesize() / 2**20
    except OSError:
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return peak / (2**20 if sys.platform == "darwin" else 2**10)


def soak(scenario: str, steps: int, sample: int) -> dict:
    env = gym.make("gridmpc-highway-v0", scenario=scenario)
    agent = make_agent("smpc_fmpc", env)
    seed, episodes, collisions = 0, 1, 0
    obs, _ = env.reset(seed=seed)
    agent.reset(seed=seed)
    step_ms = np.zeros(steps)
    rss: list[tuple[int, float]] = [(0, rss_mb())]
    for k in range(steps):
        start = time.perf_counter()
        action, _ = agent.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        step_ms[k] = (time.perf_counter() - start) * 1e3
        if terminated or truncated:
            collisions += bool(info["crashed"])
            seed += 1
            episodes += 1
            obs, _ = env.reset(seed=seed)
            agent.reset(seed=seed)
        if (k + 1) % sample == 0:
            rss.append((k + 1, rss_mb()))
    at, mb = np.array(rss).T
    half = at >= steps / 2
    slope = float(np.polyfit(at[half], mb[half], 1)[0] * 10_000) if half.sum() > 1 else float("nan")
    quarter = steps // 4
    return {
        "scenario": scenario, "steps": steps, "episodes": episodes, "collisions": collisions,
        "rss_start_mb": float(mb[0]), "rss_end_mb": float(mb[-1]), "rss_max_mb": float(mb.max()),
        "rss_slope_mb_per_10k_steps_second_half": slope,
        "step_ms_median": float(np.median(step_ms)), "step_ms_p95": float(np.percentile(step_ms, 95)),
        "step_ms_max": float(step_ms.max()),
        "median_last_over_first_quarter": float(np.median(step_ms[-quarter:]) / np.median(step_ms[:quarter])),
        "rss_samples": [[int(a), float(b)] for a, b in rss], "step_ms": step_ms.round(3).tolist(),
    }  # fmt: skip


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    at, mb = np.array(result["rss_samples"]).T
    ms = np.array(result["step_ms"])
    window = 500
    rolling = np.array([np.median(ms[i : i + window]) for i in range(0, len(ms) - window + 1, window)])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.4))
    ax1.plot(at, mb)
    ax1.set(xlabel="step", ylabel="RSS [MB]", title=f"memory ({result['episodes']} episodes)")
    ax2.plot(np.arange(len(ms)), ms, ",", alpha=0.3, label="step")
    ax2.plot(np.arange(len(rolling)) * window + window / 2, rolling, label=f"median of {window}")
    ax2.set(xlabel="step", ylabel="env + planner step [ms]", yscale="log", title="time per step")
    ax2.legend(fontsize=8)
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--sample", type=int, default=200, help="RSS every this many steps")
    parser.add_argument("--scenario", default="random_two_lane")
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    if args.steps < 4 or args.sample <= 0:
        parser.error("--steps must be >= 4 and --sample > 0")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    result = soak(args.scenario, args.steps, args.sample)
    write_text_atomic(out / "soak.json", json.dumps(result))
    plot(result, out / "soak.png")
    shown = {k: v for k, v in result.items() if k not in ("rss_samples", "step_ms")}
    print(json.dumps(shown, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
