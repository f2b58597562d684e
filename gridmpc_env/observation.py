"""The Dict observation in physical road-frame units (docs/architecture.md, Environment)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from gymnasium import spaces

from gridmpc_env.config import EnvConfig
from gridmpc_env.grid import GridWindow, combine_tvs, footprint_occupancy, window_around, window_shape
from gridmpc_env.road import RoadGeometry
from gridmpc_env.vehicles import RoadFrameVehicle, TargetVehicle

EGO_FEATURES = ("s", "d", "v_s", "v_d", "speed", "heading")
"""Columns of ``obs['ego']``: position [m], road-frame velocity [m/s], speed [m/s], phi [rad]."""
TV_FEATURES = ("presence", "s", "v_s", "d", "v_d", "length", "width", "p_lk", "p_lc", "lc_d")
"""Columns of ``obs['tvs']``; row i is TV i (zeros when absent or out of range). ``lc_d`` is
the centre d of the lane the LC maneuver leads to [m] (the maneuver set the EV is told)."""
TV_COLUMN = {name: i for i, name in enumerate(TV_FEATURES)}
"""Column of each TV feature in ``obs['tvs']``: the one index map every reader of TV rows uses."""


def validate_observation(obs: object, space: spaces.Dict, keys: Sequence[str] | None = None) -> None:
    """Raise a ValueError naming the key if ``obs`` lacks one of ``keys`` (default: every key
    of ``space``), has the wrong shape there, or holds NaN / inf: what an agent checks before
    it acts on an observation."""
    keys = list(space.spaces) if keys is None else keys
    if not isinstance(obs, dict):
        raise ValueError(f"observation must be a dict with keys {list(keys)}, got {type(obs).__name__}")
    for key in keys:
        if key not in obs:
            raise ValueError(f"observation lacks '{key}' (expected keys {sorted(space.spaces)})")
        shape = space[key].shape
        try:
            value = np.asarray(obs[key], dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"observation['{key}'] is not numeric: {type(obs[key]).__name__}") from None
        if value.shape != shape:
            raise ValueError(f"observation['{key}'] has shape {value.shape}, expected {shape}")
        if not np.all(np.isfinite(value)):
            raise ValueError(f"observation['{key}'] holds NaN or inf")


class ObservationBuilder:
    """Builds the observation space and observations of one env configuration."""

    def __init__(self, config: EnvConfig, geometry: RoadGeometry) -> None:
        self.config = config
        self.geometry = geometry
        self.grid = config.observation.grid
        self.max_tvs = config.observation.max_tvs
        self.grid_shape = window_shape(self.grid, geometry.width)
        obs_std = np.array(config.tv_model.observation_noise_std) if config.tv_model.observation_noise else np.zeros(4)
        self.obs_noise_std = obs_std
        """The modelled measurement noise std (the occupancy channel's blur)."""
        self.draw_std = obs_std * config.tv_behaviour.observation_violation
        """The std the measurement noise is drawn with (beyond the model under stress)."""
        self.draw_bound = config.tv_model.noise_truncation * self.draw_std

    def space(self) -> spaces.Dict:
        span = self.geometry.length + self.grid.range_front + self.grid.range_back
        width = self.geometry.width
        ego_low = np.array([-span, -width, -100.0, -100.0, 0.0, -np.pi], dtype=np.float32)
        ego_high = np.array([span, 2 * width, 100.0, 100.0, 100.0, np.pi], dtype=np.float32)
        tv_low = np.array([0.0, -span, -100.0, -width, -100.0, 0.0, 0.0, 0.0, 0.0, 0.0], dtype=np.float32)
        tv_high = np.array([1.0, span, 100.0, 2 * width, 100.0, 50.0, 10.0, 1.0, 1.0, width], dtype=np.float32)
        boxes: dict[str, spaces.Space] = {
            "ego": spaces.Box(ego_low, ego_high, dtype=np.float32),
            "tvs": spaces.Box(
                np.tile(tv_low, (self.max_tvs, 1)), np.tile(tv_high, (self.max_tvs, 1)), dtype=np.float32
            ),
        }
        if self.config.observation.occupancy:
            boxes["occupancy"] = spaces.Box(0.0, 1.0, shape=self.grid_shape, dtype=np.float32)
        return spaces.Dict(boxes)

    def measure(self, tvs: Sequence[TargetVehicle], rng: np.random.Generator) -> np.ndarray:
        """Observed TV states [s, v_s, d, v_d], shape (n, 4), with bounded noise if enabled (eq. 3.15)."""
        states = np.array([tv.state for tv in tvs]).reshape(len(tvs), 4)
        std, bound = self.draw_std, self.draw_bound
        if not std.any():
            return states
        noise = rng.standard_normal(states.shape) * std
        bad = np.abs(noise) > bound
        while bad.any():  # truncate by redrawing, like the process noise
            noise[bad] = (rng.standard_normal(states.shape) * std)[bad]
            bad = np.abs(noise) > bound
        return states + noise

    def in_range(self, ego: RoadFrameVehicle, measured: np.ndarray) -> np.ndarray:
        """Mask of TVs inside the detection range [s_ev - back, s_ev + front]."""
        ds = measured[:, 0] - ego.s
        return (ds >= -self.grid.range_back) & (ds <= self.grid.range_front)

    def observe(
        self, ego: RoadFrameVehicle, tvs: Sequence[TargetVehicle], measured: np.ndarray
    ) -> tuple[dict[str, np.ndarray], GridWindow]:
        """Observation dict and the occupancy window it was built on."""
        v_s, v_d = ego.road_velocity()
        ego_vec = np.array([ego.s, ego.d, v_s, v_d, np.hypot(v_s, v_d), ego.heading_error], dtype=np.float32)
        table = np.zeros((self.max_tvs, len(TV_FEATURES)), dtype=np.float32)
        visible = self.in_range(ego, measured)
        for tv, state, seen in zip(tvs, measured, visible, strict=False):
            if seen:
                s, vs, d, vd = state
                lc_d = self.geometry.lane_centre(tv.lc_lane)
                table[tv.index] = (1.0, s, vs, d, vd, tv.LENGTH, tv.WIDTH, tv.config.told_p_lk, tv.config.p_lc, lc_d)
        window = window_around(ego.s, self.grid, self.geometry.width)
        if not self.config.observation.occupancy:
            return {"ego": ego_vec, "tvs": table}, window
        return {"ego": ego_vec, "tvs": table, "occupancy": self.occupancy(window, table)}, window

    def occupancy(self, window: GridWindow, table: np.ndarray) -> np.ndarray:
        """POG at the current step (h = 0): every maneuver predicts the same position, so the
        maneuver weights sum to one; the spread is the measurement-noise std (Sigma_0)."""
        present = table[:, 0] > 0
        if not present.any():
            return np.zeros(window.shape, dtype=np.float32)
        rows = table[present].astype(float)
        per_tv = footprint_occupancy(
            window, rows[:, 1], rows[:, 3], self.obs_noise_std[0], self.obs_noise_std[2], rows[:, 5], rows[:, 6]
        )
        return combine_tvs(per_tv).astype(np.float32)
