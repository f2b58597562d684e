"""Env steps/s next to highway-fast-v0 (thin wrapper of ``gridmpc-env-bench``)."""

from gridmpc_env.speed_benchmark import main

if __name__ == "__main__":
    raise SystemExit(main())
