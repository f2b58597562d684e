"""Benchmark runner: every agent through the same seeded episodes of every scenario.

Writes ``episodes.csv`` (one row per episode, rewritten atomically after each episode,
so an interrupted run keeps what it finished and ``--resume`` continues without
repeating it), ``run.json`` (what produced it: command, commit, versions, the learned
agents' model files and their SHA-256, :mod:`agents.provenance`), ``summary.json`` and
``summary.md`` (mean and 95 % confidence interval of every metric per scenario x
agent). An episode that raises is recorded with status ``error`` and its message, never
dropped.

Run: ``gridmpc-bench --scenarios thesis_linear_lk,random_two_lane --agents smpc,smpc_fmpc,idm
--episodes 5 --seed 0 --out results/bench [--workers 2] [--resume]``.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import itertools
import json
import logging
import math
import sys
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from agents import (
    AGENT_NAMES,
    BASELINES,
    PY_PREFIX,
    SB3_PREFIX,
    SHIELD_PREFIX,
    check_agent_name,
    provenance,
    python_source,
    replay,
    split_python,
    split_settings,
)
from agents.atomic import write_text_atomic
from agents.campaign_report import number
from agents.episode import run_episode
from agents.metrics import LABELS, METRICS, episode_metrics
from agents.progress import progress as make_progress
from agents.report import write_report
from gridmpc_env import load_scenario
from gridmpc_env._validation import build, check
from gridmpc_env.families import ScenarioFamily, expand_families, is_family, load_family, parse_family
from gridmpc_env.registration import check_scenario, make_env
from gridmpc_env.scenarios import read_yaml, resolve_config
from gridmpc_env.stock import is_stock, stock_variant

EXECUTORS = ("local", "ray")
JOURNAL = "episodes.journal.jsonl"
"""Finished episodes, one JSON line each, until the CSV holds them."""
CSV_EVERY = 200
"""Episodes between two rewrites of ``episodes.csv`` during a run."""
BINARY_METRICS = ("collision", "collision_at_fault", "offroad", "flagged")
"""Per-episode 0/1 outcomes: their interval is Wilson's score interval, not the t interval."""
DERIVED_METRICS = {"flagged": "monitor_violations"}
"""Per-episode 0/1 outcomes of a count: ``flagged``, an episode with a monitor violation."""
KEY = ("scenario", "agent", "episode")
VARIANT = ("lanes", "curvature", "ego_model", "tvs", "tv_behaviour", "tv_bounds")
"""What an episode drove (for a family, ``family:<name>``, its seed's draw): lanes, road
curvature [1/m], EV model, number of TVs, how they drove."""
COLUMNS = (*KEY, "seed", "status", "error", *VARIANT, *METRICS, *LABELS)


@dataclass(frozen=True)
class ScenarioEpisodes:
    """Another episode count for one scenario of a suite (random traffic needs more)."""

    scenario: str = ""
    episodes: int = 1


@dataclass(frozen=True)
class Suite:
    """A benchmark suite (``configs/benchmarks/<name>.yaml``)."""

    scenarios: tuple[str, ...] = ()
    """Scenario names or YAML paths."""
    agents: tuple[str, ...] = ()
    """Agent names (see ``agents.AGENT_NAMES``) or ``sb3:<model.zip>``."""
    episodes: int = 5
    """Episodes per scenario and agent [-]."""
    episodes_per_scenario: tuple[ScenarioEpisodes, ...] = ()
    """Overrides of ``episodes`` for single scenarios (``--episodes`` overrides them all)."""
    seed: int = 0
    """Seed of the first episode [-]."""
    workers: int = 1
    """Parallel episodes (``--workers`` overrides) [-]."""

    def __post_init__(self) -> None:
        check(self.episodes > 0, "episodes", f"must be > 0, got {self.episodes}")
        check(self.workers > 0, "workers", f"must be > 0, got {self.workers}")
        for i, entry in enumerate(self.episodes_per_scenario):
            where = f"episodes_per_scenario[{i}]"
            check(entry.scenario in self.scenarios, where, f"scenario '{entry.scenario}' is not in scenarios")
            check(entry.episodes > 0, where, f"episodes must be > 0, got {entry.episodes}")

    def episode_counts(self) -> dict[str, int]:
        counts = dict.fromkeys(self.scenarios, self.episodes)
        counts.update({e.scenario: e.episodes for e in self.episodes_per_scenario})
        return counts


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
    spec: str = ""
    """What builds the agent when it differs from the label: ``sb3:`` with an absolute path,
    so that worker processes and Ray workers find the model whatever their folder."""
    record: str = ""
    """Folder for this episode's replay if it fails (``--record failures``), else empty."""


