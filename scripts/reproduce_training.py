"""Retrain a committed model from its manifest and compare the validation history.

Each manifest records the ``gridmpc-train`` command (algorithm, scenario, EV model,
budget, seed, hyperparameters). This script runs that command again, up to
``--timesteps`` (default: the manifest's first evaluation), into a scratch folder, and
compares every evaluation both runs made up to there: mean return, collision and
road-departure rates, mean speed. Training on CPU with one thread is deterministic, so
they agree exactly; a budget shorter than the original's reproduces its prefix exactly
too, since no hyperparameter follows a schedule over the budget.

Usage: ``python scripts/reproduce_training.py models/runs/ppo_point_mass_seed0.json
[more manifests] [--timesteps 100000] [--jobs 2] [--markdown FILE.md]``; exit 1 if any
differs, 2 if a retraining fails. Each retraining is its own ``gridmpc-train`` process
(one torch thread, as the original), so ``--jobs N`` (N at a time, one core each) gives the
same histories as one at a time.
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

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


def code_at(manifest: dict, timesteps: int) -> str:
    """The commit the training process that reached ``timesteps`` ran (``+`` if tracked
    files differed from it), from the manifest's ``code``; ``not recorded`` for a manifest
    written before trainings recorded it, ``no git`` outside a checkout."""
    runs = [entry for entry in manifest.get("code", []) if entry["from_timesteps"] < timesteps]
    if not runs:
        return "not recorded"
    git = runs[-1]["git"]
    return "no git" if git is None else git["commit"][:7] + ("+" if git["uncommitted_changes"] else "")


def compare(committed: dict, again: dict, timesteps: int) -> list[dict]:
    """Per evaluation of the committed manifest's run up to ``timesteps``: both figures,
    whether they agree exactly, and the code each ran."""
    redone = {entry["timesteps"]: entry for entry in again["eval"]["history"]}
    rows = []
    for entry in committed["eval"]["history"]:
        if entry["timesteps"] > timesteps:
            break
        other = redone.get(entry["timesteps"])
        same = other is not None and all(entry[k] == other[k] for k in COMPARED)
        code = f"{code_at(committed, entry['timesteps'])} -> {code_at(again, entry['timesteps'])}"
        rows.append({"timesteps": entry["timesteps"], "committed": entry, "again": other, "same": same, "code": code})
    return rows


def markdown(results: dict[str, list[dict]]) -> str:
    lines = ["# Training reproduced from the manifests", "",
             "Each model's `gridmpc-train` command (from its manifest) run again up to the budget shown "
             "(`python scripts/reproduce_training.py`): every validation both runs made, committed -> again, "
             "and the commit each training process ran (`+`: with uncommitted changes).", "",
             "| model | steps | mean return | collisions | off road | mean speed [m/s] | same | code |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for name, rows in results.items():
        for row in rows:
            a, b = row["committed"], row["again"] or {}

            def pair(key: str, fmt: str) -> str:
                return f"{format(a[key], fmt)} -> {format(b[key], fmt) if key in b else '-'}"  # noqa: B023

            lines.append(f"| {name} | {row['timesteps']} | {pair('mean_return', '.4f')} | "
                         f"{pair('collision_rate', '.0%')} | {pair('offroad_rate', '.0%')} | "
                         f"{pair('mean_speed', '.3f')} | {'yes' if row['same'] else '**no**'} | "
                         f"{row['code']} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def retrain(path: Path, timesteps: int, scratch: Path) -> list[dict] | None:
    """Rerun ``path``'s command up to ``timesteps`` (0: its first evaluation) into
    ``scratch`` (log beside it); the comparison with its history, None if the training failed."""
    manifest = json.loads(path.read_text())
    history = manifest["eval"]["history"]
    timesteps = timesteps or history[0]["timesteps"]
    out = scratch / path.with_suffix(".zip").name
    argv = [sys.executable, "-m", "agents.train", *retrain_argv(manifest["command"], timesteps, out)]
    with open(out.with_suffix(".log"), "w") as log:  # the commands name their paths from the project root
        if subprocess.call(argv, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT) != 0:
            print(out.with_suffix(".log").read_text()[-2000:], file=sys.stderr)
            return None
    return compare(manifest, json.loads(out.with_suffix(".json").read_text()), timesteps)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("manifests", type=Path, nargs="+")
    parser.add_argument("--timesteps", type=int, default=0, help="budget of the rerun (default: first evaluation)")
    parser.add_argument("--jobs", type=int, default=1, help="retrainings at a time, one process each (default: 1)")
    parser.add_argument("--markdown", type=Path)
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs must be at least 1, got {args.jobs}")
    manifests = [path.resolve() for path in args.manifests]
    stems = [path.stem for path in manifests]
    if len(set(stems)) != len(stems):
        parser.error(f"two manifests share a name (their reruns would overwrite each other): {stems}")
    with tempfile.TemporaryDirectory() as scratch, ThreadPoolExecutor(args.jobs) as pool:
        compared = list(pool.map(lambda path: retrain(path, args.timesteps, Path(scratch)), manifests))
    failed = [str(path) for path, rows in zip(manifests, compared, strict=True) if rows is None]
    if failed:
        print(f"error: retraining {', '.join(failed)} failed", file=sys.stderr)
        return 2
    results = {stem: rows for stem, rows in zip(stems, compared, strict=True) if rows is not None}
    text = markdown(results)
    if args.markdown:
        write_text_atomic(args.markdown, text)
    print(text)
    return 0 if all(row["same"] for rows in results.values() for row in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
