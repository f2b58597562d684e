"""Who is at fault in a collision, and how close the bodies came (the simulator's side).

At-fault rule, after nuPlan's (motional/nuplan-devkit,
``planning/metrics/evaluation_metrics/common/no_ego_at_fault_collisions.py``: front and
stopped-track collisions count against the ego, rear ones never, lateral ones only while
the ego is in several lanes; a stopped ego is never at fault). The kind of a contact is
read from how the bodies approached, since contacts are found at the simulator's
sub-steps: of the two gaps between the bodies' extents in the road frame, along and across
the road, the one that closed last (at the sub-step before the contact: the one still
open, or, where both extents already overlapped, as turned rectangles may without
touching, the one that closed most recently at the closing speed) tells the kind:

- the gap along the road closed last:
  - the TV is ahead: ``rear_end`` (the EV's front ran into it; ``cut_in`` if the TV had
    moved into the EV's lateral band by its own lateral motion within the last
    :data:`CUT_IN_WINDOW`); the EV is at fault;
  - the TV is behind: ``from_behind``; the TV is at fault;
- the gap across the road closed last: ``side``; the EV is at fault only if its body
  spans two lanes (it was changing lanes), else the TV side-swiped an EV that held its
  lane.

The extents are those of the turned rectangles in the road frame.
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
CUT_IN_SPEED = 0.1
"""... moving toward the EV across the road at least this fast when it entered, and faster
than the EV toward it [m/s]."""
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


def longitudinal_half(body: Body) -> float:
    """Half the extent of a body's rectangle along the road [m]."""
    phi = body.heading_error
    return body.LENGTH / 2 * abs(math.cos(phi)) + body.WIDTH / 2 * abs(math.sin(phi))


def spans_lanes(d, half, lane_width: float):
    """Whether a body at d with lateral half extent ``half`` reaches into two lanes (works
    elementwise on arrays)."""
    return np.floor((d - half + 1e-9) / lane_width) != np.floor((d + half - 1e-9) / lane_width)


def pose(body: Body) -> tuple[float, float, float, float]:
    """(s, d, half extents along and across the road) of a body: what the classification compares."""
    return body.s, body.d, longitudinal_half(body), lateral_half(body)


class ContactTracker:
    """Per episode: the closest body distance and TTC at every sub-step, when each TV was
    last laterally apart from the EV, and the classification of the first contact."""

    def __init__(self, lane_width: float, distances: bool = True) -> None:
        self.lane_width = lane_width
        self.distances = distances
        """Measure body distances and TTC (off: they stay NaN; the lateral bookkeeping the
        classification needs goes on)."""
        self.apart: dict[int, tuple[float, bool]] = {}
        """TV index -> (time, whether its own lateral motion was closing the gap) when it
        was last laterally apart from the EV."""
        self.reset_step()

    def reset_step(self) -> None:
        """Start a decision step: its minima start afresh (NaN: not measured)."""
        self.min_distance = self.min_ttc = math.inf if self.distances else math.nan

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
        near = centre < NEAR
        if self.distances:
            self._distances(ego, tvs, offsets, centre, near)
        d_ev, half_ev, vd_ev = ego.d, lateral_half(ego), ego.road_velocity()[1]
        for i in np.flatnonzero(near):
            tv = tvs[int(i)]
            d, half = tv.d, lateral_half(tv)
            if abs(d - d_ev) >= half + half_ev:
                toward = math.copysign(1.0, d_ev - d)  # from the TV toward the EV
                mine, theirs = toward * tv.road_velocity()[1], -toward * vd_ev
                self.apart[int(i)] = (time, mine >= CUT_IN_SPEED and mine > theirs)

    def _distances(self, ego: Body, tvs: Sequence[Body], offsets: np.ndarray, centre: np.ndarray,
                   near: np.ndarray) -> None:  # fmt: skip
        """Lower this step's minimum body distance and TTC by the TVs that can."""
        radii = np.array([np.hypot(tv.LENGTH, tv.WIDTH) / 2 for tv in tvs]) + np.hypot(ego.LENGTH, ego.WIDTH) / 2
        lower = np.maximum(centre - radii, 0.0)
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

    def classify(
        self, time: float, ego: Body, tv: Body, index: int, before: tuple[tuple[float, float, float, float], ...]
    ) -> Contact:
        """The contact of ``ego`` with ``tv`` (TV ``index``) found at ``time``; ``before``:
        the poses of (EV, TV) one sub-step earlier (:func:`pose`)."""
        (s_ev, d_ev, hs_ev, hd_ev), (s_tv, d_tv, hs_tv, hd_tv) = before
        (vs_ev, vd_ev), (vs_tv, vd_tv) = ego.road_velocity(), tv.road_velocity()
        along = _closed_at(abs(s_tv - s_ev) - hs_ev - hs_tv, math.copysign(1.0, s_tv - s_ev) * (vs_ev - vs_tv))
        across = _closed_at(abs(d_tv - d_ev) - hd_ev - hd_tv, math.copysign(1.0, d_tv - d_ev) * (vd_ev - vd_tv))
        stopped = ego.speed <= STOPPED_SPEED
        if along >= across:  # the gap along the road closed last
            if s_tv > s_ev:
                kind = "cut_in" if self._cut_in(index, time) else "rear_end"
                at_fault = not stopped
            else:
                kind, at_fault = "from_behind", False
        else:
            kind = "side"
            at_fault = not stopped and bool(spans_lanes(ego.d, lateral_half(ego), self.lane_width))
        return Contact(index, time, kind, at_fault, _delta_v(ego, tv))

    def _cut_in(self, index: int, time: float) -> bool:
        """Whether TV ``index`` entered the EV's lateral band by its own motion lately."""
        when, by_the_tv = self.apart.get(index, (-math.inf, False))
        return by_the_tv and time - when <= CUT_IN_WINDOW


def _closed_at(gap: float, closing: float) -> float:
    """When a gap closes at a closing speed, from the sub-step before the contact [s]:
    ahead (gap open) or ago (negative; gap already closed); a gap that does not close is
    taken as closing very late, one already closed without approach as very long ago."""
    return gap / max(closing, 1e-3)


def _delta_v(ego: Body, tv: Body) -> float:
    """nuPlan's ego delta-v for equal masses: half the relative speed [m/s]."""
    return 0.5 * float(np.linalg.norm(np.asarray(ego.velocity) - np.asarray(tv.velocity)))
