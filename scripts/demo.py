"""Thesis scenarios with the planners and their figures (thin wrapper of ``gridmpc-demo``)."""

from agents.demo import main

if __name__ == "__main__":
    raise SystemExit(main())
