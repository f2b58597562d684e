"""Planner time per env step (grid + regions + SMPC + FMPC) with 1, 2, 4 and 8 TVs.

The combined planner drives seeded random traffic with 1, 2, 4 and 8 TVs placed around
the EV, for the point-mass and the bicycle EV. Every episode runs ``--repeats`` times
(same seed, same trajectory: checked); each step keeps its best wall and thread CPU time
over the repeats, which strips most of a noisy machine's interference. Reported per TV
count: median / p95 of the step, the grid + regions part (both horizons), and the 8-TV
time against the 1-TV time.

``--baseline REV`` measures the code at git revision REV (checked out in a temporary
worktree, run in a subprocess with that worktree first on the path) in the same
invocation, interleaved model by model with the working tree, and prints both and their
ratio. ``--throughput N`` also times N episodes of the ``safety`` family on 2 workers
through the benchmark CLI (episodes per minute), for each revision.

Thesis 4.3's compute-time analysis: ``--plot`` draws the box plot of planner time per step
against the number of TVs in range for both EV models.

Usage: ``python scripts/bench_planner.py [--seeds 4] [--repeats 3] [--baseline REV]
[--throughput 40] [--json out.json] [--markdown out.md] [--plot out.png]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

import numpy as np

COUNTS = (1, 2, 4, 8)
MODELS = ("point_mass", "bicycle")
ROOT = Path(__file__).resolve().parents[1]


def traffic(count: int, model: str) -> dict:
    return {
        "duration": 12.0,
        "ego": {"model": model, "s": 60.0, "speed": 27.0},
        "observation": {"max_tvs": 8},
        "traffic": {"count": [count, count], "s_ahead": [-45.0, 95.0], "speed": [24.0, 28.0], "p_lc": [0.1, 0.4],
                    "maneuver_start": [2.0, 10.0], "min_gap": 8.0},
    }  # fmt: skip


def drive(model: str, count: int, seed: int, scenario: str | None = None) -> dict[str, list]:
    """One episode of SMPC + FMPC: per step the wall and thread CPU time of ``predict``, the
    grid and region time, the TVs in the detection range and the action. Random traffic
    with ``count`` TVs around the ``model`` EV, or the preset ``scenario`` as it is."""
    from agents import make_agent
    from gridmpc_env.env import unwrap
    from gridmpc_env.registration import make_env

    env = make_env("random_two_lane", traffic(count, model)) if scenario is None else make_env(scenario)
    agent = make_agent("smpc_fmpc", env)
    obs, info = env.reset(seed=seed)
    agent.reset(seed=seed)
    record: dict[str, list] = defaultdict(list)
    done = False
    while not done:
        wall, cpu = time.perf_counter(), time.thread_time()
        action, _ = agent.predict(obs)
        record["cpu_ms"].append((time.thread_time() - cpu) * 1e3)
        record["wall_ms"].append((time.perf_counter() - wall) * 1e3)
        step = agent.last_step_info
        record["grid_ms"].append(step["grid_ms"] + step["hull_ms"])
        ds = info["tv_true_states"][:, 0] - obs["ego"][0]
        record["in_range"].append(int(np.sum((ds >= -50.0) & (ds <= 100.0))))  # the env's detection range
        record["action"].append([float(a) for a in action])
        record["feasible"].append([bool(step["smpc_feasible"]), step["fmpc_feasible"]])
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    unwrap(env).close()
    return dict(record)


class Revision:
    """A subprocess that drives episodes on the code of ``tree`` (None: this working tree),
    one JSON request and reply per line, so that two revisions can take turns."""

    def __init__(self, tree: Path | None) -> None:
        env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(tree or ROOT), env.get("PYTHONPATH", "")]))
        code = f"import sys; sys.path.insert(0, {str(ROOT / 'scripts')!r}); import bench_planner; bench_planner.serve()"
        self.process = subprocess.Popen([sys.executable, "-c", code], env=env, cwd=tree or ROOT, text=True,
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE)  # fmt: skip

    def drive(self, model: str, count: int, seed: int, scenario: str | None = None) -> dict[str, list]:
        assert self.process.stdin and self.process.stdout
        self.process.stdin.write(json.dumps([model, count, seed, scenario]) + "\n")
        self.process.stdin.flush()
        reply = self.process.stdout.readline()
        if not reply:
            raise RuntimeError(f"the benchmark process for {model}, {count} TVs, seed {seed} died")
        return json.loads(reply)

    def close(self) -> None:
        if self.process.stdin:
            self.process.stdin.close()
        self.process.wait(timeout=60)


def serve() -> None:
    """The :class:`Revision` side: drive the requested episodes until stdin closes."""
    out = sys.stdout
    sys.stdout = sys.stderr  # anything the code under test prints stays out of the replies
    for line in sys.stdin:
        model, count, seed, scenario = json.loads(line)
        out.write(json.dumps(drive(model, count, seed, scenario)) + "\n")
        out.flush()


TIMED = ("wall_ms", "cpu_ms", "grid_ms")
"""The per-step times an episode records; a step keeps each one's best over the repeats."""


