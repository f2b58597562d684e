"""What the thesis presets' assumption buys: SMPC + FMPC on the three thesis presets as they
are (``tv_model.lane_changes: announced``, thesis Assumption 5: a TV changes lanes only by
the maneuver it announces) and with ``lane_changes: any`` (every other scenario's default:
a TV ahead may cut in within its lateral bounds), judged by the safety monitor, which
always lets every TV change lanes within its bounds.

Writes a Markdown table: per preset and assumption, the episodes the monitor flags, their
violation steps, collisions, mean speed and whether the EV overtook (its centre in the
left lane at some step).

Usage: ``python scripts/thesis_lane_changes.py --episodes 5 --out docs/results/thesis_lane_changes.md``
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from agents.atomic import write_text_atomic
from agents.episode import run_episode

PRESETS = ("thesis_linear_lk", "thesis_bicycle_lc", "thesis_curved_two_tv")
LANE_WIDTH = 3.5
"""The presets' lane width [m]: a centre above it is in the left lane."""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=5, help="episodes (seeds 0..) per preset and assumption")
    parser.add_argument("--out", type=Path, required=True, help="Markdown file to write")
    args = parser.parse_args(argv)
    lines = ["| preset | TV lane changes | episodes | flagged | violation steps | collisions | mean speed [m/s] "
             "| overtook |", "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for preset in PRESETS:
        for mode in ("announced", "any"):
            overrides = None if mode == "announced" else {"tv_model": {"lane_changes": "any"}}
            logs = [run_episode(preset, "smpc_fmpc", seed, env_config=overrides) for seed in range(args.episodes)]
            steps = [sum(not m.safe for m in log.monitor) for log in logs]
            speed = float(np.mean([np.mean([e[2] for e in log.ego]) for log in logs]))
            overtook = sum(max(e[1] for e in log.ego) > LANE_WIDTH for log in logs)
            lines.append(f"| `{preset}` | {mode}{' (as the preset)' if mode == 'announced' else ''} | {len(logs)} | "
                         f"{sum(s > 0 for s in steps)} | {sum(steps)} | {sum(bool(log.crashed) for log in logs)} | "
                         f"{speed:.2f} | {overtook} of {len(logs)} |")  # fmt: skip
    head = (f"# The thesis presets' lane-change assumption\n\nWritten by `python scripts/thesis_lane_changes.py "
            f"--episodes {args.episodes}`: SMPC + FMPC, seeds 0-{args.episodes - 1}.\n\n")  # fmt: skip
    text = head + "\n".join(lines) + "\n"
    write_text_atomic(args.out, text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
