"""Who is at fault in a collision, and how close the bodies came (the simulator's side).

At-fault rule, after nuPlan's (motional/nuplan-devkit,
``planning/metrics/evaluation_metrics/common/no_ego_at_fault_collisions.py``: front and
stopped-track collisions count against the ego, rear ones never, lateral ones only while
the ego is in several lanes; a stopped ego is never at fault). The kind of a contact is
read from how the bodies approached in the last integration sub-step before it, since
contacts are found at the simulator's sub-steps:

- the bodies already overlapped laterally (their extents across the road), so the gap
  that closed was along the road:
  - the TV is ahead: ``rear_end`` (the EV's front ran into it; ``cut_in`` if the TV had
    moved into the EV's lateral band by its own lateral motion within the last
    :data:`CUT_IN_WINDOW`); the EV is at fault;
  - the TV is behind: ``from_behind``; the TV is at fault;
- else the gap that closed was across the road: ``side``; the EV is at fault only if its
  body spans two lanes (it was changing lanes), else the TV side-swiped an EV that held
  its lane.

Lateral extents are those of the rotated rectangles in the road frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple, Protocol

import numpy as np

from gridmpc_env.safety.geometry import polygon_distance, time_to_contact

KINDS = ("rear_end", "cut_in", "side", "from_behind")
CUT_IN_WINDOW = 5.0
"""A TV that entered the EV's lateral band by its own motion this recently and is then hit
from behind made a cut-in [s]."""
CUT_IN_SHIFT = 0.5
"""... and it must have moved across the road by at least this since it was apart [m]."""
STOPPED_SPEED = 0.05
"""An EV at most this fast is stopped, never at fault (nuPlan's threshold) [m/s]."""
NEAR = 60.0
"""Bodies with centres farther apart than this are not measured [m]."""


class Body(Protocol):
    LENGTH: float
    WIDTH: float
    speed: float
    heading: float
    position: np.ndarray
    velocity: np.ndarray

    @property
    def s(self) -> float: ...

    @property
    def d(self) -> float: ...

    @property
    def heading_error(self) -> float: ...

    def polygon(self) -> np.ndarray: ...

    def road_velocity(self) -> tuple[float, float]: ...


class Contact(NamedTuple):
    """The first contact of an episode."""

    tv: int
    """Index of the TV hit."""
    time: float
    """Time of the sub-step it was found at [s]."""
    kind: str
    """One of :data:`KINDS`."""
    at_fault: bool
    delta_v: float
    """nuPlan's collision energy: the EV's loss of velocity for equal masses [m/s]."""


def lateral_half(body: Body) -> float:
    """Half the extent of a body's rectangle across the road [m]."""
    phi = body.heading_error
    return body.LENGTH / 2 * abs(math.sin(phi)) + body.WIDTH / 2 * abs(math.cos(phi))


def spans_lanes(d: float, half: float, lane_width: float) -> bool:
    """Whether a body at d with lateral half extent ``half`` reaches into two lanes."""
    return math.floor((d - half + 1e-9) / lane_width) != math.floor((d + half - 1e-9) / lane_width)


def pose(body: Body) -> tuple[float, float, float]:
    """(s, d, lateral half extent) of a body: what the classification compares."""
    return body.s, body.d, lateral_half(body)


class ContactTracker:
    """Per episode: the closest body distance and TTC at every sub-step, when each TV was
    last laterally apart from the EV, and the classification of the first contact."""

    def __init__(self, lane_width: float) -> None:
        self.lane_width = lane_width
        self.apart: dict[int, tuple[float, float]] = {}
        """TV index -> (time, d) when it was last laterally apart from the EV."""
        self.min_distance = math.inf
        self.min_ttc = math.inf

    def reset_step(self) -> None:
        """Start a decision step: its minima start afresh."""
        self.min_distance = self.min_ttc = math.inf

    def measure(self, time: float, ego: Body, tvs: Sequence[Body]) -> None:
        """Body distances and TTC now, and the TVs' lateral band bookkeeping."""
        if not tvs:
            return
        centres = np.array([tv.position for tv in tvs])
        near = [int(i) for i in np.flatnonzero(np.linalg.norm(centres - ego.position, axis=1) < NEAR)]
        if not near:
            return
        polygons = np.array([tvs[i].polygon()[:4] for i in near])
        own = ego.polygon()[:4]
        self.min_distance = min(self.min_distance, float(polygon_distance(own, polygons).min()))
        velocities = np.array([tvs[i].velocity for i in near])
        self.min_ttc = min(self.min_ttc, float(time_to_contact(own, polygons, ego.velocity, velocities).min()))
        _, d_ev, half_ev = pose(ego)
        for i in near:
            _, d, half = pose(tvs[i])
            if abs(d - d_ev) >= half + half_ev:
                self.apart[i] = (time, d)

    def classify(
        self, time: float, ego: Body, tv: Body, index: int, before: tuple[tuple[float, float, float], ...]
    ) -> Contact:
        """The contact of ``ego`` with ``tv`` (TV ``index``) found at ``time``; ``before``:
        the poses of (EV, TV) one sub-step earlier."""
        (s_ev, d_ev, half_ev), (s_tv, d_tv, half_tv) = before
        stopped = ego.speed <= STOPPED_SPEED
        if abs(d_tv - d_ev) < half_tv + half_ev:  # along the road
            if s_tv > s_ev:
                kind = "cut_in" if self._cut_in(index, time, tv.d) else "rear_end"
                at_fault = not stopped
            else:
                kind, at_fault = "from_behind", False
        else:
            kind = "side"
            at_fault = not stopped and spans_lanes(ego.d, lateral_half(ego), self.lane_width)
        return Contact(index, time, kind, at_fault, _delta_v(ego, tv))

    def _cut_in(self, index: int, time: float, d_now: float) -> bool:
        if index not in self.apart:
            return False
        when, d_then = self.apart[index]
        return time - when <= CUT_IN_WINDOW and abs(d_now - d_then) >= CUT_IN_SHIFT


def _delta_v(ego: Body, tv: Body) -> float:
    """nuPlan's ego delta-v for equal masses: half the relative speed [m/s]."""
    return 0.5 * float(np.linalg.norm(np.asarray(ego.velocity) - np.asarray(tv.velocity)))