def measure(revisions: dict[str, Revision], model: str, seeds: int, repeats: int, counts: Sequence[int]) -> dict:
    """Best-of-``repeats`` step times of every (TV count, seed) episode of one EV model, per
    revision. Each round drives every episode once, and within it the revisions take turns
    episode by episode, so a slow spell of the machine hits every TV count and revision alike
    (run count after count, a spell during the 1-TV episodes moved the 8-TV ratio by 0.5)."""
    for revision in revisions.values():
        revision.drive(model, 1, 10_000)  # warm-up: imports, caches, compiled kernels
    keys = [(count, seed) for count in counts for seed in range(seeds)]
    runs: dict[tuple[int, int], dict[str, list]] = {key: {name: [] for name in revisions} for key in keys}
    for _ in range(repeats):
        for count, seed in keys:
            for name, revision in revisions.items():
                runs[count, seed][name].append(revision.drive(model, count, seed))
    episodes: dict[str, list] = {name: [] for name in revisions}
    for (count, seed), by_name in runs.items():
        for name, done in by_name.items():
            if any(run["action"] != done[0]["action"] for run in done[1:]):
                raise RuntimeError(f"{name}: {model}, {count} TVs, seed {seed}: repeats drove different actions")
            best = {key: np.min([run[key] for run in done], axis=0).tolist() for key in TIMED}
            episodes[name].append({"count": count, "seed": seed, **best, "in_range": done[0]["in_range"],
                                   "action": done[0]["action"], "feasible": done[0]["feasible"]})  # fmt: skip
    return {name: {"model": model, "episodes": eps} for name, eps in episodes.items()}


PRESETS = ("thesis_linear_lk", "thesis_bicycle_lc", "thesis_curved_two_tv")
"""The thesis' scenarios, on which a change of speed must keep the applied actions (to 1e-6)."""
HARD_FAMILIES = ("cut_in", "braking", "jam_tail", "dense", "mixed")
DECISION_COUNTS = ("collision", "collision_at_fault", "monitor_violations", "emergency_steps", "uncertified_steps",
                   "certificate_lost_steps", "failsafe_rate", "smpc_feasible_rate", "fmpc_feasible_rate")  # fmt: skip
"""Per-episode counts (and rates of counts) that a change of speed must keep."""


def preset_agreement(revisions: dict[str, Revision]) -> dict[str, float]:
    """Largest difference of the applied (normalized) actions on each thesis preset."""
    out = {}
    for name in PRESETS:
        current, base = (revisions[r].drive("", 0, 0, name)["action"] for r in ("current", "baseline"))
        steps = min(len(current), len(base))
        diff = np.abs(np.array(current[:steps]) - np.array(base[:steps])).max(initial=0.0)
        out[name] = float(diff) if len(current) == len(base) else float("inf")
    return out