class UserError(ValueError):
    """Bad input: reported in one line, exit code 2, no traceback."""


def plan_jobs(scenarios: Sequence[str], agents: Sequence[str], episodes: int | Mapping[str, int], seed: int,
              record: str = "") -> list[Job]:  # fmt: skip
    """Every (scenario, agent, episode); episode e has seed ``seed + e`` for every agent."""
    count = (lambda sc: episodes[sc]) if isinstance(episodes, Mapping) else (lambda sc: episodes)
    return [
        Job(sc, ag, e, seed + e, absolute_model(ag), record)
        for sc in scenarios for ag in agents for e in range(count(sc))
    ]  # fmt: skip


def episode_setup(job: Job) -> tuple[str, dict[str, Any] | None, dict[str, Any]]:
    """(scenario to build, its env overrides, what the row records of it) for one episode:
    a family's draw for that seed, a stock id's variant, or a preset's."""
    if is_family(job.scenario):
        family = load_family(job.scenario)
        options = parse_family(job.scenario)
        overrides = family.sample(job.seed, options.behaviour, options.bounds)
        described = ScenarioFamily.describe(overrides)
        return family.base, overrides, {**described, "tv_behaviour": options.behaviour or "",
                                         "tv_bounds": options.bounds or ""}  # fmt: skip
    if is_stock(job.scenario):
        return job.scenario, None, stock_variant(job.scenario)
    return job.scenario, None, _variant(load_scenario(job.scenario))


def episode_log(job: Job) -> Any:
    """The episode of ``job``, driven from its seed (an :class:`~agents.episode.EpisodeLog`)."""
    scenario, overrides, _ = episode_setup(job)
    return _named(run_episode(scenario, job.spec or job.agent, job.seed, env_config=overrides), job)


def _named(log: Any, job: Job) -> Any:
    """``log`` under the scenario name the run knows it by (a family cell, not its base
    scenario), which a replay's title shows."""
    log.scenario = job.scenario
    return log


def run_job(job: Job) -> dict[str, Any]:
    """One episode's row; an exception becomes an ``error`` row. With ``job.record``, a
    failed episode (a collision or a monitor violation) is also drawn as a GIF there."""
    row: dict[str, Any] = {"scenario": job.scenario, "agent": job.agent, "episode": job.episode, "seed": job.seed}
    try:
        scenario, overrides, described = episode_setup(job)
        row.update(described)
        log = _named(run_episode(scenario, job.spec or job.agent, job.seed, env_config=overrides), job)
        row.update(tvs=len(log.tv_sizes), status="ok", error="", **episode_metrics(log))
    except Exception as err:  # a crashed episode is data, not a crash of the run
        row.update(status="error", error=f"{type(err).__name__}: {err}", **{m: math.nan for m in METRICS})
        row.update(dict.fromkeys(LABELS, ""))
        return row
    if job.record and replay.is_failure(row):
        try:
            replay.draw(log, Path(job.record), job.scenario, job.agent, job.episode, replay.failure_window(row))
        except Exception as err:  # a replay that cannot be drawn must not cost the row
            logging.getLogger(__name__).warning("replay of %s / %s / %d failed: %s", job.scenario, job.agent,
                                                job.episode, err)  # fmt: skip
    return row


def _variant(config: dict[str, Any]) -> dict[str, Any]:
    traffic = config.get("traffic")
    count = f"{traffic['count'][0]}-{traffic['count'][1]}" if traffic else len(config.get("tvs") or ())
    road = config.get("road", {})
    return {"lanes": road.get("lanes", ""), "curvature": road.get("curvature", 0.0),
            "ego_model": config.get("ego", {}).get("model", ""), "tvs": count}  # fmt: skip


