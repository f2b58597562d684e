"""The scenario language for target vehicles (TVs): scripted TVs with timed events, queues
and seeded random traffic (frozen dataclasses with units; ``EnvConfig`` holds them).

- A scripted TV (:class:`TVConfig`) starts at an absolute ``s`` / ``d`` or relative to the
  EV (``s_ahead``, ``lane: ego | beside_ego | ...``), and may carry ``events``:
  ``brake`` (to a speed at a deceleration within the TV model's bound), ``lane_change``
  (to a lane; a TV may change and come back) and ``speed`` (a new reference speed), each
  fired at a time, when the TV comes within a distance of the EV, or some time after the
  TV's previous event (:mod:`gridmpc_env.events` runs them).
- A queue (:class:`QueueConfig`) is several TVs in one lane at given gaps that follow
  each other with IDM, so that a braking lead propagates back.
- Random traffic (:class:`RandomTrafficConfig`) is drawn at every reset, around the
  scripted TVs.

Any number of a scripted TV, a queue or an event may be a range ``[lo, hi]`` or a
``{choice: [...]}`` drawn per episode (:mod:`gridmpc_env.draws`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from gridmpc_env._validation import check, check_interval

LaneSpec = Literal["ego", "beside_ego", "left_of_ego", "right_of_ego", "any"]
"""A lane relative to the EV's start lane, or ``any`` lane, resolved per episode."""
Direction = Literal["left", "right", "auto", "ego"]


def lc_target_lane(lane: int, direction: str, lanes: int) -> int | None:
    """Lane a TV in ``lane`` changes to (``direction``: left / right / auto), or None."""
    if direction == "auto":
        direction = "left" if lane + 1 < lanes else "right"
    target = lane + 1 if direction == "left" else lane - 1
    return target if 0 <= target < lanes else None


@dataclass(frozen=True)
class EventConfig:
    """One timed event of a TV. Exactly one trigger (``at``, ``within`` or ``after``) is set;
    events of a TV fire in order, each only after the one before it."""

    kind: Literal["brake", "lane_change", "speed"] = "brake"
    """``brake``: brake at ``decel`` to ``speed`` and hold it; ``lane_change``: change to
    ``lane`` / ``to``; ``speed``: track a new reference ``speed`` (within the TV's bounds)."""
    at: float | None = None
    """Fire at this time [s]."""
    within: float | None = None
    """Fire once the bumper distance along the road between the TV and the EV is at most
    this [m] (e.g. a TV ahead that the EV closes in on)."""
    after: float | None = None
    """Fire this long after the TV's previous event fired [s]."""
    speed: float | None = None
    """Target speed of ``brake`` (0: to a stop) or the new reference speed of ``speed`` [m/s]."""
    decel: float | None = None
    """Deceleration of ``brake`` [m/s^2], > 0 and at most the TV model's bound; None: the bound."""
    lane: int | None = None
    """Target lane of ``lane_change`` (0 = rightmost)."""
    to: Literal["left", "right", "ego", "start"] | None = None
    """Target of ``lane_change`` relative to the TV's lane when it fires: the lane to its
    left / right, the EV's lane (a cut-in), or the lane the TV started in (coming back)."""

    def __post_init__(self) -> None:
        triggers = [name for name in ("at", "within", "after") if getattr(self, name) is not None]
        check(len(triggers) == 1, "at", f"give exactly one trigger of at / within / after, got {triggers or 'none'}")
        for name in triggers:
            check(getattr(self, name) >= 0, name, f"must be >= 0, got {getattr(self, name)}")
        if self.kind in ("brake", "speed"):
            check(self.speed is not None and self.speed >= 0, "speed", f"{self.kind} needs a speed >= 0 m/s")
        if self.kind == "brake":
            check(self.decel is None or self.decel > 0, "decel", f"must be > 0 m/s^2, got {self.decel}")
        if self.kind == "lane_change":
            targets = [name for name in ("lane", "to") if getattr(self, name) is not None]
            check(len(targets) == 1, "to", f"lane_change needs exactly one of lane / to, got {targets or 'none'}")
            check(self.lane is None or self.lane >= 0, "lane", f"must be >= 0, got {self.lane}")