def decisions(episodes: int, tree: Path) -> dict:
    """The hard families (both TV bound sets and behaviours, ``episodes`` dev seeds from
    900100 each) with SMPC + FMPC through the benchmark CLI, at this tree and at ``tree``:
    the episodes whose :data:`DECISION_COUNTS` differ."""
    import csv

    scenarios = ",".join(f"family:{f}:tv_bounds={b}" for b in ("thesis", "realistic") for f in HARD_FAMILIES)
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, where in (("current", None), ("baseline", tree)):
            env = dict(os.environ, OMP_NUM_THREADS="1")
            env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(where or ROOT), env.get("PYTHONPATH", "")]))
            out = Path(tmp) / name
            command = [sys.executable, "-m", "agents.benchmark", "--scenarios", scenarios, "--agents", "smpc_fmpc",
                       "--episodes", str(episodes), "--seed", "900100", "--workers", "2", "--no-plots",
                       "--out", str(out)]  # fmt: skip
            subprocess.run(command, env=env, cwd=where or ROOT, check=True, stdout=subprocess.DEVNULL)
            with open(out / "episodes.csv", newline="") as f:
                rows[name] = {(r["scenario"], r["seed"]): r for r in csv.DictReader(f)}
    differing = [
        {"scenario": key[0], "seed": key[1],
         **{c: (rows["current"][key][c], rows["baseline"][key][c]) for c in DECISION_COUNTS
            if rows["current"][key][c] != rows["baseline"].get(key, {}).get(c)}}
        for key in rows["current"]
        if any(rows["current"][key][c] != rows["baseline"].get(key, {}).get(c) for c in DECISION_COUNTS)
    ]  # fmt: skip
    return {"episodes": len(rows["current"]), "differing": differing}


def summary(measured: dict) -> dict[int, dict[str, float]]:
    """Per TV count: steps and median / p95 of wall, CPU and grid + regions [ms]."""
    rows = {}
    for count in sorted({e["count"] for e in measured["episodes"]}):
        eps = [e for e in measured["episodes"] if e["count"] == count]
        row: dict[str, float] = {"steps": float(sum(len(e["wall_ms"]) for e in eps))}
        for key in ("wall_ms", "cpu_ms", "grid_ms"):
            values = np.concatenate([e[key] for e in eps])
            row[f"{key}_p50"], row[f"{key}_p95"] = float(np.median(values)), float(np.percentile(values, 95))
        rows[count] = row
    return rows


def throughput(episodes: int, tree: Path | None) -> float:
    """Episodes per minute of SMPC + FMPC on the ``safety`` family, 2 workers, via the CLI."""
    env = dict(os.environ, OMP_NUM_THREADS="1")
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(tree or ROOT), env.get("PYTHONPATH", "")]))
    with tempfile.TemporaryDirectory() as tmp:
        command = [sys.executable, "-m", "agents.benchmark", "--scenarios", "family:safety",
                   "--agents", "smpc_fmpc", "--episodes", str(episodes), "--seed", "0", "--workers", "2",
                   "--no-plots", "--out", tmp]  # fmt: skip
        start = time.perf_counter()
        subprocess.run(command, env=env, cwd=tree or ROOT, check=True, stdout=subprocess.DEVNULL)
        return episodes / ((time.perf_counter() - start) / 60.0)


def agreement(current: dict, baseline: dict) -> dict[str, float]:
    """Largest action difference and how many steps' feasibility flags differ."""
    diff, flags, steps = 0.0, 0, 0
    for a, b in zip(current["episodes"], baseline["episodes"], strict=True):
        n = min(len(a["action"]), len(b["action"]))
        diff = max(diff, float(np.abs(np.array(a["action"][:n]) - np.array(b["action"][:n])).max(initial=0.0)))
        flags += sum(fa != fb for fa, fb in zip(a["feasible"][:n], b["feasible"][:n], strict=True))
        steps += n
    return {"max_action_diff": diff, "feasibility_differences": flags, "steps": steps}


def print_table(model: str, rows: dict, base: dict | None) -> None:
    print(f"\n{model}: planner ms per step, best of the repeats (dt = 200 ms)")
    head = f"{'TVs':>4} {'steps':>6} {'wall p50':>9} {'wall p95':>9} {'cpu p50':>8} {'cpu p95':>8} {'grid p50':>9}"
    print(head + ("   baseline: wall p50  p95  cpu p50  grid p50 | speed-up p50" if base else ""))
    for count, r in rows.items():
        line = (f"{count:>4} {int(r['steps']):>6} {r['wall_ms_p50']:>9.2f} {r['wall_ms_p95']:>9.2f} "
                f"{r['cpu_ms_p50']:>8.2f} {r['cpu_ms_p95']:>8.2f} {r['grid_ms_p50']:>9.2f}")  # fmt: skip
        if base:
            b = base[count]
            line += (f"   {b['wall_ms_p50']:>15.2f} {b['wall_ms_p95']:>5.2f} {b['cpu_ms_p50']:>8.2f} "
                     f"{b['grid_ms_p50']:>9.2f} | {b['wall_ms_p50'] / r['wall_ms_p50']:>5.2f}x")  # fmt: skip
        print(line)
    most, least = max(rows), min(rows)
    scale = rows[most]["wall_ms_p50"] / rows[least]["wall_ms_p50"]
    print(f"{most} TVs / {least} TV (wall p50): {scale:.2f}x"
          + (f"   baseline {base[most]['wall_ms_p50'] / base[least]['wall_ms_p50']:.2f}x" if base else ""))  # fmt: skip


