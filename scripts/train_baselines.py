"""Train the RL baselines of ``configs/training/baselines.yaml`` (every algorithm, EV model
and seed), resume the unfinished ones, and report them.

- ``python scripts/train_baselines.py --jobs 2``: runs ``gridmpc-train`` per (algorithm, EV
  model, seed) into the config's ``out`` folder (``<algo>_<ev>_seed<k>.zip`` with its
  manifest, curve, ONNX policy and log), two at a time; a finished run is skipped, an
  unfinished one (killed: its ``.state/`` is left) resumed.
- ``--report``: ``training.md`` (per run: the best and the last validation, where the best
  was; per algorithm and EV model: the mean and spread over seeds) and ``learning_curves.png``
  (validation return and collision rate against steps, mean and min-max over seeds).
- ``--algos a,b``: only these algorithms of the config (``--select --algos sac`` leaves a
  pilot out).
- ``--select``: per algorithm and EV model, the seed with the best validation return becomes
  the committed baseline ``models/<algo>_<ev>.{zip,onnx,json,png}`` (what the agents
  ``ppo`` / ``sac`` run). Selection uses the validation seeds only, never the benchmark's.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from agents.atomic import write_text_atomic
from agents.bench_plots import save_figure
from agents.rl import manifest_path, models_dir
from agents.train import state_dir

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "training" / "baselines.yaml"
MODEL_FILES = (".zip", ".onnx", ".json", ".png")


@dataclass(frozen=True)
class Run:
    algo: str
    ego_model: str
    seed: int
    timesteps: int
    eval_freq: int
    eval_episodes: int
    scenario: str
    out: Path
    overrides: tuple[tuple[str, str], ...] = ()
    """Hyperparameter overrides (``gridmpc-train --set KEY=VALUE``), from the config's ``set``."""
    challenges: str = ""
    """The committed algorithm this one replaces only if it wins over the seeds (the config's
    ``challenges``; :func:`verdicts`)."""

    @property
    def name(self) -> str:
        return f"{self.algo}_{self.ego_model}_seed{self.seed}"

    @property
    def model(self) -> Path:
        return self.out / f"{self.name}.zip"

    def status(self) -> str:
        """``done`` (manifest at the full budget, no state left), ``partial`` (a state to resume) or ``new``."""
        if state_dir(self.model).is_dir():
            return "partial"
        path = manifest_path(self.model)
        if path.is_file() and json.loads(path.read_text()).get("timesteps", 0) >= self.timesteps:
            return "done"
        return "new"

    def argv(self) -> list[str]:
        return ["--algo", self.algo, "--scenario", self.scenario, "--ego-model", self.ego_model,
                "--timesteps", str(self.timesteps), "--seed", str(self.seed), "--eval-freq", str(self.eval_freq),
                "--eval-episodes", str(self.eval_episodes), "--out", str(_from_root(self.model)),
                *(x for key, value in self.overrides for x in ("--set", f"{key}={value}"))]  # fmt: skip


def _from_root(path: Path) -> Path:
    """``path`` relative to the project root where it lies inside it: the trainings run there,
    and the manifest's command then works on any checkout."""
    return path.relative_to(ROOT) if path.is_relative_to(ROOT) else path


ALGO_KEYS = {"timesteps", "eval_freq", "set", "seeds", "ego_models", "challenges"}
"""Keys of an algorithm's entry; ``seeds`` and ``ego_models`` override the config's (a
one-seed pilot, or an algorithm whose other EV model waits for a decision); ``challenges``
names the algorithm it must beat to replace (the rule of :func:`verdicts`)."""


def load_runs(config: Path) -> list[Run]:
    data = yaml.safe_load(config.read_text())
    out = ROOT / data["out"] if not Path(data["out"]).is_absolute() else Path(data["out"])
    for algo, spec in data["algos"].items():
        unknown = sorted(set(spec) - ALGO_KEYS)
        if unknown:
            raise SystemExit(f"error: {config}: algos.{algo}: unknown key(s) {unknown} (valid: {sorted(ALGO_KEYS)})")
        stray = sorted(set(spec.get("ego_models", [])) - set(data["ego_models"]))
        if stray:
            raise SystemExit(f"error: {config}: algos.{algo}.ego_models: {stray} not in {data['ego_models']}")
        rival = spec.get("challenges")
        if rival is not None and (rival == algo or rival not in data["algos"]):
            raise SystemExit(f"error: {config}: algos.{algo}.challenges: '{rival}' is not another of the config's "
                             f"algorithms ({', '.join(a for a in data['algos'] if a != algo)})")  # fmt: skip
    return [
        Run(algo, ego, int(seed), int(spec["timesteps"]), int(spec["eval_freq"]), int(data["eval_episodes"]),
            str(data["scenario"]), out, tuple((k, json.dumps(v)) for k, v in (spec.get("set") or {}).items()),
            str(spec.get("challenges") or ""))
        for algo, spec in data["algos"].items() for ego in spec.get("ego_models", data["ego_models"])
        for seed in spec.get("seeds", data["seeds"])
    ]  # fmt: skip


