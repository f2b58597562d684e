"""Road geometry: the road frame (s, d) and its map to highway-env's world frame.

The road frame is the thesis' Frenet frame (2.1.3): s [m] is the arc length along the
right road edge, d [m] the lateral offset from it, positive to the left. The right
edge is straight up to ``curve_start`` and then an arc of constant curvature K [1/m]
(thesis 4.1.3). highway-env draws in a frame whose y axis points down the screen:
world = (X, -Y) for the mathematical frame (X, Y) used below, and its headings are
negated. Nothing outside this module needs to know that.
"""

from __future__ import annotations

import math

import numpy as np
from highway_env.road.lane import AbstractLane, CircularLane, LineType, StraightLane
from highway_env.road.road import RoadNetwork

from gridmpc_env.config import RoadConfig


def lane_indices(d: float | np.ndarray, lanes: int, lane_width: float) -> np.ndarray:
    """Index of the lane containing each lateral position ``d``, clipped to a road of
    ``lanes`` lanes of ``lane_width``: :meth:`RoadGeometry.lane_index`'s rule, elementwise, for
    readers of logs that hold the road as (lanes, lane width)."""
    return np.clip(np.floor(np.asarray(d, dtype=float) / lane_width), 0, lanes - 1).astype(int)


class RoadGeometry:
    """Frame conversions and lane bookkeeping of one road."""

    def __init__(self, config: RoadConfig) -> None:
        self.config = config
        self.lanes = config.lanes
        self.lane_width = config.lane_width
        self.width = config.width
        self.length = config.length
        self.curve_start = config.curve_start if config.curvature != 0.0 else config.length
        self.kappa = config.curvature

    # --- lanes -----------------------------------------------------------------
    def lane_centre(self, lane: int | np.ndarray) -> float | np.ndarray:
        """Lateral position d of the centre of lane ``lane`` (0 = rightmost) [m]."""
        return (lane + 0.5) * self.lane_width

    def lane_index(self, d: float) -> int:
        """Index of the lane containing lateral position ``d``, clipped to the road."""
        return int(min(max(np.floor(d / self.lane_width), 0), self.lanes - 1))  # scalar: the planner's hot path

    # --- curvature and heading ---------------------------------------------------
    def curvature(self, s: float | np.ndarray) -> float | np.ndarray:
        """Curvature K_r(s) of the right road edge [1/m] (eq. 2.7)."""
        if np.ndim(s) == 0:
            return self.kappa if float(s) >= self.curve_start else 0.0
        return np.where(np.asarray(s) >= self.curve_start, self.kappa, 0.0)

    def road_heading(self, s: float | np.ndarray) -> float | np.ndarray:
        """Heading of the road tangent at s in the mathematical frame [rad]."""
        return self.kappa * np.maximum(np.asarray(s, dtype=float) - self.curve_start, 0.0)

    # --- frame conversions -------------------------------------------------------
    def to_world(self, s: float | np.ndarray, d: float | np.ndarray) -> np.ndarray:
        """Mathematical world coordinates (X, Y) of road-frame points, shape (..., 2)."""
        s = np.asarray(s, dtype=float)
        d = np.asarray(d, dtype=float)
        along = np.maximum(s - self.curve_start, 0.0)
        straight_x = np.minimum(s, self.curve_start)
        if self.kappa == 0.0:
            return np.stack([s, d], axis=-1)
        theta = self.kappa * along
        radius = 1.0 / self.kappa - d  # signed distance from the arc centre
        x = straight_x + radius * np.sin(theta)
        y = 1.0 / self.kappa - radius * np.cos(theta)
        return np.stack([x, y], axis=-1)

    def to_road(self, x: float | np.ndarray, y: float | np.ndarray) -> np.ndarray:
        """Road frame (s, d) of mathematical world points, shape (..., 2); inverse of to_world."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if self.kappa == 0.0:
            return np.stack([x, y], axis=-1)
        centre_y = 1.0 / self.kappa
        dx = x - self.curve_start
        dy = y - centre_y
        # Angle swept from the arc start, measured around the centre in the turn's sense.
        theta = np.arctan2(dx * np.sign(self.kappa), -dy * np.sign(self.kappa))
        on_arc = theta >= 0.0  # points before the arc start lie at negative angles
        s_arc = self.curve_start + theta / abs(self.kappa)
        d_arc = centre_y - np.sign(self.kappa) * np.hypot(dx, dy)
        s = np.where(on_arc, s_arc, x)
        d = np.where(on_arc, d_arc, y)
        return np.stack([s, d], axis=-1)

    def pose_to_highway(self, s: float, d: float, phi: float) -> tuple[np.ndarray, float]:
        """highway-env position and heading of a vehicle at (s, d) with heading error phi.

        Scalar fast path of :meth:`to_world` (called for every vehicle and sub-step).
        """
        if self.kappa == 0.0 or s <= self.curve_start:
            return np.array([s, -d]), -phi
        theta = self.kappa * (s - self.curve_start)
        radius = 1.0 / self.kappa - d
        x = self.curve_start + radius * math.sin(theta)
        y = 1.0 / self.kappa - radius * math.cos(theta)
        return np.array([x, -y]), -(theta + phi)

    # --- highway-env network -----------------------------------------------------
    def highway_lane_id(self, lane: int) -> int:
        """highway-env's lane id of our lane ``lane``: id 0 is the leftmost, as in highway-v0."""
        return self.lanes - 1 - lane

    def build_network(self) -> RoadNetwork:
        """A highway-env RoadNetwork whose lane centres follow this geometry (for drawing, IDM)."""
        net = RoadNetwork()
        c, s, n = LineType.CONTINUOUS, LineType.STRIPED, LineType.NONE
        # Added leftmost first, so that highway-env's lane id 0 is the leftmost lane.
        for lane in reversed(range(self.lanes)):
            d = (lane + 0.5) * self.lane_width
            # highway-env's side 0 is our left edge, side 1 our right edge.
            line_types = (c if lane == self.lanes - 1 else n, c if lane == 0 else s)
            straight_end = self.curve_start
            if straight_end > 0:
                net.add_lane(
                    "a",
                    "b",
                    StraightLane(
                        [0.0, -d], [straight_end, -d], width=self.lane_width, line_types=line_types, speed_limit=None
                    ),
                )
            if self.kappa != 0.0 and self.curve_start < self.length:
                net.add_lane("b", "c", self._arc_lane(d, line_types))
        return net

    def _arc_lane(self, d: float, line_types: tuple[LineType, LineType]) -> AbstractLane:
        radius = abs(1.0 / self.kappa - d)
        centre = np.array([self.curve_start, -1.0 / self.kappa])
        start_phase = np.pi / 2 if self.kappa > 0 else -np.pi / 2
        sweep = self.kappa * (self.length - self.curve_start)
        return CircularLane(
            centre,
            radius,
            start_phase,
            start_phase - sweep,
            clockwise=self.kappa < 0,
            width=self.lane_width,
            line_types=line_types,
            speed_limit=None,  # no limit: the EV's reference speed governs (IDM would clip to it)
        )