def markdown(report: dict) -> str:
    """The README's planner-time table (and the throughput) from a report :func:`main` wrote."""
    base = report.get("baseline")
    head = "| EV | TVs | steps | wall p50 [ms] | wall p95 [ms] | CPU p50 [ms] | grid + regions p50 [ms] |"
    rule = "|---|---|---|---|---|---|---|"
    if base:
        head += f" `{base}` wall p50 [ms] | speed-up p50 |"
        rule += "---|---|"
    lines = [head, rule]
    for model, entry in report["models"].items():
        rows, old = entry["current"], entry.get("baseline")
        for count, r in rows.items():
            line = (f"| {model.replace('_', ' ')} | {count} | {int(r['steps'])} | {r['wall_ms_p50']:.2f} | "
                    f"{r['wall_ms_p95']:.2f} | {r['cpu_ms_p50']:.2f} | {r['grid_ms_p50']:.2f} |")  # fmt: skip
            if old:
                line += f" {old[count]['wall_ms_p50']:.2f} | {old[count]['wall_ms_p50'] / r['wall_ms_p50']:.2f}x |"
            lines.append(line)
    lines.append("")
    for model, entry in report["models"].items():
        rows = entry["current"]
        most, least = max(rows, key=int), min(rows, key=int)
        scale = rows[most]["wall_ms_p50"] / rows[least]["wall_ms_p50"]
        text = f"- {model.replace('_', ' ')}: {most} TVs take {scale:.2f}x the {least}-TV time (wall p50)"
        if entry.get("baseline"):
            old = entry["baseline"]
            text += f"; `{base}`: {old[most]['wall_ms_p50'] / old[least]['wall_ms_p50']:.2f}x"
        if most == least:
            text = f"- {model.replace('_', ' ')}"
        if entry.get("baseline"):
            agree = entry["agreement"]
            text += (f". Against `{base}` the actions differ by at most {agree['max_action_diff']:.1e} and the "
                     f"feasibility of {agree['feasibility_differences']} of {agree['steps']} steps")  # fmt: skip
        lines.append(text + ".")
    presets = report.get("presets_max_action_diff")
    if presets:
        worst = max(presets.values())
        lines.append(f"- Thesis presets ({', '.join(presets)}): the applied actions differ from `{base}`'s by at "
                     f"most {worst:.1e}.")  # fmt: skip
    found = report.get("decisions")
    if found:
        lines.append(f"- Hard families (5 families x 2 TV bound sets x 2 behaviours, dev seeds): "
                     f"{len(found['differing'])} of {found['episodes']} episodes differ from `{base}` in a count "
                     f"({', '.join(DECISION_COUNTS)}).")  # fmt: skip
    rates = report.get("throughput_episodes_per_min")
    if rates:
        text = f"- `safety` family, SMPC + FMPC, 2 workers: {rates['current']:.0f} episodes per minute"
        if "baseline" in rates:
            text += f" (`{base}`: {rates['baseline']:.0f}, {rates['current'] / rates['baseline']:.2f}x)"
        lines.append(text + ".")
    return "\n".join(lines) + "\n"


