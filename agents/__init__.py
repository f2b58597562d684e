"""agents: the grid-based SMPC + FMPC planner and its baselines (DESIGN.md section 5)."""