def train_one(run: Run) -> tuple[Run, int]:
    run.out.mkdir(parents=True, exist_ok=True)
    argv = run.argv() + (["--resume"] if run.status() == "partial" else [])
    with open(run.out / f"{run.name}.log", "a") as log:
        code = subprocess.call([sys.executable, "-m", "agents.train", *argv], stdout=log, stderr=log, cwd=ROOT)
    return run, code


def train_all(runs: list[Run], jobs: int) -> int:
    todo = [r for r in runs if r.status() != "done"]
    print(f"{len(runs) - len(todo)} of {len(runs)} runs done; training {len(todo)}, {jobs} at a time", flush=True)
    failed = 0
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        for run, code in pool.map(train_one, todo):
            failed += code != 0
            print(f"{run.name}: {'done' if code == 0 else f'failed (exit {code}), see {run.name}.log'}", flush=True)
    return 1 if failed else 0


def _manifests(runs: list[Run]) -> dict[Run, dict[str, Any]]:
    return {r: json.loads(manifest_path(r.model).read_text()) for r in runs if r.status() == "done"}


def _fmt(values: list[float], digits: int = 1, pct: bool = False) -> str:
    scale = 100.0 if pct else 1.0
    mean = scale * float(np.mean(values))
    if len(values) == 1:
        return f"{mean:.{digits}f}"
    lo, hi = scale * min(values), scale * max(values)
    return f"{mean:.{digits}f} ({lo:.{digits}f}-{hi:.{digits}f})"


