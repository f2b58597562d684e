"""The README's results table, from a benchmark run's ``summary.json`` (never typed by hand).

Usage: ``python scripts/readme_table.py results/default [--agents smpc,smpc_fmpc,idm,ppo,sac] [--bold smpc_fmpc]``
prints the table ``gridmpc-bench report`` writes to ``results.md`` (:func:`agents.report.results_table`).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

from agents.report import results_table


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", help="a benchmark output folder (with summary.json)")
    parser.add_argument("--agents", help="comma-separated agent order (default: as in the run)")
    parser.add_argument("--bold", default="smpc_fmpc")
    args = parser.parse_args(argv)
    summary = json.loads((Path(args.run) / "summary.json").read_text())
    print(results_table(summary, args.agents.split(",") if args.agents else None, args.bold))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
