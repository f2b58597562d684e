"""Benchmark runner: every agent through the same seeded episodes of every scenario.

Writes ``episodes.csv`` (one row per episode, rewritten atomically after each episode,
so an interrupted run keeps what it finished and ``--resume`` continues without
repeating it), ``summary.json`` and ``summary.md`` (mean and 95 % confidence interval
of every metric per scenario x agent). An episode that raises is recorded with status
``error`` and its message, never dropped.

Run: ``gridmpc-bench --scenarios thesis_linear_lk,random_two_lane --agents smpc,smpc_fmpc,idm
--episodes 5 --seed 0 --out results/bench [--workers 2] [--resume]``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import tempfile
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from agents import AGENT_NAMES
from agents.episode import run_episode
from agents.metrics import METRICS, episode_metrics
from gridmpc_env import available_scenarios, load_scenario
from gridmpc_env._validation import build
from gridmpc_env.scenarios import read_yaml, resolve_config

KEY = ("scenario", "agent", "episode")
COLUMNS = (*KEY, "seed", "status", "error", *METRICS)


@dataclass(frozen=True)
class Suite:
    """A benchmark suite (``configs/benchmarks/<name>.yaml``)."""

    scenarios: tuple[str, ...] = ()
    """Scenario names or YAML paths."""
    agents: tuple[str, ...] = ()
    """Agent names."""
    episodes: int = 5
    """Episodes per scenario and agent [-]."""
    seed: int = 0
    """Seed of the first episode [-]."""


def load_suite(name_or_path: str) -> Suite:
    """A suite by name (``configs/benchmarks``) or YAML path; unknown keys raise naming the key."""
    path = resolve_config("benchmarks", name_or_path, "suite")
    return build(Suite, read_yaml(path), path.stem)


@dataclass(frozen=True)
class Job:
    scenario: str
    agent: str
    episode: int
    seed: int
    """Episode seed: the same for every agent, so all drive the same traffic."""


class UserError(ValueError):
    """Bad input: reported in one line, exit code 2, no traceback."""


def plan_jobs(scenarios: Sequence[str], agents: Sequence[str], episodes: int, seed: int) -> list[Job]:
    return [Job(sc, ag, e, seed + e) for sc in scenarios for ag in agents for e in range(episodes)]


def run_job(job: Job) -> dict[str, Any]:
    """One episode's row; an exception becomes an ``error`` row."""
    row: dict[str, Any] = {"scenario": job.scenario, "agent": job.agent, "episode": job.episode, "seed": job.seed}
    try:
        log = run_episode(job.scenario, job.agent, job.seed)
        row.update(status="ok", error="", **episode_metrics(log))
    except Exception as err:  # a crashed episode is data, not a crash of the run
        row.update(status="error", error=f"{type(err).__name__}: {err}", **{m: math.nan for m in METRICS})
    return row


def write_atomic(path: Path, text: str) -> None:
    """Write via a temporary file in the same folder and rename: never half-written."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w", newline="") as f:
        f.write(text)
    os.replace(tmp, path)


def rows_to_csv(rows: Iterable[dict[str, Any]]) -> str:
    import io

    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS)
    writer.writeheader()
    for row in sorted(rows, key=lambda r: (r["scenario"], r["agent"], int(r["episode"]))):
        writer.writerow({k: row.get(k, "") for k in COLUMNS})
    return buffer.getvalue()


def read_rows(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        return [dict(row) for row in csv.DictReader(f)]


def summarize(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, dict[str, float]]]:
    """Per 'scenario/agent': count, errors, and mean / 95 % CI half-width of every metric."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault(f"{row['scenario']}/{row['agent']}", []).append(row)
    summary: dict[str, dict[str, Any]] = {}
    for name, group in sorted(groups.items()):
        ok = [r for r in group if r["status"] == "ok"]
        entry: dict[str, Any] = {"episodes": len(group), "errors": len(group) - len(ok)}
        for metric in METRICS:
            values = np.array([float(r[metric]) for r in ok], dtype=float)
            values = values[np.isfinite(values)]
            if values.size == 0:
                entry[metric] = {"mean": math.nan, "ci95": math.nan, "n": 0}
                continue
            half = math.nan
            if values.size > 1:
                half = float(stats.t.ppf(0.975, values.size - 1) * values.std(ddof=1) / math.sqrt(values.size))
            entry[metric] = {"mean": float(values.mean()), "ci95": half, "n": int(values.size)}
        summary[name] = entry
    return summary