def box_plot(samples: dict[str, dict[int, list[float]]], path: str) -> None:
    """Planner time per step against TVs in range, one panel per EV model (thesis Fig. 4.13 style)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, axes = plt.subplots(1, len(samples), figsize=(5.5 * len(samples), 3.8), sharey=True)
    for ax, (model, times) in zip(np.atleast_1d(axes), samples.items(), strict=True):
        counts = sorted(times)
        ax.boxplot([times[n] for n in counts], positions=counts, widths=0.6, showfliers=True,
                   flierprops={"markersize": 2, "alpha": 0.4})  # fmt: skip
        ax.set(xlabel="TVs in range", title=f"{model} EV", yscale="log")
        ax.yaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
        ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_yticks([0.5, 1, 2, 5, 10, 20])
        ax.grid(alpha=0.3, which="both")
        for n in counts:
            ax.annotate(f"n={len(times[n])}", (n, min(times[n])), textcoords="offset points", xytext=(0, -12),
                        ha="center", fontsize=7)  # fmt: skip
    np.atleast_1d(axes)[0].set_ylabel("planner wall time per step [ms]")
    fig.suptitle("Grid + regions + SMPC + FMPC per 200 ms step (best of repeats)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace, tree: Path | None) -> tuple[dict, dict[str, dict[int, list[float]]]]:
    """Every measurement ``args`` asks for, of this tree (and of the baseline ``tree``)."""
    counts = tuple(int(c) for c in args.counts.split(","))
    report: dict = {"seeds": args.seeds, "repeats": args.repeats, "baseline": args.baseline, "models": {}}
    samples: dict[str, dict[int, list[float]]] = {}
    revisions = {"current": Revision(None)} | ({"baseline": Revision(tree)} if tree else {})
    for model in MODELS:
        measured = measure(revisions, model, args.seeds, args.repeats, counts)
        current, base = measured["current"], measured.get("baseline")
        entry: dict = {"current": summary(current)}
        if base:
            entry["baseline"], entry["agreement"] = summary(base), agreement(current, base)
        print_table(model, entry["current"], entry.get("baseline"))
        if base:
            print("decisions against the baseline:", entry["agreement"])
        report["models"][model] = entry
        in_range: dict[int, list[float]] = defaultdict(list)
        for e in current["episodes"]:
            for n, ms in zip(e["in_range"], e["wall_ms"], strict=True):
                in_range[n].append(ms)
        samples[model] = dict(in_range)
    if tree:
        report["presets_max_action_diff"] = preset_agreement(revisions)
        print("\nthesis presets, largest action difference:", report["presets_max_action_diff"])
    for revision in revisions.values():
        revision.close()
    if tree and args.decisions:
        report["decisions"] = found = decisions(args.decisions, tree)
        print(f"hard families: {len(found['differing'])} of {found['episodes']} episodes differ in a count",
              *found["differing"], sep="\n  ")  # fmt: skip
    if args.throughput:
        rates = {"current": throughput(args.throughput, None)}
        if tree:
            rates["baseline"] = throughput(args.throughput, tree)
        report["throughput_episodes_per_min"] = rates
        print("\nsafety family, 2 workers, episodes per minute:", {k: round(v, 1) for k, v in rates.items()})
    return report, samples


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=4, help="episodes per TV count (default 4)")
    parser.add_argument("--repeats", type=int, default=3, help="runs of each episode; a step keeps its best (3)")
    parser.add_argument("--counts", default=",".join(map(str, COUNTS)), help="TV counts (1,2,4,8)")
    parser.add_argument("--baseline", help="git revision to measure beside the working tree")
    parser.add_argument("--throughput", type=int, default=0, help="also time N safety-family episodes (0: skip)")
    parser.add_argument("--decisions", type=int, default=0,
                        help="with --baseline: N dev episodes per hard scenario, counts compared")  # fmt: skip
    parser.add_argument("--json")
    parser.add_argument("--plot", help="PNG of the box plot: planner ms per step against TVs in range")
    parser.add_argument("--markdown", help="write the Markdown table of the figures here")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "baseline" if args.baseline else None
        if tree:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "--quiet", str(tree), args.baseline],
                           check=True)  # fmt: skip
        try:
            report, samples = run(args, tree)
        finally:
            if tree:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)], check=False)
    if args.plot:
        box_plot(samples, args.plot)
        print(f"box plot: {args.plot}")
    sys.path.insert(0, str(ROOT))
    from agents.atomic import write_text_atomic

    report = json.loads(json.dumps(report))  # TV counts as strings, as a reader of the JSON sees them
    if args.json:
        write_text_atomic(Path(args.json), json.dumps(report, indent=2))
    if args.markdown:
        write_text_atomic(Path(args.markdown), markdown(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
