"""Why an agent was hit from behind: every ``from_behind`` collision of a run, re-driven
from its seed (episodes are deterministic), with what the EV did before it and what it
braked for.

Per collision: the EV's last slow-down (going back from the contact while its speed did
not rise, at most :data:`WINDOW`), its speed before it and at the contact and its hardest
applied deceleration in it; at the contact, the EV's lane, the nearest car ahead in it,
slow cars (below :data:`SLOW`) in the lanes beside it from 10 m behind to :data:`AHEAD`
ahead, and the speed of the car that hit it. Each collision gets one of these causes:

- ``slow car ahead``: the nearest car ahead in the EV's lane is slow (below :data:`SLOW`)
  or slower than the EV was before its slow-down by more than :data:`SLOWER`;
- ``stopped car beside``: not that, but a slow car in a lane beside the EV (whose worst
  case, a lane change at any speed, reaches into the EV's lane);
- ``other``: neither.

Usage: ``python scripts/rear_end_causes.py RUN_DIR [--agent smpc_fmpc] [--limit N]
--markdown FILE.md [--json FILE.json]`` (RUN_DIR holds an ``episodes.csv``; ``--limit``
re-drives N collisions spread evenly over the run's order, which is scenario by scenario).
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
from gridmpc_env.road import lane_indices

WINDOW = 15.0
"""How far before the contact the EV's last slow-down is looked for [s]."""
RISE = 0.05
"""A rise of the EV's speed between two steps smaller than this does not end a slow-down [m/s]."""
SLOW = 5.0
"""A car beside this slow counts as stopped or crawling [m/s]."""
AHEAD = 80.0
"""How far ahead of the EV cars count [m]."""
SLOWER = 5.0
"""A car ahead slower than the EV by more than this is a reason to brake [m/s]."""
CAUSES = ("slow car ahead", "stopped car beside", "other")

# EpisodeLog.tvs rows: the TVs' true states [s, v_s, d, v_d]; obs['ego'] rows: s, d, v_s, v_d, speed, heading
S, V_S, D = 0, 1, 2


def analyse(log: Any) -> dict[str, Any]:
    """What the EV did before its contact in ``log`` and what, at the contact, it may have
    stopped for."""
    dt = log.dt
    ego = np.array(log.ego)
    n = len(ego)
    start = n - 1
    while start > max(0, n - 1 - round(WINDOW / dt)) and ego[start - 1, 4] > ego[start, 4] - RISE:
        start -= 1
    while start < n - 1 and ego[start + 1, 4] >= ego[start, 4]:
        start += 1  # from the last step before the speed fell
    s, d, speed = float(ego[-1, 0]), float(ego[-1, 1]), float(ego[-1, 4])
    lane = int(lane_indices(d, *log.road))
    tvs = np.asarray(log.tvs[-1])
    tv_lanes = lane_indices(tvs[:, D], *log.road)
    gaps = tvs[:, S] - s
    ahead = (tv_lanes == lane) & (gaps > 0) & (gaps < AHEAD)
    beside = (np.abs(tv_lanes - lane) == 1) & (gaps > -10.0) & (gaps < AHEAD) & (tvs[:, V_S] < SLOW)
    nearest = int(np.flatnonzero(ahead)[np.argmin(gaps[ahead])]) if ahead.any() else None
    before = float(ego[start, 4])
    slow_ahead = nearest is not None and (tvs[nearest, V_S] < SLOW or tvs[nearest, V_S] < before - SLOWER)
    if slow_ahead:
        cause = "slow car ahead"
    elif beside.any():
        cause = "stopped car beside"
    else:
        cause = "other"
    hitter = int(log.contact["tv"])
    return {
        "cause": cause,
        "lane": lane,
        "time": float(log.contact["time"]),
        "slow_down_from": round((n - 1 - start) * dt, 1),
        "speed_before": before,
        "speed_at_contact": speed,
        "hardest_braking": float(-min(u[0] for u in log.inputs[start:])),
        "ahead": None if nearest is None else [round(float(gaps[nearest]), 1), round(float(tvs[nearest, V_S]), 1)],
        "beside": [[round(float(gaps[i]), 1), round(float(tvs[i, V_S]), 1), int(tv_lanes[i])]
                   for i in np.flatnonzero(beside)],
        "hitter_speed": float(tvs[hitter, V_S]),
    }  # fmt: skip


