"""Responsible-driver rules for the simulated TVs (``tv_behaviour.responsible``).

The failsafe's safe set (thesis 3.3) bounds the EV only by the vehicles ahead of it; that
the vehicles behind and beside do not drive into it is an assumption of the method, as in
the fail-safe planning it builds on. These rules make the simulated TVs honour it, with the
models highway-env's own traffic uses:

- car following: IDM's interaction term caps a TV's acceleration behind the vehicle ahead
  of it (Treiber et al. 2000; highway-env's ``IDMVehicle.acceleration``);
- gap acceptance: MOBIL's safety criterion (Kesting et al. 2007; ``IDMVehicle.mobil``) must
  hold in the target lane before a TV starts its lane change.

Everything is in the road frame (s along the road, d to the left) and deterministic.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from gridmpc_env.config import TVBehaviourConfig

LOOKAHEAD = 150.0
"""Vehicles farther ahead than this bumper gap do not constrain a TV [m]."""


class RoadUser(Protocol):
    LENGTH: float
    WIDTH: float

    @property
    def s(self) -> float: ...

    @property
    def d(self) -> float: ...

    def road_velocity(self) -> tuple[float, float]: ...


def idm_interaction(speed: float, gap: float, closing: float, rules: TVBehaviourConfig) -> float:
    """IDM's braking term a (1 - (s*/s)^2) for bumper ``gap`` s and closing speed dv [m/s^2],
    with s* = s_0 + v T + v dv / (2 sqrt(a b))."""
    a, b = rules.comfort_accel, rules.comfort_decel
    desired = rules.distance + max(speed, 0.0) * rules.time_gap + speed * closing / (2.0 * np.sqrt(a * b))
    desired = max(desired, rules.distance)
    return float(a * (1.0 - (desired / max(gap, 1e-3)) ** 2))


def _overlaps(user: RoadUser, band: tuple[float, float]) -> bool:
    return user.d - user.WIDTH / 2 < band[1] and user.d + user.WIDTH / 2 > band[0]


def nearest(
    me: RoadUser, others: Sequence[RoadUser], band: tuple[float, float], ahead: bool
) -> tuple[RoadUser | None, float]:
    """The nearest vehicle ahead of (or behind) ``me`` whose body overlaps the lateral ``band``,
    and the bumper gap to it (inf if none)."""
    best, best_gap = None, np.inf
    for other in others:
        if other is me or not _overlaps(other, band):
            continue
        offset = other.s - me.s if ahead else me.s - other.s
        gap = offset - (other.LENGTH + me.LENGTH) / 2
        if offset > 0 and gap < best_gap:
            best, best_gap = other, gap
    return best, best_gap


def _braking_behind(follower: RoadUser, leader: RoadUser | None, gap: float, rules: TVBehaviourConfig) -> float:
    """IDM's acceleration cap of ``follower`` at bumper ``gap`` behind ``leader`` (inf if there
    is no leader within LOOKAHEAD)."""
    if leader is None or gap > LOOKAHEAD:
        return np.inf
    v = follower.road_velocity()[0]
    return idm_interaction(v, gap, v - leader.road_velocity()[0], rules)


def following_cap(
    me: RoadUser, others: Sequence[RoadUser], band: tuple[float, float], rules: TVBehaviourConfig
) -> float:
    """Largest acceleration IDM allows ``me`` behind the nearest vehicle ahead in ``band``."""
    leader, gap = nearest(me, others, band, ahead=True)
    return _braking_behind(me, leader, gap, rules)


def lane_change_is_safe(
    me: RoadUser, others: Sequence[RoadUser], target: tuple[float, float], rules: TVBehaviourConfig
) -> bool:
    """MOBIL's safety criterion for ``me`` moving into the lane ``target`` = (d_low, d_high):
    no body overlaps there, and neither the new follower behind ``me`` nor ``me`` behind its
    new leader must brake harder than ``max_braking_imposed``."""
    for other in others:
        if other is not me and _overlaps(other, target) and abs(other.s - me.s) < (other.LENGTH + me.LENGTH) / 2:
            return False
    leader, ahead = nearest(me, others, target, ahead=True)
    follower, behind = nearest(me, others, target, ahead=False)
    limit = -rules.max_braking_imposed
    mine = _braking_behind(me, leader, ahead, rules)
    theirs = _braking_behind(follower, me, behind, rules) if follower is not None else np.inf
    return bool(mine >= limit and theirs >= limit)