@dataclass(frozen=True)
class TVConfig:
    """One target vehicle (TV): initial state (road frame), told maneuvers (Tables 4.1-4.3)
    and scripted events."""

    s: float = 40.0
    """Initial position along the road [m] (unless ``s_ahead`` is set)."""
    d: float = 1.75
    """Initial lateral position, positive left [m] (unless ``lane`` is set); its lane is the LK target."""
    s_ahead: float | None = None
    """Start this far ahead of the EV's centre (negative: behind) [m]; overrides ``s``."""
    lane: int | LaneSpec | None = None
    """Start on this lane's centre (0 = rightmost), or relative to the EV's start lane:
    ``ego``, ``beside_ego`` (a neighbour lane, drawn), ``left_of_ego``, ``right_of_ego``, or
    ``any`` (drawn); overrides ``d``."""
    speed: float = 27.0
    """Initial longitudinal velocity v_s [m/s]."""
    lateral_speed: float = 0.0
    """Initial lateral velocity v_d [m/s]."""
    reference_speed: float | None = None
    """Speed the TV's LQR tracks [m/s]; None = the initial speed."""
    length: float = 5.0
    """Vehicle length [m]."""
    width: float = 2.0
    """Vehicle width [m]."""
    p_lk: float | None = None
    """Probability of lane keeping that the EV is told [-]; None: 1 - p_lc."""
    p_lc: float = 0.0
    """Probability of a lane change that the EV is told [-]; p_lk + p_lc = 1."""
    maneuver: Literal["lk", "lc", "most_likely", "sampled"] = "most_likely"
    """Maneuver the TV actually drives: fixed, the most likely one, or drawn from p (a
    scripted TV usually keeps ``lk`` and changes lanes by events)."""
    maneuver_start: float = 0.0
    """Time at which the actual maneuver starts [s]; the TV keeps its lane before."""
    lc_direction: Direction = "auto"
    """Target lane of LC, the one the EV is told of: the lane to the left / right; auto =
    left if it exists; ego = toward the EV's start lane (auto if the TV starts in it)."""
    events: tuple[EventConfig, ...] = ()
    """Scripted events, fired in order."""
    follow: bool = False
    """Follow the TVs ahead (IDM) and give way to them (MOBIL's gap check) even when the
    TVs ignore the EV (queue members do)."""

    def __post_init__(self) -> None:
        check(self.length > 0, "length", f"must be > 0 m, got {self.length}")
        check(self.width > 0, "width", f"must be > 0 m, got {self.width}")
        check(0 <= self.p_lc <= 1, "p_lc", f"must lie in [0, 1], got {self.p_lc}")
        if self.p_lk is not None:
            check(0 <= self.p_lk <= 1, "p_lk", f"must lie in [0, 1], got {self.p_lk}")
            total = self.p_lk + self.p_lc
            check(abs(total - 1) < 1e-6, "p_lc", f"p_lk + p_lc must be 1, got {total}")
        check(self.maneuver_start >= 0, "maneuver_start", f"must be >= 0 s, got {self.maneuver_start}")
        check(self.speed >= 0, "speed", f"must be >= 0 m/s, got {self.speed}")
        check(
            self.reference_speed is None or self.reference_speed >= 0,
            "reference_speed",
            f"must be >= 0 m/s, got {self.reference_speed}",
        )
        check(not isinstance(self.lane, int) or self.lane >= 0, "lane", f"must be >= 0, got {self.lane}")

    @property
    def told_p_lk(self) -> float:
        """The lane-keeping probability the EV is told [-]."""
        return 1.0 - self.p_lc if self.p_lk is None else self.p_lk

    @property
    def placed_per_episode(self) -> bool:
        """Whether the start is given by ``lane`` or ``s_ahead`` (placed at every reset,
        relative to the EV's start where they say so)."""
        return self.s_ahead is not None or self.lane is not None


