"""The thesis' reference-lane policy (4.1), its own small component.

1. If the reference lane is occupied less than ``occupied_ahead`` (20 m) in front of
   the EV, move to the nearest free lane.
2. After passing a TV by more than ``passed_by`` (15 m, between centres), return in
   front of it, on its lane.

With ``headway`` > 0 (not in the thesis), rule 1 also fires for a TV slower than the
reference speed within ``occupied_ahead + headway * v_EV``, and the target lane must then
be a neighbour that offers more speed: its nearest TV within that reach is faster than
the blocker by ``speed_gain``, or there is none. The reason: our FMPC's terminal set keeps
the EV a stopping distance behind a TV that may brake hard, beyond the thesis' 20 m at
highway speeds, so rule 1 alone never fires in such traffic.
"""

from __future__ import annotations

import numpy as np

from agents.settings import LanePolicySettings
from gridmpc_env.observation import TV_COLUMN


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

    def update(self, ev_s: float, tvs: np.ndarray, ev_speed: float = 0.0, reference_speed: float = np.inf) -> int:
        """The reference lane for this step, from the observation's ``tvs`` rows."""
        present = tvs[:, TV_COLUMN["presence"]] > 0
        slots = np.flatnonzero(present)
        s = tvs[:, TV_COLUMN["s"]]
        v = tvs[:, TV_COLUMN["v_s"]]
        lanes = np.clip(np.floor(tvs[:, TV_COLUMN["d"]] / self.lane_width), 0, self.lanes - 1).astype(int)  # lane_of
        cfg = self.settings
        # Rule 2: in front of the passed TV, on its lane.
        if self.passing is not None:
            k = self.passing
            if not present[k]:
                self.passing = None
            elif ev_s - s[k] > cfg.passed_by and self._free(int(lanes[k]), ev_s, s, lanes, slots):
                self.lane = int(lanes[k])
                self.passing = None
        # Rule 1: the reference lane is occupied ahead (or, with a headway, a slower TV is near).
        reach = cfg.occupied_ahead + cfg.headway * max(ev_speed, 0.0)
        ahead = [
            k for k in slots if lanes[k] == self.lane
            and (0.0 < s[k] - ev_s < cfg.occupied_ahead or (0.0 < s[k] - ev_s < reach and v[k] < reference_speed))
        ]  # fmt: skip
        if ahead:
            blocker = min(ahead, key=lambda k: s[k])
            # the thesis: the nearest free lane; in traffic (headway > 0): a neighbour lane that is faster
            candidates = range(self.lanes) if cfg.headway == 0 else (self.lane - 1, self.lane + 1)
            options = [
                lane for lane in candidates if 0 <= lane < self.lanes and lane != self.lane
                and self._free(lane, ev_s, s, lanes, slots)
                and (cfg.headway == 0 or self._faster(lane, ev_s, reach, v[blocker] + cfg.speed_gain, s, v, lanes,
                                                      slots))
            ]  # fmt: skip
            if options:
                self.lane = min(options, key=lambda lane: (abs(lane - self.lane), -lane))
                self.passing = int(blocker)
        return self.lane

    @staticmethod
    def _faster(lane: int, ev_s: float, reach: float, speed: float, s, v, lanes, slots) -> bool:
        """Whether ``lane``'s nearest TV ahead within ``reach`` drives at ``speed`` or faster (or there is none)."""
        leaders = [k for k in slots if lanes[k] == lane and 0.0 < s[k] - ev_s < reach]
        return not leaders or bool(v[min(leaders, key=lambda k: s[k])] >= speed)

    def _free(self, lane: int, ev_s: float, s: np.ndarray, lanes: np.ndarray, slots: np.ndarray) -> bool:
        cfg = self.settings
        return not any(lanes[k] == lane and -cfg.clear_behind < s[k] - ev_s < cfg.occupied_ahead for k in slots)
