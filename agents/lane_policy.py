"""The thesis' reference-lane policy (4.1), its own small component.

1. If the reference lane is occupied less than ``occupied_ahead`` (20 m) in front of
   the EV, move to the nearest free lane.
2. After passing a TV by more than ``passed_by`` (15 m, between centres), return in
   front of it, on its lane.
"""

from __future__ import annotations

import numpy as np

from agents.settings import LanePolicySettings
from gridmpc_env.observation import TV_FEATURES

_TV = {name: i for i, name in enumerate(TV_FEATURES)}


class ReferenceLanePolicy:
    """Keeps the reference lane between calls; ``reset`` at every episode start."""

    def __init__(self, settings: LanePolicySettings, lanes: int, lane_width: float, initial_lane: int) -> None:
        self.settings = settings
        self.lanes = lanes
        self.lane_width = lane_width
        self.initial_lane = initial_lane
        self.lane = initial_lane
        self.passing: int | None = None
        """TV slot the EV left its lane for, to return in front of once passed."""

    def reset(self, initial_lane: int | None = None) -> None:
        self.lane = self.initial_lane if initial_lane is None else initial_lane
        self.passing = None

    def lane_of(self, d: float) -> int:
        return int(np.clip(np.floor(d / self.lane_width), 0, self.lanes - 1))

    def update(self, ev_s: float, tvs: np.ndarray) -> int:
        """The reference lane for this step, from the observation's ``tvs`` rows."""
        present = tvs[:, _TV["presence"]] > 0
        slots = np.flatnonzero(present)
        s = tvs[:, _TV["s"]]
        lanes = np.array([self.lane_of(d) for d in tvs[:, _TV["d"]]])
        cfg = self.settings
        # Rule 2: in front of the passed TV, on its lane.
        if self.passing is not None:
            k = self.passing
            if not present[k]:
                self.passing = None
            elif ev_s - s[k] > cfg.passed_by and self._free(int(lanes[k]), ev_s, s, lanes, slots):
                self.lane = int(lanes[k])
                self.passing = None
        # Rule 1: the reference lane is occupied ahead.
        ahead = [k for k in slots if lanes[k] == self.lane and 0.0 < s[k] - ev_s < cfg.occupied_ahead]
        if ahead:
            blocker = min(ahead, key=lambda k: s[k])
            options = [
                lane for lane in range(self.lanes) if lane != self.lane and self._free(lane, ev_s, s, lanes, slots)
            ]
            if options:
                self.lane = min(options, key=lambda lane: (abs(lane - self.lane), -lane))
                self.passing = int(blocker)
        return self.lane

    def _free(self, lane: int, ev_s: float, s: np.ndarray, lanes: np.ndarray, slots: np.ndarray) -> bool:
        cfg = self.settings
        return not any(lanes[k] == lane and -cfg.clear_behind < s[k] - ev_s < cfg.occupied_ahead for k in slots)
