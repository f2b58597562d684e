"""Safety campaign: the ``safety`` suite (SMPC alone and SMPC + FMPC on seeded episodes of
the ``safety`` family), reported per part of the family.

Per agent and per road kind (straight / curved), lane count and EV model: episodes,
collisions, road departures, near misses (min bumper gap below NEAR_GAP or min TTC
below NEAR_TTC), episodes with failsafe activations, SMPC and FMPC feasibility, and
recursive-feasibility invariant violations (SMPC + FMPC steps with no certified
failsafe). Writes the runner's files plus ``campaign.md`` / ``campaign.json``.

Usage: ``python scripts/safety_campaign.py [--episodes 1000] [--workers 2] --out results/safety``
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents import benchmark
from agents.atomic import write_text_atomic

NEAR_GAP = 2.0
"""Near miss: smallest bumper gap to a laterally overlapping TV below this [m]."""
NEAR_TTC = 1.5
"""Near miss: smallest time-to-collision below this [s]."""


def _num(row: dict[str, Any], key: str) -> float:
    value = row.get(key, "")
    return float(value) if value not in ("", None) else math.nan


def group_of(row: dict[str, Any]) -> str:
    road = "curved" if abs(_num(row, "curvature")) > 0 else "straight"
    return f"{road}, {row['lanes']} lanes, {row['ego_model']}"


def tally(rows: Sequence[dict[str, Any]]) -> dict[str, float]:
    ok = [r for r in rows if r["status"] == "ok"]
    mean = lambda key: sum(_num(r, key) for r in ok) / len(ok) if ok else math.nan  # noqa: E731
    fmpc = [_num(r, "fmpc_feasible_rate") for r in ok if math.isfinite(_num(r, "fmpc_feasible_rate"))]
    invariant = [_num(r, "invariant_violations") for r in ok if math.isfinite(_num(r, "invariant_violations"))]
    return {
        "episodes": len(rows),
        "errors": len(rows) - len(ok),
        "collisions": sum(_num(r, "collision") > 0 for r in ok),
        "from_behind": sum(_num(r, "rear_collision") > 0 for r in ok),
        "offroad": sum(_num(r, "offroad") > 0 for r in ok),
        "near_misses": sum(_num(r, "min_gap") < NEAR_GAP or _num(r, "min_ttc") < NEAR_TTC for r in ok),
        "failsafe_episodes": sum(_num(r, "failsafe_rate") > 0 for r in ok),
        "failsafe_rate": mean("failsafe_rate"),
        "smpc_feasible_rate": mean("smpc_feasible_rate"),
        "fmpc_feasible_rate": sum(fmpc) / len(fmpc) if fmpc else math.nan,
        "invariant_violations": sum(invariant) if invariant else math.nan,
        "mean_speed": mean("mean_speed"),
    }


def report(rows: Sequence[dict[str, Any]]) -> tuple[str, dict[str, Any]]:
    table: dict[str, Any] = {}
    for agent in sorted({r["agent"] for r in rows}):
        mine = [r for r in rows if r["agent"] == agent]
        table[agent] = {"all": tally(mine)}
        for group in sorted({group_of(r) for r in mine}):
            table[agent][group] = tally([r for r in mine if group_of(r) == group])
    cols = ("episodes", "collisions", "from_behind", "offroad", "near_misses", "failsafe_episodes",
            "smpc_feasible_rate", "fmpc_feasible_rate", "invariant_violations", "mean_speed")  # fmt: skip
    lines = ["| agent | part of the family | " + " | ".join(cols) + " |", "|---|---|" + "---|" * len(cols)]
    for agent, groups in table.items():
        for group, t in groups.items():
            cells = [f"{t[c]:.3f}" if isinstance(t[c], float) else str(t[c]) for c in cols]
            name = f"**{group}**" if group == "all" else group
            lines.append(f"| {agent} | {name} | " + " | ".join(cells).replace("nan", "-") + " |")
    legend = ("from_behind: collisions in which a faster TV from behind ran into the EV. "
              f"Near miss: min bumper gap < {NEAR_GAP} m or min TTC < {NEAR_TTC} s. Rates are means over "
              "episodes of per-step fractions; invariant violations count SMPC + FMPC steps without a "
              "certified failsafe.")  # fmt: skip
    return legend + "\n\n" + "\n".join(lines) + "\n", table


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, help="episodes per agent (the suite's 1000 by default)")
    parser.add_argument("--workers", type=int, help="parallel episodes (the suite's 2 by default)")
    parser.add_argument("--suite", default="safety", help="the suite to run (default: safety)")
    parser.add_argument("--out", default="results/safety")
    args = parser.parse_args(argv)
    extra = [f"--{k}={v}" for k, v in (("episodes", args.episodes), ("workers", args.workers)) if v is not None]
    code = benchmark.main(["--suite", args.suite, "--out", args.out, "--no-plots", *extra])
    if code != 0:
        return code
    out = Path(args.out)
    text, table = report(benchmark.read_rows(out / "episodes.csv"))
    write_text_atomic(out / "campaign.md", text)
    write_text_atomic(out / "campaign.json", json.dumps(table, indent=2))
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
