"""Retrain a committed model from its manifest and compare the validation history.

Each manifest records the ``gridmpc-train`` command (algorithm, scenario, EV model,
budget, seed, hyperparameters). This script runs that command again, up to
``--timesteps`` (default: the manifest's first evaluation), into a scratch folder, and
compares every evaluation both runs made up to there: mean return, collision and
road-departure rates, mean speed. Training on CPU with one thread is deterministic, so
they agree exactly; a budget shorter than the original's reproduces its prefix exactly
too, since no hyperparameter follows a schedule over the budget.

Usage: ``python scripts/reproduce_training.py models/runs/ppo_point_mass_seed0.json
[more manifests] [--timesteps 100000] [--markdown FILE.md]``; exit 1 if any differs.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from agents import train
from agents.atomic import write_text_atomic

ROOT = Path(__file__).resolve().parents[1]
COMPARED = ("mean_return", "collision_rate", "offroad_rate", "mean_speed")
"""The evaluation figures compared (``wall_s`` is the machine's)."""


def retrain_argv(command: str, timesteps: int, out: Path) -> list[str]:
    """The manifest's ``gridmpc-train`` arguments with the budget and output replaced."""
    argv = shlex.split(command)
    if not argv or argv[0] != "gridmpc-train":
        raise ValueError(f"not a gridmpc-train command: {command!r}")
    argv = argv[1:]
    for flag, value in (("--timesteps", str(timesteps)), ("--out", str(out))):
        if flag in argv:
            argv[argv.index(flag) + 1] = value
        else:
            argv += [flag, value]
    return [a for a in argv if a != "--resume"]


def compare(committed: Sequence[dict], again: Sequence[dict], timesteps: int) -> list[dict]:
    """Per evaluation of the committed run up to ``timesteps``: both figures and whether
    they agree exactly."""
    redone = {entry["timesteps"]: entry for entry in again}
    rows = []
    for entry in committed:
        if entry["timesteps"] > timesteps:
            break
        other = redone.get(entry["timesteps"])
        same = other is not None and all(entry[k] == other[k] for k in COMPARED)
        rows.append({"timesteps": entry["timesteps"], "committed": entry, "again": other, "same": same})
    return rows


def markdown(results: dict[str, list[dict]]) -> str:
    lines = ["# Training reproduced from the manifests", "",
             "Each model's `gridmpc-train` command (from its manifest) run again up to the budget shown "
             "(`python scripts/reproduce_training.py`): every validation both runs made, committed -> again.", "",
             "| model | steps | mean return | collisions | off road | mean speed [m/s] | same |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for name, rows in results.items():
        for row in rows:
            a, b = row["committed"], row["again"] or {}

            def pair(key: str, fmt: str) -> str:
                return f"{format(a[key], fmt)} -> {format(b[key], fmt) if key in b else '-'}"  # noqa: B023

            lines.append(f"| {name} | {row['timesteps']} | {pair('mean_return', '.4f')} | "
                         f"{pair('collision_rate', '.0%')} | {pair('offroad_rate', '.0%')} | "
                         f"{pair('mean_speed', '.3f')} | {'yes' if row['same'] else '**no**'} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("manifests", type=Path, nargs="+")
    parser.add_argument("--timesteps", type=int, default=0, help="budget of the rerun (default: first evaluation)")
    parser.add_argument("--markdown", type=Path)
    args = parser.parse_args(argv)
    manifests = [path.resolve() for path in args.manifests]
    os.chdir(ROOT)  # the commands name their paths from the project root
    results: dict[str, list[dict]] = {}
    with tempfile.TemporaryDirectory() as scratch:
        for path in manifests:
            manifest = json.loads(path.read_text())
            history = manifest["eval"]["history"]
            timesteps = args.timesteps or history[0]["timesteps"]
            out = Path(scratch) / path.with_suffix(".zip").name
            if train.main(retrain_argv(manifest["command"], timesteps, out)) != 0:
                print(f"error: retraining {path} failed", file=sys.stderr)
                return 2
            again = json.loads(out.with_suffix(".json").read_text())["eval"]["history"]
            results[path.stem] = compare(history, again, timesteps)
    text = markdown(results)
    if args.markdown:
        write_text_atomic(args.markdown, text)
    print(text)
    return 0 if all(row["same"] for rows in results.values() for row in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
