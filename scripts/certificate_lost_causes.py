"""Why a certified EV lost its failsafe certificate: every step of a run that lost it after
it was held (``certificate_lost_steps``), re-driven from its seed (episodes are
deterministic), with the failsafe's own reason (``failsafe_refusal``: why the stored
sequence's re-check refused it, after the re-plan found none) and what the traffic did.

Recursive feasibility (thesis 3.6) promises no such step while the TVs keep their bounds;
each one is either a gap in the certificate or a place where its check is stricter than
what it certified a step before. Each step gets one of these causes:

- ``stopping inside the terminal gap``: the EV is below :data:`CRAWL` and the stored
  sequence, checked against every TV's worst case, stops past the terminal set's stopping
  row (the gap behind a car ahead, or one whose worst case cuts in) on this observation,
  though it stopped before it on the last;
- ``a TV beside pulled ahead``: at the last certified step a TV in a lane beside the EV was
  beside it (rear behind the EV's front, so left out by the in-lane failsafe: it may not cut
  in), now it is ahead of the EV's front and its worst case counts again, cut-in included;
- ``a TV left its bounds``: not those, but a TV within :data:`NEAR` of the EV moved, since
  the last certified step, outside the bounds the planner was given (``EpisodeLog.tv_bounds``:
  its acceleration, lateral acceleration or lateral speed, from the log's true states), so
  the worst case the certificate was built on did not hold: recursive feasibility assumes it;
- ``other``: none of these.

The TVs' positions are the log's true states, not the planner's observation rows.

Usage: ``python scripts/certificate_lost_causes.py RUN_DIR [--agent NAME ...]
--markdown FILE.md [--json FILE.json]`` (RUN_DIR holds ``episodes.csv`` or
``episodes.csv.gz``).
"""

from __future__ import annotations

import argparse
import json
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents import benchmark
from agents.atomic import write_text_atomic
from agents.campaign_report import number
from agents.episode import TV_BOUNDS
from gridmpc_env.road import lane_indices

CRAWL = 2.0
"""An EV slower than this is coming to a stop [m/s]."""
BESIDE_MARGIN = 0.5
"""A TV is beside the EV while its rear is this far behind the EV's front [m] (the planner's
``beside_margin``, restated: the check reads the log, not the planner)."""
NEAR = 60.0
"""TVs this close to the EV along the road (centre to centre [m]) are checked against their
bounds: about what the failsafe's horizon covers (12 steps of 0.2 s at 25 m/s), fixed here
rather than read from the planner's settings."""
TOLERANCE = 1e-3
"""How far past a bound a TV's logged motion must be to count (rounding of the log)."""
CAUSES = ("stopping inside the terminal gap", "a TV beside pulled ahead", "a TV left its bounds", "other")

# EpisodeLog.tvs rows: the TVs' true states [s, v_s, d, v_d]; obs['ego'] rows: s, d, v_s, v_d, speed, heading
S, V_S, D, V_D = 0, 1, 2, 3


def recorded_at(run: Path) -> str:
    """' at <commit> (re-drive at that commit ...)' from RUN_DIR's run.json, where it names
    one: a replay that differs comes from code that decides differently."""
    try:
        git = json.loads((run / "run.json").read_text())["invocations"][-1]["git"]
        return f" at {git['commit'][:7]} (re-drive at that commit: this checkout decides differently)"
    except (OSError, ValueError, KeyError, IndexError, TypeError):
        return ""


def lost_steps(log: Any) -> list[tuple[int, int]]:
    """(k, j) per step k that lost the certificate after the first certified one, j the last
    certified step before it (``certificate_lost_steps``' count)."""
    found, last = [], None
    for k, step in enumerate(log.steps):
        holds = step.get("invariant_holds")
        if holds:
            last = k
        elif holds is False and last is not None:
            found.append((k, last))
    return found


