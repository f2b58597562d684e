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

from gridmpc_env.safety.geometry import distance_and_contact_time

KINDS = ("rear_end", "cut_in", "side", "from_behind")
CUT_IN_WINDOW = 8.0
"""A TV that entered the EV's lateral band by its own motion this recently and is then hit
from behind made a cut-in [s] (a lane change at the TV model's bounds takes 6-8 s)."""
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
        """Body distances and TTC now, and the TVs' lateral band bookkeeping.

        The exact rectangle tests run only where they can lower this step's minima: a body
        distance is at least the centre distance less the two half diagonals, and a TTC at
        least that lower bound over the closing speed.
        """
        if not tvs:
            return
        offsets = np.array([tv.position for tv in tvs]) - ego.position
        centre = np.linalg.norm(offsets, axis=1)
        radii = np.array([np.hypot(tv.LENGTH, tv.WIDTH) / 2 for tv in tvs]) + np.hypot(ego.LENGTH, ego.WIDTH) / 2
        lower = np.maximum(centre - radii, 0.0)
        near = centre < NEAR
        velocities = np.array([tv.velocity for tv in tvs])
        relative = velocities - ego.velocity  # of the TVs, seen from the EV
        closing = np.maximum(-np.einsum("ij,ij->i", offsets, relative) / np.maximum(centre, 1e-9), 0.0)
        ttc_lower = np.full(len(tvs), np.inf)
        np.divide(lower, closing, out=ttc_lower, where=closing > 0)
        nearest = float(centre[near].min(initial=np.inf))  # a body distance no larger than this exists
        exact = [
            int(i)
            for i in np.flatnonzero(near & ((lower <= min(self.min_distance, nearest)) | (ttc_lower < self.min_ttc)))
        ]
        if exact:
            polygons = np.array([tvs[i].polygon()[:4] for i in exact])
            distance, ttc = distance_and_contact_time(ego.polygon()[:4], polygons, ego.velocity, velocities[exact])
            self.min_distance = min(self.min_distance, float(distance.min()))
            self.min_ttc = min(self.min_ttc, float(ttc.min()))
        _, d_ev, half_ev = pose(ego)
        for i in np.flatnonzero(near):
            _, d, half = pose(tvs[int(i)])
            if abs(d - d_ev) >= half + half_ev:
                self.apart[int(i)] = (time, d)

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
