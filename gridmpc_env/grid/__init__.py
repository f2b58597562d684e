"""Occupancy-grid mathematics shared by the env's observation and the planner (thesis ch. 3)."""

from gridmpc_env.grid.geometry import GridWindow, localize, window_around, window_shape
from gridmpc_env.grid.occupancy import combine_tvs, footprint_occupancy, interval_mass
from gridmpc_env.grid.settings import GridSettings

__all__ = [
    "GridSettings",
    "GridWindow",
    "combine_tvs",
    "footprint_occupancy",
    "interval_mass",
    "localize",
    "window_around",
    "window_shape",
]