def rows_to_csv(rows: Iterable[dict[str, Any]]) -> str:
    import io

    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS)
    writer.writeheader()
    for row in sorted(rows, key=lambda r: (r["scenario"], r["agent"], int(r["episode"]))):
        writer.writerow({k: row.get(k, "") for k in COLUMNS})
    return buffer.getvalue()


def read_journal(path: Path) -> list[dict[str, Any]]:
    """The rows of an episode journal (one JSON object per line); a last line cut short by a
    crash is dropped, the episode runs again."""
    if not path.is_file():
        return []
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows


def read_rows(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        return []
    with path.open(newline="") as f:
        return [dict(row) for row in csv.DictReader(f)]


def read_run(folder: Path) -> list[dict[str, Any]]:
    """The episode rows of a run folder: its ``episodes.csv``, else its ``episodes.csv.gz``
    (a run committed to docs/results/runs); [] if it has neither."""
    if (folder / "episodes.csv").is_file():
        return read_rows(folder / "episodes.csv")
    packed = folder / "episodes.csv.gz"
    if not packed.is_file():
        return []
    with gzip.open(packed, "rt", newline="") as f:
        return [dict(row) for row in csv.DictReader(f)]


def wilson_interval(rate: float, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a rate seen in n trials (sensible at 0 / n, unlike the t interval)."""
    centre = (rate + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(rate * (1 - rate) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def collision_rate(rows: Sequence[dict[str, Any]]) -> dict[str, float]:
    """``episodes``, ``collision_rate`` and its 95 % Wilson ``collision_low`` / ``_high`` over
    metric rows (the fields the study scripts tabulate and ``collision_rate_errorbar`` draws)."""
    rate = float(np.mean([float(r["collision"]) > 0 for r in rows]))
    low, high = wilson_interval(rate, len(rows))
    return {"episodes": len(rows), "collision_rate": rate, "collision_low": low, "collision_high": high}


def summarize(rows: Sequence[dict[str, Any]], order: Sequence[str] = ()) -> dict[str, dict[str, dict[str, float]]]:
    """Per 'scenario/agent': count, errors, and mean / 95 % CI half-width of every metric; the
    keys in ``order`` first (the run's suite order), then any others sorted."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault(f"{row['scenario']}/{row['agent']}", []).append(row)
    names = [k for k in dict.fromkeys(order) if k in groups] + sorted(set(groups) - set(order))
    summary: dict[str, dict[str, Any]] = {}
    for name in names:
        group = groups[name]
        ok = [r for r in group if r["status"] == "ok"]
        entry: dict[str, Any] = {
            "scenario": group[0]["scenario"],
            "agent": group[0]["agent"],
            "episodes": len(group),
            "errors": len(group) - len(ok),
        }
        for metric in (*METRICS, *DERIVED_METRICS):
            if metric in DERIVED_METRICS:
                counts = np.array([number(r, DERIVED_METRICS[metric]) for r in ok], dtype=float)
                values = np.where(np.isfinite(counts), (counts > 0).astype(float), np.nan)
            else:
                values = np.array([number(r, metric) for r in ok], dtype=float)
            values = values[np.isfinite(values)]
            if values.size == 0:
                entry[metric] = {"mean": math.nan, "ci95": math.nan, "n": 0}
                continue
            mean = float(values.mean())
            half = math.nan
            if values.size > 1:
                half = float(stats.t.ppf(0.975, values.size - 1) * values.std(ddof=1) / math.sqrt(values.size))
            low, high = wilson_interval(mean, values.size) if metric in BINARY_METRICS else (mean - half, mean + half)
            entry[metric] = {"mean": mean, "ci95": half, "low": low, "high": high, "n": int(values.size)}
        summary[name] = entry
    return summary


def run(
    scenarios: Sequence[str], agents: Sequence[str], episodes: int | Mapping[str, int], seed: int, out: Path,
    workers: int = 1,
    resume: bool = False, progress: bool | str = False, executor: str = "local", ray_address: str | None = None,
    plots: bool = True, record: str = "none", provenance_entry: Mapping[str, Any] | None = None,
) -> list[dict[str, Any]]:  # fmt: skip
    """Run (or resume) the benchmark and write its files; returns all rows.

    ``provenance_entry`` (:func:`agents.provenance.entry`) goes into ``run.json`` once the
    run is accepted (a refused ``--resume`` leaves the folder as it was).

    ``record``: ``"failures"`` draws every episode with a collision or a monitor violation
    as a GIF into ``out/replays`` (:mod:`agents.replay`).

    ``progress``: ``"bar"`` (or True) for a bar on stderr, ``"lines"`` for a plain line every
    30 s or 5 % of the episodes (a log file, CI, a cluster job), False for none.

    Every finished episode is appended to ``episodes.journal.jsonl`` at once (nothing is
    lost on a crash or an interrupt; ``--resume`` reads it back), and ``episodes.csv`` is
    rewritten atomically every :data:`CSV_EVERY` episodes and at the end, when the journal
    goes: rewriting the whole CSV per episode would cost O(n^2) on a long campaign."""
    csv_path = out / "episodes.csv"
    journal = out / JOURNAL
    rows = read_rows(csv_path) if resume else []
    if resume:
        known = {(r["scenario"], r["agent"], int(r["episode"])) for r in rows}
        rows += [r for r in read_journal(journal) if (r["scenario"], r["agent"], int(r["episode"])) not in known]
        _refuse_older_rows(rows, out)
    elif journal.exists():
        journal.unlink()
    folder = str((out / replay.REPLAYS).resolve()) if record == "failures" else ""
    planned = plan_jobs(scenarios, agents, episodes, seed, folder)
    done = {(r["scenario"], r["agent"], int(r["episode"])): int(r["seed"]) for r in rows}
    for job in planned:
        if done.get((job.scenario, job.agent, job.episode), job.seed) != job.seed:
            raise UserError(
                f"--resume: {csv_path} has {job.scenario} / {job.agent} episode {job.episode} with seed "
                f"{done[(job.scenario, job.agent, job.episode)]}, this run would use {job.seed}; use the same --seed "
                "or another --out"
            )
    jobs = [j for j in planned if (j.scenario, j.agent, j.episode) not in done]
    bar = make_progress(len(jobs), progress in (True, "bar")) if progress and jobs else None
    out.mkdir(parents=True, exist_ok=True)
    if provenance_entry is not None:
        provenance.record(out, provenance_entry, resume)
    try:
        with journal.open("a") as log:
            for n, row in enumerate(_execute(jobs, workers, executor, ray_address), start=1):
                rows.append(row)
                log.write(json.dumps(row, default=float) + "\n")  # every finished episode is kept at once
                log.flush()
                if n % CSV_EVERY == 0:
                    write_text_atomic(csv_path, rows_to_csv(rows))
                if bar is not None:
                    bar.update(row)
    finally:  # an interrupt too leaves every finished episode in the CSV
        if bar is not None:
            bar.close()
        write_text_atomic(csv_path, rows_to_csv(rows))
        journal.unlink(missing_ok=True)
    summary = summarize(rows, [f"{job.scenario}/{job.agent}" for job in planned])
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2, allow_nan=True))
    write_report(out, agents, plots=plots)
    return rows


def _refuse_older_rows(rows: Sequence[dict[str, Any]], out: Path) -> None:
    """A resumed run must not mix rows with and without a metric: episodes an older code
    wrote lack the metrics added since (they would read as NaN beside measured values)."""
    missing = [m for m in METRICS if any(m not in row for row in rows)]
    if missing:
        raise UserError(
            f"--resume: the episodes in {out} were written without {', '.join(missing)}, which this code "
            "measures (a run by older code); finish it with that code, or run the rest into another --out"
        )


def _execute(jobs: Sequence[Job], workers: int, executor: str = "local", ray_address: str | None = None,
             ) -> Iterable[dict[str, Any]]:  # fmt: skip
    """Rows of ``jobs`` in completion order (the CSV is sorted, so the order does not matter)."""
    if executor == "ray":
        return _execute_ray(jobs, workers, ray_address)
    if workers <= 1 or len(jobs) <= 1:
        return (run_job(job) for job in jobs)
    return _execute_pool(jobs, workers)


def parallel_map(function: Any, jobs: Sequence[Any], workers: int) -> list[Any]:
    """``[function(job) for job in jobs]``, in order, in ``workers`` processes when > 1."""
    if workers <= 1:
        return [function(job) for job in jobs]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(function, jobs, chunksize=4))