def collisions(rows: Sequence[dict[str, Any]], agent: str) -> list[dict[str, Any]]:
    return [r for r in rows if r["agent"] == agent and r.get("status") == "ok" and number(r, "collision") > 0
            and r.get("collision_kind") == "from_behind"]  # fmt: skip


def markdown(found: Sequence[dict[str, Any]], agent: str, total: int) -> str:
    counts = Counter(f["cause"] for f in found)
    lines = [f"# Why {agent} was hit from behind", "",
             f"{len(found)} of the run's {total} from-behind collisions of `{agent}`, each re-driven from its seed "
             "(`python scripts/rear_end_causes.py`): the EV's last slow-down; at the contact its lane, "
             "the nearest car ahead in it (gap [m], speed [m/s]) and slow cars in a lane beside it "
             f"(below {SLOW:g} m/s, from 10 m behind to {AHEAD:g} m ahead: gap, speed, lane).", "",
             "| cause | collisions |", "|---|---|", *(f"| {c} | {counts.get(c, 0)} |" for c in CAUSES), "",
             "| scenario | seed | EV | cause | lane | slow-down [s] | speed before -> at contact [m/s] | "
             "hardest braking [m/s^2] | car ahead | slow cars beside | hitter's speed [m/s] |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for f in found:
        ahead = "-" if f["ahead"] is None else f"{f['ahead'][0]:g} m, {f['ahead'][1]:g}"
        beside = ", ".join(f"{g:g} m, {v:g} (lane {lane})" for g, v, lane in f["beside"]) or "-"
        lines.append(f"| {f['scenario']} | {f['seed']} | {f['ego_model']} | {f['cause']} | {f['lane']} | "
                     f"{f['slow_down_from']:g} | {f['speed_before']:.1f} -> {f['speed_at_contact']:.1f} | "
                     f"{f['hardest_braking']:.1f} | {ahead} | {beside} | {f['hitter_speed']:.1f} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a benchmark output folder (with episodes.csv)")
    parser.add_argument("--agent", default="smpc_fmpc")
    parser.add_argument(
        "--limit", type=int, default=0, help="re-drive this many collisions, spread evenly over the run (0: all)"
    )
    parser.add_argument("--markdown", type=Path, required=True)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    rows = benchmark.read_rows(args.run / "episodes.csv")
    if not rows:
        parser.error(f"{args.run / 'episodes.csv'} holds no episodes")
    chosen = collisions(rows, args.agent)
    total = len(chosen)
    if 0 < args.limit < total:  # spread evenly over the run, so that every scenario keeps its share
        chosen = [chosen[i] for i in np.unique(np.linspace(0, total - 1, args.limit).round().astype(int))]
    found = []
    for row in chosen:
        job = benchmark.Job(row["scenario"], args.agent, int(row["episode"]), int(row["seed"]),
                            benchmark.absolute_model(args.agent))  # fmt: skip
        log = benchmark.episode_log(job)
        if log.contact is None or log.contact["kind"] != "from_behind":
            raise SystemExit(f"error: {row['scenario']} seed {row['seed']} did not replay its collision")
        found.append({"scenario": row["scenario"].removeprefix("family:"), "seed": int(row["seed"]),
                      "ego_model": row.get("ego_model", ""), **analyse(log)})  # fmt: skip
    write_text_atomic(args.markdown, markdown(found, args.agent, total))
    if args.json:
        write_text_atomic(args.json, json.dumps(found, indent=2) + "\n")
    print(args.markdown.read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
