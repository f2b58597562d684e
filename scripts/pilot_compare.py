"""A training pilot against the baselines' seeds at equal steps (issue 16: TQC joins the
baselines only if it beats both PPO and SAC).

Each run is a model path (``.zip``); its validation history comes from its manifest, or,
for a training still going or stopped early, from its ``.state/progress.json``. Per
evaluation step the pilot reached: its validation return and collision rate beside each
group's mean and min-max over its seeds at that step, and the best so far of each.

Run: ``python scripts/pilot_compare.py models/runs/tqc_point_mass_seed0.zip
--against sac=models/runs/sac_point_mass_seed{0,1,2}.zip ppo=models/runs/ppo_point_mass_seed{0,1,2}.zip
--markdown docs/results/tqc_pilot.md --plot docs/results/tqc_pilot.png``
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agents.atomic import write_text_atomic  # noqa: E402
from agents.bench_plots import save_figure  # noqa: E402
from agents.rl import manifest_path  # noqa: E402
from agents.train import state_dir  # noqa: E402


def history(model: Path) -> tuple[list[dict[str, Any]], bool]:
    """The validation history of a run and whether it finished (a manifest and no state)."""
    progress = state_dir(model) / "progress.json"
    if progress.is_file():
        return json.loads(progress.read_text())["history"], False
    path = manifest_path(model)
    if not path.is_file():
        raise SystemExit(f"error: {model}: neither a manifest nor a training state (.state/progress.json)")
    return json.loads(path.read_text())["eval"]["history"], True


def at_step(runs: Sequence[list[dict[str, Any]]], step: int, key: str) -> list[float]:
    return [h[key] for run in runs for h in run if h["timesteps"] == step]


def best_until(run: list[dict[str, Any]], step: int) -> float:
    return max(h["mean_return"] for h in run if h["timesteps"] <= step)


def _spread(values: list[float], scale: float = 1.0, digits: int = 1) -> str:
    if not values:
        return "-"
    v = [scale * x for x in values]
    return f"{np.mean(v):.{digits}f} ({min(v):.{digits}f}-{max(v):.{digits}f})" if len(v) > 1 else f"{v[0]:.{digits}f}"


def compare(pilot: list[dict[str, Any]], groups: dict[str, list[list[dict[str, Any]]]]) -> list[dict[str, Any]]:
    rows = []
    for entry in pilot:
        step = entry["timesteps"]
        row: dict[str, Any] = {"timesteps": step, "pilot": entry, "pilot_best": best_until(pilot, step)}
        for name, runs in groups.items():
            row[name] = {
                "return": at_step(runs, step, "mean_return"),
                "collisions": at_step(runs, step, "collision_rate"),
                "best": [best_until(run, step) for run in runs if any(h["timesteps"] <= step for h in run)],
            }
        rows.append(row)
    return rows


def markdown(pilot_name: str, finished: bool, rows: list[dict[str, Any]], groups: Sequence[str]) -> str:
    last = rows[-1]["timesteps"]
    state = "finished" if finished else f"not finished (its training state is left), last evaluated at {last} steps"
    head = ["steps", f"{pilot_name} return", f"{pilot_name} collisions [%]"]
    for name in groups:
        head += [f"{name} return", f"{name} collisions [%]"]
    head += [f"{pilot_name} best so far", *(f"{name} best so far" for name in groups)]
    lines = [
        f"# Training pilot: {pilot_name} against {', '.join(groups)} at equal steps",
        "",
        f"`{pilot_name}`, {state}. Validation on the held-out seeds 100000.. (the same episodes for "
        "every run); the groups' figures are the mean over their seeds, min-max in brackets "
        "(`python scripts/pilot_compare.py`).",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for row in rows:
        p = row["pilot"]
        cells = [str(row["timesteps"]), f"{p['mean_return']:.1f}", f"{100 * p['collision_rate']:.0f}"]
        for name in groups:
            cells += [_spread(row[name]["return"]), _spread(row[name]["collisions"], 100.0, 0)]
        cells += [f"{row['pilot_best']:.1f}", *(_spread(row[name]["best"]) for name in groups)]
        lines.append("| " + " | ".join(cells) + " |")
    last = rows[-1]
    verdict = []
    for name in groups:
        best = last[name]["best"]
        if best:
            beaten = sum(last["pilot_best"] > b for b in best)
            verdict.append(f"{name}: {beaten} of {len(best)} seeds")
    lines += ["", f"At {last['timesteps']} steps the pilot's best return ({last['pilot_best']:.1f}) is above the "
              f"best so far of {'; '.join(verdict)}.", ""]  # fmt: skip
    return "\n".join(lines)


History = list[dict[str, Any]]


def plot(pilot_name: str, pilot: History, groups: dict[str, list[History]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from agents.plot_style import agent_color

    fig, axes = plt.subplots(1, 2, figsize=(10.4, 3.6))
    for row, key, scale in ((0, "mean_return", 1.0), (1, "collision_rate", 100.0)):
        ax = axes[row]
        for name, runs in groups.items():
            steps = sorted({h["timesteps"] for run in runs for h in run})
            steps = [s for s in steps if len(at_step(runs, s, key)) == len(runs)]
            values = np.array([at_step(runs, s, key) for s in steps]) * scale
            ax.plot(steps, values.mean(axis=1), color=agent_color(name), label=f"{name.upper()} ({len(runs)} seeds)")
            ax.fill_between(steps, values.min(axis=1), values.max(axis=1), color=agent_color(name), alpha=0.2)
        ax.plot([h["timesteps"] for h in pilot], [scale * h[key] for h in pilot], color="black", marker="o",
                markersize=3, label=f"{pilot_name} (1 seed)")  # fmt: skip
        ax.set(xlabel="training steps", ylabel="validation return" if row == 0 else "validation collisions [%]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("pilot", type=Path, help="the pilot's model path (.zip)")
    parser.add_argument("--against", nargs="+", required=True, metavar="NAME=MODEL.zip",
                        help="the baselines' runs, NAME=path each; one NAME's runs are a group's seeds")  # fmt: skip
    parser.add_argument("--markdown", type=Path, help="write the table here")
    parser.add_argument("--plot", type=Path, help="write the curves here (.png)")
    args = parser.parse_args(argv)
    groups: dict[str, list[list[dict[str, Any]]]] = {}
    for item in args.against:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise SystemExit(f"error: --against expects NAME=MODEL.zip, got '{item}'")
        groups.setdefault(name, []).append(history(Path(path))[0])
    pilot, finished = history(args.pilot)
    if not pilot:
        raise SystemExit(f"error: {args.pilot}: no evaluation yet")
    name = args.pilot.stem
    text = markdown(name, finished, compare(pilot, groups), list(groups))
    print(text)
    if args.markdown:
        write_text_atomic(args.markdown, text)
    if args.plot:
        plot(name, pilot, groups, args.plot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
