"""Observation wrapper for RL: a normalized, compact view of the Dict observation.

The Dict observation is in physical units for the planner. Neural policies want
features of order one, relative to the EV: this wrapper provides them either as one
flat Box (for SB3's ``MlpPolicy``) or as a Dict of two Boxes (``MultiInputPolicy``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gridmpc_env.env import unwrap
from gridmpc_env.observation import TV_COLUMN

FEATURE_CLIP = 5.0
"""Normalized features are clipped to +-FEATURE_CLIP [-]."""
CURVATURE_SCALE = 0.004
"""Curvature normalization [1/m]: the largest curvature of our scenario families."""
CURVATURE_PREVIEW = 60.0
"""The second curvature feature looks this far ahead of the EV [m] (2 s at 30 m/s)."""
EGO_RL_FEATURES = 6


class RLObservation(gym.ObservationWrapper[Any, np.ndarray, dict[str, np.ndarray]]):
    """Relative, normalized features; optionally a max-pooled occupancy grid.

    Vehicle features: EV [v_s / v_ref - 1, v_d, d offset from road centre / half width,
    heading / 0.1 rad, road curvature at the EV and CURVATURE_PREVIEW ahead / CURVATURE_SCALE]
    (a steering policy must see the curve coming); per TV slot [presence, ds / range_front, dv_s / 10, dd / lane_width,
    v_d, p_lc] (absent slots are zero).

    Args:
        env: a ``gridmpc-highway-v0`` env (possibly wrapped).
        occupancy_pool: pool the occupancy window by (cells along s, cells along d) and
            append it; ``None`` leaves the grid out.
        as_dict: return ``{"vehicles": Box, "occupancy": Box}`` instead of one flat Box.
    """

    def __init__(self, env: gym.Env, occupancy_pool: tuple[int, int] | None = None, as_dict: bool = False) -> None:
        super().__init__(env)
        base = unwrap(env)
        self._v_ref = base.config.ego.reference_speed
        self._half_width = base.geometry.width / 2
        self._lane_width = base.geometry.lane_width
        self._range = base.config.observation.grid.range_front
        self._max_tvs = base.config.observation.max_tvs
        self._curvature = base.geometry.curvature
        self.pool = occupancy_pool
        self.as_dict = as_dict
        n_vehicle = EGO_RL_FEATURES + 6 * self._max_tvs
        box = spaces.Box(-FEATURE_CLIP, FEATURE_CLIP, shape=(n_vehicle,), dtype=np.float32)
        if occupancy_pool is None:
            if as_dict:
                raise ValueError("as_dict=True needs occupancy_pool (the Dict holds the pooled grid)")
            self.observation_space = box
            return
        if not base.config.observation.occupancy:
            raise ValueError("occupancy_pool needs the env's occupancy channel: observation.occupancy is off")
        n_s, n_d = base.observer.grid_shape
        ps, pd = occupancy_pool
        if ps < 1 or pd < 1:
            raise ValueError(f"occupancy_pool must be positive, got {occupancy_pool}")
        self._pooled_shape = (-(-n_s // ps), -(-n_d // pd))
        grid = spaces.Box(0.0, 1.0, shape=self._pooled_shape, dtype=np.float32)
        if as_dict:
            self.observation_space = spaces.Dict({"vehicles": box, "occupancy": grid})
        else:
            flat = int(np.prod(self._pooled_shape))
            low = np.concatenate([box.low, np.zeros(flat, np.float32)])
            high = np.concatenate([box.high, np.ones(flat, np.float32)])
            self.observation_space = spaces.Box(low, high, dtype=np.float32)

    def vehicle_features(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        s, d, v_s, v_d, _, heading = obs["ego"].astype(float)
        curvature = [float(self._curvature(s)), float(self._curvature(s + CURVATURE_PREVIEW))]
        ego = [v_s / self._v_ref - 1.0, v_d, (d - self._half_width) / self._half_width, heading / 0.1]
        ego += [k / CURVATURE_SCALE for k in curvature]
        tvs = obs["tvs"].astype(float)
        present = tvs[:, TV_COLUMN["presence"]]
        rel = np.stack(
            [
                present,
                present * (tvs[:, TV_COLUMN["s"]] - s) / self._range,
                present * (tvs[:, TV_COLUMN["v_s"]] - v_s) / 10.0,
                present * (tvs[:, TV_COLUMN["d"]] - d) / self._lane_width,
                present * tvs[:, TV_COLUMN["v_d"]],
                present * tvs[:, TV_COLUMN["p_lc"]],
            ],
            axis=1,
        )
        features = np.concatenate([ego, rel.ravel()])
        return np.clip(features, -FEATURE_CLIP, FEATURE_CLIP).astype(np.float32)

    def pooled_occupancy(self, occupancy: np.ndarray) -> np.ndarray:
        assert self.pool is not None
        ps, pd = self.pool
        n_s, n_d = self._pooled_shape
        padded = np.zeros((n_s * ps, n_d * pd), dtype=np.float32)
        padded[: occupancy.shape[0], : occupancy.shape[1]] = occupancy
        return padded.reshape(n_s, ps, n_d, pd).max(axis=(1, 3))

    def observation(self, observation: dict[str, np.ndarray]) -> Any:
        vehicles = self.vehicle_features(observation)
        if self.pool is None:
            return vehicles
        grid = self.pooled_occupancy(observation["occupancy"])
        if self.as_dict:
            return {"vehicles": vehicles, "occupancy": grid}
        return np.concatenate([vehicles, grid.ravel()])


ROAD_NEAREST = 8
"""TVs the road observation describes: the nearest, by gap along the road plus two metres
per metre across it (a car beside counts before one far ahead in the lane)."""
ROAD_EGO_FEATURES = 8
ROAD_TV_FEATURES = 6


class RoadObservation(gym.ObservationWrapper[Any, np.ndarray, dict[str, np.ndarray]]):
    """Normalized features that do not depend on the road: the same length and meaning on
    2, 3 or 4 lanes, straight or curved, in our traffic or highway-env's.

    EV [v_s / v_ref - 1, v_d, heading / 0.1 rad, offset from its lane's centre / lane width,
    lanes to its left / 2 and to its right / 2 (capped at 2: a third lane over does not
    change the next move), road curvature at the EV and CURVATURE_PREVIEW ahead /
    CURVATURE_SCALE]; then the ROAD_NEAREST nearest TVs, nearest first, each [presence,
    ds / detection range, dv_s / 10 m/s, dd / lane width, v_d, p_LC] (absent: zeros).
    Lane-relative positions replace the road-absolute d of :class:`RLObservation`, the
    nearest TVs its fixed observation slots.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        unwrap(env)  # a gridmpc env underneath (read anew per step: a FamilyMixture rebuilds it)
        n = ROAD_EGO_FEATURES + ROAD_TV_FEATURES * ROAD_NEAREST
        self.observation_space = spaces.Box(-FEATURE_CLIP, FEATURE_CLIP, shape=(n,), dtype=np.float32)

    def observation(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        base = unwrap(self.env)
        geometry, lane_width = base.geometry, base.geometry.lane_width
        v_ref, detection = base.config.ego.reference_speed, base.config.observation.grid.range_front
        s, d, v_s, v_d, _, heading = observation["ego"].astype(float)
        lane = int(geometry.lane_index(d))
        centre = float(geometry.lane_centre(lane))
        left, right = geometry.lanes - 1 - lane, lane  # d grows to the left
        ego = [v_s / v_ref - 1.0, v_d, heading / 0.1, (d - centre) / lane_width,
               min(left, 2) / 2.0, min(right, 2) / 2.0,
               float(geometry.curvature(s)) / CURVATURE_SCALE,
               float(geometry.curvature(s + CURVATURE_PREVIEW)) / CURVATURE_SCALE]  # fmt: skip
        tvs = observation["tvs"].astype(float)
        tvs = tvs[tvs[:, TV_COLUMN["presence"]] > 0]
        ds, dd = tvs[:, TV_COLUMN["s"]] - s, tvs[:, TV_COLUMN["d"]] - d
        nearest = np.argsort(np.abs(ds) + 2.0 * np.abs(dd), kind="stable")[:ROAD_NEAREST]
        rows = np.zeros((ROAD_NEAREST, ROAD_TV_FEATURES))
        for k, i in enumerate(nearest):
            rows[k] = [1.0, ds[i] / detection, (tvs[i, TV_COLUMN["v_s"]] - v_s) / 10.0, dd[i] / lane_width,
                       tvs[i, TV_COLUMN["v_d"]], tvs[i, TV_COLUMN["p_lc"]]]  # fmt: skip
        features = np.concatenate([ego, rows.ravel()])
        return np.clip(features, -FEATURE_CLIP, FEATURE_CLIP).astype(np.float32)


OBSERVATIONS = {"slots": RLObservation, "road": RoadObservation}
"""The RL observations by name: ``slots`` (one per observation slot, the road's lanes in
its d; the committed baselines') and ``road`` (the same on any road)."""


def rl_observation(env: gym.Env, kind: str = "slots") -> gym.ObservationWrapper:
    """``env`` behind the RL observation ``kind`` (:data:`OBSERVATIONS`)."""
    if kind not in OBSERVATIONS:
        raise ValueError(f"unknown RL observation '{kind}' (available: {', '.join(OBSERVATIONS)})")
    return OBSERVATIONS[kind](env)
