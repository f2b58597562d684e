"""Demo episode + frame strip of a preset (thin wrapper of ``gridmpc-demo``)."""

from gridmpc_env.demo import main

if __name__ == "__main__":
    raise SystemExit(main())