def _execute_pool(jobs: Sequence[Job], workers: int) -> Iterable[dict[str, Any]]:
    pool = ProcessPoolExecutor(max_workers=workers)
    try:
        for future in as_completed([pool.submit(run_job, job) for job in jobs]):
            yield future.result()
    finally:  # on an interrupt, drop the queued episodes instead of running them all first
        pool.shutdown(wait=True, cancel_futures=True)


def _execute_ray(jobs: Sequence[Job], workers: int, address: str | None) -> Iterable[dict[str, Any]]:
    """One Ray task per episode, on a local Ray of ``workers`` CPUs or the cluster at ``address``."""
    import ray

    started_here = not ray.is_initialized()
    if started_here:
        # No address: a Ray of our own ("local"), even if a cluster runs on this machine.
        kwargs: dict[str, Any] = {"address": address} if address else {"address": "local", "num_cpus": workers}
        ray.init(include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR, **kwargs)
    try:
        task = ray.remote(num_cpus=1)(run_job)
        # A bounded window of tasks in flight: ray.wait over every episode of a long campaign
        # at once would cost O(n) per finished episode.
        window = max(4 * int(ray.cluster_resources().get("CPU", workers)), 8)
        queue = iter(jobs)
        pending = [task.remote(job) for job in itertools.islice(queue, window)]
        while pending:
            finished, pending = ray.wait(pending, num_returns=1)
            pending += [task.remote(job) for job in itertools.islice(queue, 1)]
            yield ray.get(finished[0])
    finally:
        if started_here:
            ray.shutdown()