def summary_markdown(summary: dict[str, dict[str, Any]]) -> str:
    shown = ("collision", "offroad", "mean_speed", "min_gap", "min_ttc", "rms_jerk", "failsafe_rate",
             "planner_ms_p50")  # fmt: skip
    lines = ["| scenario / agent | episodes | errors | " + " | ".join(shown) + " |",
             "|---|---|---|" + "---|" * len(shown)]  # fmt: skip
    for name, entry in summary.items():
        cells = []
        for metric in shown:
            m = entry[metric]
            cells.append("-" if not math.isfinite(m["mean"]) else
                         f"{m['mean']:.3g}" + (f" +- {m['ci95']:.2g}" if math.isfinite(m["ci95"]) else ""))  # fmt: skip
        lines.append(f"| {name} | {entry['episodes']} | {entry['errors']} | " + " | ".join(cells) + " |")
    return "Mean +- 95 % confidence half-width over episodes (t distribution).\n\n" + "\n".join(lines) + "\n"


def run(
    scenarios: Sequence[str], agents: Sequence[str], episodes: int, seed: int, out: Path, workers: int = 1,
    resume: bool = False, progress: bool = False,
) -> list[dict[str, Any]]:  # fmt: skip
    """Run (or resume) the benchmark and write its files; returns all rows."""
    csv_path = out / "episodes.csv"
    rows = read_rows(csv_path) if resume else []
    done = {(r["scenario"], r["agent"], int(r["episode"])) for r in rows}
    jobs = [j for j in plan_jobs(scenarios, agents, episodes, seed) if (j.scenario, j.agent, j.episode) not in done]
    results = _execute(jobs, workers)
    for k, row in enumerate(results, 1):
        rows.append(row)
        write_atomic(csv_path, rows_to_csv(rows))  # every finished episode is kept
        if progress:
            print(f"\r{k}/{len(jobs)} episodes", end="", file=sys.stderr, flush=True)
    if progress and jobs:
        print(file=sys.stderr)
    summary = summarize(rows)
    write_atomic(out / "summary.json", json.dumps(summary, indent=2, allow_nan=True))
    write_atomic(out / "summary.md", summary_markdown(summary))
    return rows


def _execute(jobs: Sequence[Job], workers: int) -> Iterable[dict[str, Any]]:
    if workers <= 1 or len(jobs) <= 1:
        return (run_job(job) for job in jobs)
    pool = ProcessPoolExecutor(max_workers=workers)
    return _drain(pool, pool.map(run_job, jobs))


def _drain(pool: ProcessPoolExecutor, results: Iterable[dict[str, Any]]) -> Iterable[dict[str, Any]]:
    with pool:
        yield from results


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description="Run agents through seeded episodes of scenarios.")
    parser.add_argument("--suite", help="a suite name in configs/benchmarks or a YAML path")
    parser.add_argument("--scenarios", help="comma-separated scenario names or YAML paths (overrides the suite)")
    parser.add_argument("--agents", help=f"comma-separated, from {', '.join(AGENT_NAMES)} (overrides the suite)")
    parser.add_argument("--episodes", type=int, help="episodes per scenario and agent (suite's, else 5)")
    parser.add_argument("--seed", type=int, help="seed of the first episode (suite's, else 0)")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--workers", type=int, default=1, help="parallel processes (default 1)")
    parser.add_argument("--resume", action="store_true", help="keep finished episodes of a previous run")
    return parser.parse_args(argv)


def _validate(args: argparse.Namespace) -> tuple[list[str], list[str], Path]:
    suite = load_suite(args.suite) if args.suite else Suite()
    split = lambda text: [x.strip() for x in text.split(",") if x.strip()]  # noqa: E731
    scenarios = split(args.scenarios) if args.scenarios else list(suite.scenarios)
    agents = split(args.agents) if args.agents else list(suite.agents)
    args.episodes = suite.episodes if args.episodes is None else args.episodes
    args.seed = suite.seed if args.seed is None else args.seed
    if not scenarios or not agents:
        raise UserError("give at least one scenario and one agent (--suite, or --scenarios and --agents)")
    if args.episodes <= 0:
        raise UserError(f"--episodes must be > 0, got {args.episodes}")
    if args.workers <= 0:
        raise UserError(f"--workers must be > 0, got {args.workers}")
    for agent in agents:
        if agent not in AGENT_NAMES:
            raise UserError(f"unknown agent '{agent}' (available: {', '.join(AGENT_NAMES)})")
    for scenario in scenarios:
        if scenario not in available_scenarios() and not Path(scenario).is_file():
            raise UserError(f"unknown scenario '{scenario}' (available: {', '.join(available_scenarios())})")
        load_scenario(scenario)  # validates a YAML path's content
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise UserError(f"cannot write to output folder '{out}': {err.strerror}") from None
    return scenarios, agents, out


def main(argv: Sequence[str] | None = None) -> int:
    args = _parse(argv)
    try:
        scenarios, agents, out = _validate(args)
    except (UserError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    rows = run(scenarios, agents, args.episodes, args.seed, out, args.workers, args.resume, sys.stderr.isatty())
    errors = sum(r["status"] != "ok" for r in rows)
    print(f"{len(rows)} episodes ({errors} errors) in {out}: episodes.csv, summary.json, summary.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
