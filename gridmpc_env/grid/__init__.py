"""Occupancy-grid mathematics shared by the env's observation and the planner (thesis ch. 3).

- :mod:`~gridmpc_env.grid.geometry`: localization (eq. 3.1-3.2), windows and per-step strips.
- :mod:`~gridmpc_env.grid.prediction`: TV means and covariances over the horizon (eq. 3.4-3.8).
- :mod:`~gridmpc_env.grid.occupancy`: POG per TV / maneuver / step, weighted (eq. 3.9-3.10), BOG (3.11).
- :mod:`~gridmpc_env.grid.worst_case`: reachable sets and the FMPC's grid (eq. 3.14-3.18).
- :mod:`~gridmpc_env.grid.bresenham` and :mod:`~gridmpc_env.grid.region`: admissible convex regions (3.4).
- :mod:`~gridmpc_env.grid.pipeline`: all of it for one planner step.
"""

from gridmpc_env.grid.geometry import GridStrips, GridWindow, localize, window_around, window_shape
from gridmpc_env.grid.occupancy import (
    binary_grid,
    combine_tvs,
    footprint_density_thesis,
    footprint_occupancy,
    interval_mass,
    per_tv_grids,
    probabilistic_grid,
)
from gridmpc_env.grid.prediction import MANEUVERS, TVPrediction, covariance_sequence, maneuver_references, predict_tvs
from gridmpc_env.grid.settings import GridSettings, RegionSettings

__all__ = [
    "MANEUVERS",
    "GridSettings",
    "GridStrips",
    "GridWindow",
    "RegionSettings",
    "TVPrediction",
    "binary_grid",
    "combine_tvs",
    "covariance_sequence",
    "footprint_density_thesis",
    "footprint_occupancy",
    "interval_mass",
    "localize",
    "maneuver_references",
    "per_tv_grids",
    "predict_tvs",
    "probabilistic_grid",
    "window_around",
    "window_shape",
]