def _epilog() -> str:
    """What --help lists beyond the options: the names to choose from and the files a run writes."""
    from gridmpc_env.scenarios import available
    from gridmpc_env.stock import STOCK_IDS

    def names(items: Iterable[str]) -> str:
        return ", ".join(items)

    return "\n".join([
        f"scenarios:  {names(available('scenarios'))}",
        f"families:   {names('family:' + f for f in available('families'))}",
        "            (options :tv_behaviour=<responsible | non_reactive> and :tv_bounds=<preset>; "
        f"bound presets: {names(available('tv_bounds'))})",
        f"stock envs: {names(STOCK_IDS)} (highway-env's own traffic; options as <id>:lanes_count=3)",
        f"suites:     {names(available('benchmarks'))}",
        f"agents:     {names(AGENT_NAMES)}, sb3:<model.zip>, py:<module or file.py>:<factory> (your own: "
        "factory(env) -> an agent with predict and reset), shield:<agent> (the FMPC guarding it)",
        "            (planner settings after smpc, smpc_fmpc or shield:<agent>: shield:sac:shield_search=2)",
        "",
        "a run writes into --out: episodes.csv (one row per episode: collisions, at-fault class, monitor",
        "violations, speed, jerk, feasibility, planner ms, ...), summary.json and summary.md (per scenario",
        "and agent: means with 95 % intervals, Wilson intervals of the collision rate), results.md (the",
        "README's table), plots/ (bar charts, speed against collisions; not with --no-plots), and while it",
        "runs episodes.journal.jsonl (every finished episode at once; --resume reads it).",
        "",
        "gridmpc-bench report RESULTS_DIR redraws summary.md, results.md and plots/ from summary.json.",
    ])  # fmt: skip


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description="Run agents through seeded episodes of scenarios.", epilog=_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )  # fmt: skip
    parser.add_argument("--suite", help="a suite name in configs/benchmarks or a YAML path")
    parser.add_argument("--scenarios", help="comma-separated scenario names or YAML paths (overrides the suite)")
    parser.add_argument(
        "--agents",
        help=f"comma-separated, from {', '.join(AGENT_NAMES)}, sb3:<model.zip>, py:<module>:<factory> or "
        "shield:<agent> (overrides the suite)",
    )
    parser.add_argument("--episodes", type=int, help="episodes per scenario and agent (suite's, else 5)")
    parser.add_argument("--seed", type=int, help="seed of the first episode (suite's, else 0)")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--workers", type=int, help="parallel episodes (suite's, else 1)")
    parser.add_argument("--executor", default="local", help="local (process pool) or ray (Ray tasks)")
    parser.add_argument("--ray-address", help="address of an existing Ray cluster (with --executor ray)")
    parser.add_argument("--no-plots", action="store_true", help="skip the comparison plots")
    parser.add_argument("--resume", action="store_true", help="keep finished episodes of a previous run")
    parser.add_argument("--overwrite", action="store_true", help="replace the results already in --out")
    parser.add_argument("--record", default="none", choices=replay.RECORD_MODES,
                        help="'failures': a GIF of every episode with a collision or a monitor violation in "
                        "OUT/replays (default: none)")  # fmt: skip
    return parser.parse_args(argv)


def _validate(args: argparse.Namespace) -> tuple[list[str], list[str], Path, dict[str, list[Path]]]:
    suite = load_suite(args.suite) if args.suite else Suite()
    split = lambda text: [x.strip() for x in text.split(",") if x.strip()]  # noqa: E731
    named = split(args.scenarios) if args.scenarios else list(suite.scenarios)
    agents = split(args.agents) if args.agents else list(suite.agents)
    args.seed = suite.seed if args.seed is None else args.seed
    args.workers = suite.workers if args.workers is None else args.workers
    if not named or not agents:
        raise UserError("give at least one scenario and one agent (--suite, or --scenarios and --agents)")
    if args.episodes is not None and args.episodes <= 0:
        raise UserError(f"--episodes must be > 0, got {args.episodes}")
    scenarios, per_scenario = _expand(named, suite)
    args.episodes = args.episodes or per_scenario
    if args.workers <= 0:
        raise UserError(f"--workers must be > 0, got {args.workers}")
    if args.executor not in EXECUTORS:
        raise UserError(f"unknown --executor '{args.executor}' (available: {', '.join(EXECUTORS)})")
    if args.executor == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise UserError("--executor ray needs Ray: pip install 'gridmpc[ray]'") from None
    elif args.ray_address:
        raise UserError("--ray-address needs --executor ray")
    for agent in agents:
        check_agent_name(agent)
    for scenario in scenarios:
        if not is_family(scenario):
            check_scenario(scenario)  # a ConfigError (a ValueError: exit 2) names the problem
    models = _check_models(scenarios, agents)
    out = Path(args.out)
    check_output(out, args.resume, args.overwrite)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise UserError(f"cannot write to output folder '{out}': {err.strerror}") from None
    return scenarios, agents, out, models


RESULT_FILES = ("episodes.csv", JOURNAL, "summary.json")
"""Files whose presence means a folder holds a run's results."""


def check_output(out: Path, resume: bool, overwrite: bool) -> None:
    """Refuse to write into a folder that holds results unless told what to do with them."""
    if resume and overwrite:
        raise UserError("give --resume or --overwrite, not both")
    held = [name for name in RESULT_FILES if (out / name).exists()]
    if held and not (resume or overwrite):
        raise UserError(f"'{out}' already holds results ({held[0]}): give --resume to continue them or "
                        "--overwrite to replace them")  # fmt: skip


def _expand(named: Sequence[str], suite: Suite) -> tuple[list[str], dict[str, int]]:
    """The scenarios to run, with every family that sweeps TV behaviours written out once
    per behaviour, and the episodes of each (a family's count goes to each behaviour)."""
    counts = suite.episode_counts()
    scenarios, per_scenario = [], {}
    for name in named:
        for scenario in expand_families([name]):
            scenarios.append(scenario)
            per_scenario[scenario] = counts.get(name, suite.episodes)
    return scenarios, per_scenario


def absolute_model(agent: str) -> str:
    """The agent name with an ``sb3:`` model path made absolute (also inside ``shield:``,
    and before planner settings)."""
    base, settings = split_settings(agent)
    if settings:
        return absolute_model(base) + agent[len(base) :]
    if agent.startswith(SHIELD_PREFIX):
        return SHIELD_PREFIX + absolute_model(agent[len(SHIELD_PREFIX) :])
    if agent.startswith(SB3_PREFIX):
        return SB3_PREFIX + str(Path(agent[len(SB3_PREFIX) :]).expanduser().resolve())
    if agent.startswith(PY_PREFIX):
        target, factory = split_python(agent)
        if target.endswith(".py"):
            return f"{PY_PREFIX}{Path(target).expanduser().resolve()}:{factory}"
    return agent


def _check_models(scenarios: Sequence[str], agents: Sequence[str]) -> dict[str, list[Path]]:
    """Every RL agent's model exists and was trained for every scenario's env interface;
    returns, per learned agent (``shield:`` and settings stripped), the models it will run."""
    inner = [split_settings(a)[0].removeprefix(SHIELD_PREFIX) for a in agents]
    learned = list(dict.fromkeys(a for a in inner if a.startswith(SB3_PREFIX) or a in BASELINES))
    used: dict[str, set[Path]] = {agent: set() for agent in learned}
    # your own agents' source files, recorded as a model's are (their code is what ran)
    sources = {agent: python_source(agent) for agent in inner if agent.startswith(PY_PREFIX)}
    own = {agent: [source] for agent, source in sources.items() if source is not None}
    if not learned:
        return own
    from agents.onnx_policy import OnnxAgent
    from agents.rl import ModelError, SB3Agent, baseline_path

    for scenario in scenarios:
        # A family draws its EV model and lanes per episode: a policy must fit each EV model
        # it draws at its fewest and most lanes (a lane-relative observation fits them all).
        cases: list[tuple[str, str, dict[str, Any] | None]]
        if is_family(scenario):
            family = load_family(scenario)
            cases = [(f" ({model} EV, {lanes} lanes)", family.base, overrides)
                     for model, lanes, overrides in family.extremes()]  # fmt: skip
        else:
            cases = [("", scenario, None)]
        for where, name, overrides in cases:
            env = make_env(name, overrides)
            for agent in learned:
                try:  # each checks the manifest's digest, then the loaded model's spaces
                    if agent.startswith(SB3_PREFIX):
                        model = Path(agent[len(SB3_PREFIX) :]).expanduser()
                        SB3Agent(model, env)
                    else:
                        model = baseline_path(agent, env)
                        OnnxAgent(model, env)
                except ModelError as err:
                    raise UserError(f"agent '{agent}' on scenario '{scenario}'{where}: {err}") from None
                used[agent].add(model.resolve())
            env.close()
    return {**{agent: sorted(paths) for agent, paths in used.items()}, **own}


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["report"]:  # gridmpc-bench report RESULTS_DIR
        from agents import report

        return report.main(argv[1:])
    args = _parse(argv)
    try:
        scenarios, agents, out, models = _validate(args)
    except (UserError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    settings = {"seed": args.seed, "scenarios": scenarios, "agents": agents, "episodes": args.episodes,
                "workers": args.workers, "executor": args.executor}  # fmt: skip
    try:
        rows = run(
            scenarios, agents, args.episodes, args.seed, out, args.workers, args.resume,
            "bar" if sys.stderr.isatty() else "lines",
            args.executor, args.ray_address, plots=not args.no_plots, record=args.record,
            provenance_entry=provenance.entry(argv, settings, models),
        )  # fmt: skip
    except UserError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    errors = sum(r["status"] != "ok" for r in rows)
    written = "episodes.csv, run.json, summary.json, summary.md, results.md" + ("" if args.no_plots else ", plots/")
    print(f"{len(rows)} episodes ({errors} errors) in {out}: {written}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
