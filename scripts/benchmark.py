"""Benchmark runner (thin wrapper of ``gridmpc-bench``)."""

from agents.benchmark import main

if __name__ == "__main__":
    raise SystemExit(main())