def report(runs: list[Run]) -> str:
    done = _manifests(runs)
    lines = ["| run | steps | best at | best return | best collisions [%] | best speed [m/s] | last return | "
             "last collisions [%] | train time [min] |", "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for run, m in done.items():
        best, last = m["best"], m["eval"]["history"][-1]
        lines.append(f"| `{run.name}` | {m['timesteps']} | {best['timesteps']} | {best['mean_return']:.1f} | "
                     f"{100 * best['collision_rate']:.0f} | {best['mean_speed']:.1f} | {last['mean_return']:.1f} | "
                     f"{100 * last['collision_rate']:.0f} | {m['train_wall_s'] / 60:.0f} |")  # fmt: skip
    lines += ["", "Over seeds (mean, min-max in brackets): the best validation, and the mean of the last three "
              "against the three before (a plateau: their difference within the seeds' spread).", "",
              "| algorithm | EV | seeds | best return | best collisions [%] | last 3 return | 3 before |",
              "|---|---|---|---|---|---|---|"]  # fmt: skip
    for (algo, ego), pairs in _groups(done).items():
        group = [m for _, m in pairs]
        bests = [m["best"]["mean_return"] for m in group]
        crashes = [m["best"]["collision_rate"] for m in group]
        last3 = [float(np.mean([h["mean_return"] for h in m["eval"]["history"][-3:]])) for m in group]
        long_enough = all(len(m["eval"]["history"]) >= 6 for m in group)
        before = [float(np.mean([h["mean_return"] for h in m["eval"]["history"][-6:-3]])) for m in group
                  if long_enough]  # fmt: skip
        lines.append(f"| {algo} | {ego} | {len(group)} | {_fmt(bests)} | {_fmt(crashes, 0, pct=True)} | "
                     f"{_fmt(last3)} | {_fmt(before) if long_enough else '-'} |")  # fmt: skip
    missing = [r.name for r in runs if r not in done]
    if missing:
        lines += ["", f"Not finished: {', '.join(missing)}."]
    decided = verdicts(runs, done)
    if decided:
        lines += ["", "The challengers (an algorithm replaces the one it challenges, per EV model, only if the mean "
                  "over its seeds of the best validation return is higher and the mean collision rate at those "
                  "best checkpoints is not):", "", *(f"- {line}" for line in decided)]  # fmt: skip
    return "\n".join(lines) + "\n"


def verdicts(runs: list[Run], done: dict[Run, dict[str, Any]]) -> list[str]:
    """Per challenger and EV model, the rule's outcome, or what it waits for: every planned
    seed of both algorithms must have finished its budget (a best found early is not yet a best)."""
    out = []
    for algo, ego, rival in dict.fromkeys((r.algo, r.ego_model, r.challenges) for r in runs if r.challenges):
        sides = {name: [r for r in runs if r.algo == name and r.ego_model == ego] for name in (algo, rival)}
        head = f"{algo.upper()} against {rival.upper()} ({ego})"
        if not sides[rival]:
            out.append(f"{head}: no {rival} run of this EV model in the config to compare with.")
            continue
        waiting = [r.name for group in sides.values() for r in group if r not in done]
        if waiting:
            out.append(f"{head}: waits for {', '.join(waiting)} to finish.")
            continue
        ret = {n: float(np.mean([done[r]["best"]["mean_return"] for r in g])) for n, g in sides.items()}
        col = {n: float(np.mean([done[r]["best"]["collision_rate"] for r in g])) for n, g in sides.items()}
        figures = (f"best return {ret[algo]:.2f} against {ret[rival]:.2f}, collisions at the best "
                   f"{100 * col[algo]:.1f} % against {100 * col[rival]:.1f} % ({len(sides[algo])} and "
                   f"{len(sides[rival])} seeds)")  # fmt: skip
        # the rates are counts over the episodes: equal means may differ in the last bit
        reasons = (["its return is not higher"] if ret[algo] <= ret[rival] else []) + (
            ["its collision rate is higher"] if col[algo] > col[rival] + 1e-9 else [])  # fmt: skip
        verdict = f"does not replace it: {' and '.join(reasons)}" if reasons else f"replaces {rival.upper()}"
        out.append(f"{head}: {figures}: {verdict}.")
    return out


def _groups(done: dict[Run, dict[str, Any]]) -> dict[tuple[str, str], list[tuple[Run, dict[str, Any]]]]:
    """The finished runs and their manifests per (algorithm, EV model)."""
    groups: dict[tuple[str, str], list[tuple[Run, dict[str, Any]]]] = {}
    for run, m in done.items():
        groups.setdefault((run.algo, run.ego_model), []).append((run, m))
    return groups


def plot(runs: list[Run], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from agents.plot_style import agent_color

    groups = _groups(_manifests(runs))
    egos = sorted({ego for _, ego in groups})
    if not egos:
        return  # nothing finished yet
    fig, axes = plt.subplots(2, len(egos), figsize=(5.2 * len(egos), 6.4), squeeze=False)
    for col, ego in enumerate(egos):
        for (algo, g_ego), pairs in groups.items():
            if g_ego != ego:
                continue
            group = [m for _, m in pairs]
            steps = min((np.array([h["timesteps"] for h in m["eval"]["history"]]) for m in group), key=len)
            for row, key in enumerate(("mean_return", "collision_rate")):
                values = np.array([[h[key] for h in m["eval"]["history"][: len(steps)]] for m in group])
                scale = 100.0 if key == "collision_rate" else 1.0
                ax = axes[row, col]
                colour = agent_color(algo)
                seeds = f"{len(group)} seed" + ("s" if len(group) != 1 else "")
                ax.plot(steps, scale * values.mean(axis=0), color=colour, label=f"{algo.upper()} ({seeds})")
                ax.fill_between(steps, scale * values.min(axis=0), scale * values.max(axis=0), color=colour, alpha=0.2)
        axes[0, col].set(title=f"{ego.replace('_', ' ')} EV", ylabel="validation return (mean, min-max)")
        axes[1, col].set(xlabel="training steps", ylabel="validation collisions [%]")
        for ax in axes[:, col]:
            ax.grid(alpha=0.3)
        axes[0, col].legend()
    fig.tight_layout()
    save_figure(fig, path)


def select(runs: list[Run], models: Path) -> list[str]:
    """Copy, per algorithm and EV model, the seed with the best validation return to ``models``."""
    chosen = []
    for (algo, ego), group in _groups(_manifests(runs)).items():
        run, _ = max(group, key=lambda rm: rm[1]["best"]["mean_return"])
        for suffix in MODEL_FILES:
            target = models / f"{algo}_{ego}{suffix}"
            shutil.copyfile(run.model.with_suffix(suffix), target)
        manifest = json.loads(manifest_path(models / f"{algo}_{ego}.zip").read_text())
        manifest["onnx"]["file"] = f"{algo}_{ego}.onnx"
        manifest["selected_from"] = {"runs": [r.name for r, _ in group], "chosen": run.name,
                                     "by": "best validation return (seeds 100000..)"}  # fmt: skip
        write_text_atomic(manifest_path(models / f"{algo}_{ego}.zip"), json.dumps(manifest, indent=2) + "\n")
        chosen.append(f"{algo}_{ego}: {run.name}")
    return chosen


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", type=Path, default=CONFIG, help="training plan (default: %(default)s)")
    parser.add_argument("--jobs", type=int, default=2, help="trainings at a time, one core each (default: 2)")
    parser.add_argument("--report", action="store_true", help="write training.md and learning_curves.png only")
    parser.add_argument("--select", action="store_true", help="copy each group's best seed to --models only")
    parser.add_argument("--models", type=Path, default=models_dir(),
                        help="where --select puts the baselines (default: the package's models/)")  # fmt: skip
    parser.add_argument("--algos", help="comma-separated: only these of the config's algorithms (e.g. --select "
                        "--algos sac, leaving a pilot out)")  # fmt: skip
    args = parser.parse_args(argv)
    runs = load_runs(args.config)
    if args.algos:
        wanted, known = args.algos.split(","), sorted({r.algo for r in runs})
        unknown = [a for a in wanted if a not in known]
        if unknown:
            parser.error(f"--algos: {', '.join(unknown)} not in {args.config} (has {', '.join(known)})")
        runs = [r for r in runs if r.algo in wanted]
    if args.select:
        print("\n".join(select(runs, args.models)))
        return 0
    if not args.report:
        code = train_all(runs, args.jobs)
        if code:
            return code
    out = runs[0].out
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "training.md", report(runs))
    plot(runs, out / "learning_curves.png")
    print(f"wrote {out / 'training.md'} and {out / 'learning_curves.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