@dataclass(frozen=True)
class QueueConfig:
    """TVs in one lane, one behind the other, that follow each other (IDM) whatever
    ``tv_behaviour`` says, so that a braking lead propagates back."""

    lane: int | LaneSpec = "ego"
    """The queue's lane (as :attr:`TVConfig.lane`)."""
    count: int = 3
    """Number of TVs [-] (0: no queue in this episode)."""
    s_ahead: float = 100.0
    """Centre of the queue's last (rearmost) TV ahead of the EV's centre [m]."""
    gap: float | None = None
    """Bumper gap between consecutive TVs [m]; None: IDM's equilibrium gap at the queue's
    speed, s_0 + v T (``tv_behaviour.distance``, ``time_gap``)."""
    speed: float = 0.0
    """Initial speed of every TV [m/s] (0: a standing queue)."""
    reference_speed: float | None = None
    """Speed the TVs track [m/s]; None = ``speed``."""
    length: float = 5.0
    """Vehicle length [m]."""
    width: float = 2.0
    """Vehicle width [m]."""
    p_lc: float = 0.0
    """Told LC probability of every TV [-] (they keep their lane)."""
    lc_direction: Direction = "auto"
    """Told LC direction (as :attr:`TVConfig.lc_direction`)."""
    lead_events: tuple[EventConfig, ...] = ()
    """Events of the queue's first (frontmost) TV."""

    def __post_init__(self) -> None:
        check(self.count >= 0, "count", f"must be >= 0, got {self.count}")
        check(self.gap is None or self.gap > 0, "gap", f"must be > 0 m, got {self.gap}")
        check(self.speed >= 0, "speed", f"must be >= 0 m/s, got {self.speed}")
        check(self.length > 0 and self.width > 0, "length", "length and width must be > 0 m")
        check(0 <= self.p_lc <= 1, "p_lc", f"must lie in [0, 1], got {self.p_lc}")
        check(not isinstance(self.lane, int) or self.lane >= 0, "lane", f"must be >= 0, got {self.lane}")


@dataclass(frozen=True)
class RandomTrafficConfig:
    """Seeded random TVs drawn at every reset (the ``random_*`` scenarios), placed around
    the scripted TVs and queues."""

    count: tuple[int, int] = (1, 4)
    """Inclusive range of the number of TVs [-]."""
    s_ahead: tuple[float, float] = (25.0, 200.0)
    """Range of the TVs' initial distance ahead of the EV centre [m] (negative: behind)."""
    speed: tuple[float, float] = (22.0, 28.0)
    """Range of the TVs' speeds [m/s]; one speed per lane."""
    p_lc: tuple[float, float] = (0.0, 0.4)
    """Range of the LC probability the EV is told [-]."""
    maneuver_start: tuple[float, float] = (0.0, 10.0)
    """Range of the start time of the actual (sampled) maneuver [s]."""
    min_gap: float = 15.0
    """Minimum bumper gap between two vehicles at reset [m]."""
    lc_direction: Literal["auto", "random"] = "auto"
    """Direction of a TV's lane change: auto (left if it exists), or either way at random."""
    reject_meeting: bool = True
    """Redraw traffic in which two TVs' nominal paths meet (for TVs that do not see each
    other); off when they follow and give way to each other."""

    def __post_init__(self) -> None:
        check(0 <= self.count[0] <= self.count[1], "count", f"must be 0 <= low <= high, got {self.count}")
        check_interval(self.s_ahead, "s_ahead")
        check_interval(self.speed, "speed", strict=False)
        check(self.speed[0] >= 0, "speed", f"must be >= 0 m/s, got {self.speed}")
        check_interval(self.p_lc, "p_lc", strict=False)
        check(self.p_lc[0] >= 0 and self.p_lc[1] <= 1, "p_lc", f"must lie in [0, 1], got {self.p_lc}")
        check_interval(self.maneuver_start, "maneuver_start", strict=False)
        check(self.maneuver_start[0] >= 0, "maneuver_start", f"must be >= 0 s, got {self.maneuver_start}")
        check(self.min_gap >= 0, "min_gap", f"must be >= 0 m, got {self.min_gap}")