def pulled_ahead(log: Any, k: int, j: int) -> list[int]:
    """TVs in a lane beside the EV that were beside it at step j (rear behind its front by
    :data:`BESIDE_MARGIN`, front ahead of its rear) and are ahead of its front at step k."""
    half_ev = log.ev_size[0] / 2
    half_tv = np.asarray(log.tv_sizes, dtype=float)[:, 0] / 2

    def state(step: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        tvs = np.asarray(log.tvs[step], dtype=float)
        s_ev = float(log.ego[step][0])
        rear = tvs[:, S] - half_tv[: len(tvs)] + BESIDE_MARGIN
        front = tvs[:, S] + half_tv[: len(tvs)]
        lane = lane_indices(log.ego[step][1], *log.road)
        beside_lane = np.abs(lane_indices(tvs[:, D], *log.road) - lane) == 1
        return beside_lane, rear - (s_ev + half_ev), front - (s_ev - half_ev)

    lane_j, rear_j, front_j = state(j)
    lane_k, rear_k, _ = state(k)
    was_beside = lane_j & (rear_j <= 0) & (front_j > 0)
    return [int(i) for i in np.flatnonzero(was_beside & lane_k & (rear_k > 0))]


def out_of_bounds(log: Any, k: int, j: int) -> list[list[Any]]:
    """TVs within :data:`NEAR` of the EV at step k whose motion from step j to k left the
    bounds the planner was given: per TV and bound, [gap [m], bound, the farthest value]."""
    if not log.tv_bounds:
        return []
    n = min(len(tvs) for tvs in log.tvs[j : k + 1])
    tvs = np.array([np.asarray(rows, dtype=float)[:n] for rows in log.tvs[j : k + 1]])  # (steps, TVs, 4)
    motion = {"accel": np.diff(tvs[:, :, V_S], axis=0) / log.dt,
              "lateral_accel": np.diff(tvs[:, :, V_D], axis=0) / log.dt, "lateral_speed": tvs[1:, :, V_D]}  # fmt: skip
    gaps = tvs[-1, :, S] - float(log.ego[k][0])
    found = []
    for i in np.flatnonzero(np.abs(gaps) <= NEAR):
        for name, values in motion.items():
            low, high = log.tv_bounds[name]
            past = np.maximum(low - values[:, i], values[:, i] - high)
            if past.max() > TOLERANCE:
                found.append([round(float(gaps[i]), 1), name, round(float(values[int(np.argmax(past)), i]), 2)])
    return found


def analyse(log: Any, k: int, j: int) -> dict[str, Any]:
    """What the failsafe said at lost step k (last certified step j) and what the traffic did."""
    speed = float(log.ego[k][4])
    refusal = str(log.steps[k].get("failsafe_refusal", ""))
    every = refusal.split("; in lane: ")[0]
    ahead, outside = pulled_ahead(log, k, j), out_of_bounds(log, k, j)
    # the first cause (in CAUSES' order) whose sign is there, else "other"
    signs = (speed < CRAWL and "terminal set" in every, bool(ahead), bool(outside))
    cause = next((c for c, seen in zip(CAUSES[:-1], signs, strict=True) if seen), CAUSES[-1])
    tvs = np.asarray(log.tvs[k], dtype=float)
    return {
        "step": k,
        "steps_since_certified": k - j,
        "speed": round(speed, 2),
        "applied": log.applied[k],
        "cause": cause,
        "refusal": refusal,
        "pulled_ahead": [[round(float(tvs[i, S] - log.ego[k][0]), 1), round(float(tvs[i, V_S]), 1)] for i in ahead],
        "out_of_bounds": outside,
    }


def markdown(found: Sequence[dict[str, Any]], run: Path, episodes: int) -> str:
    counts = Counter(f["cause"] for f in found)
    lines = [f"# Why the certificate was lost: `{run.name}`", "",
             f"{len(found)} steps in {episodes} episodes that lost the failsafe certificate after it was held, "
             "each re-driven from its seed (`python scripts/certificate_lost_causes.py`): the EV's speed, "
             "the steps since the last certified one (more than 1: the loss goes on), the failsafe's reason "
             "for refusing its stored sequence (`failsafe_refusal`) and the TVs that were beside the EV at "
             "the last certified step and are ahead of its front now (gap [m], speed [m/s]), and the TVs "
             f"within {NEAR:g} m that left the bounds the planner was given since then (gap [m], the bound, "
             "the farthest value [m/s^2 or m/s]).",
             "", "| cause | steps | episodes | EV speed [m/s] |", "|---|---|---|---|"]  # fmt: skip
    for cause in CAUSES:
        of = [f for f in found if f["cause"] == cause]
        speeds = f"{min(f['speed'] for f in of):.2f}-{max(f['speed'] for f in of):.2f}" if of else "-"
        episodes_of = len({(f["scenario"], f["agent"], f["seed"]) for f in of})
        lines.append(f"| {cause} | {counts.get(cause, 0)} | {episodes_of} | {speeds} |")
    onsets = [f for f in found if f["steps_since_certified"] == 1]
    lines += ["", f"The {len(onsets)} losses' first steps (since certified: 1) by the bound a TV within {NEAR:g} m "
              "left (one step may count under several):", "", "| bound | first steps |", "|---|---|"]  # fmt: skip
    for name in TV_BOUNDS:
        lines.append(f"| {name} | {sum(any(o[1] == name for o in f.get('out_of_bounds', [])) for f in onsets)} |")
    lines += ["", "| scenario | agent | seed | step | since certified | EV speed [m/s] | applied | cause | "
              "TVs pulled ahead | TVs out of bounds | the failsafe's reason |", "|---" * 11 + "|"]  # fmt: skip
    for f in found:
        ahead = ", ".join(f"{g:g} m, {v:g}" for g, v in f["pulled_ahead"]) or "-"
        outside = ", ".join(f"{g:g} m, {name} {v:g}" for g, name, v in f.get("out_of_bounds", [])) or "-"
        refusal = f["refusal"] or "-"
        lines.append(f"| {f['scenario']} | {f['agent']} | {f['seed']} | {f['step']} | {f['steps_since_certified']} "
                     f"| {f['speed']:.2f} | {f['applied']} | {f['cause']} | {ahead} | {outside} "
                     f"| {refusal} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a benchmark output folder (with episodes.csv or episodes.csv.gz)")
    parser.add_argument("--agent", action="append", help="only this agent (repeatable; default every agent)")
    parser.add_argument("--markdown", type=Path, required=True)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    rows = benchmark.read_run(args.run)
    if not rows:
        parser.error(f"{args.run} holds no episodes.csv or episodes.csv.gz with episodes")
    if rows and "certificate_lost_steps" not in rows[0]:
        parser.error(f"{args.run}'s episodes have no certificate_lost_steps column (a run from before the metric)")
    chosen = [r for r in rows if r.get("status") == "ok" and number(r, "certificate_lost_steps") > 0
              and (not args.agent or r["agent"] in args.agent)]  # fmt: skip
    found = []
    for row in chosen:
        job = benchmark.Job(row["scenario"], row["agent"], int(row["episode"]), int(row["seed"]),
                            benchmark.absolute_model(row["agent"]))  # fmt: skip
        log = benchmark.episode_log(job)
        steps = lost_steps(log)
        expected = int(number(row, "certificate_lost_steps"))
        if len(steps) != expected:
            where = recorded_at(args.run)
            raise SystemExit(f"error: {row['scenario']} {row['agent']} seed {row['seed']} replayed "
                             f"{len(steps)} lost steps, the run recorded {expected}{where}")  # fmt: skip
        for k, j in steps:
            found.append({"scenario": row["scenario"].removeprefix("family:"), "agent": row["agent"],
                          "seed": int(row["seed"]), **analyse(log, k, j)})  # fmt: skip
        print(f"{row['scenario']} {row['agent']} {row['seed']}: {len(steps)} steps", flush=True)
    write_text_atomic(args.markdown, markdown(found, args.run, len(chosen)))
    if args.json:
        write_text_atomic(args.json, json.dumps(found, indent=2) + "\n")
    print(args.markdown.read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
