"""Scripted TV events at run time: which event fires when (``EventConfig``, the scenario
language of :mod:`gridmpc_env.tv_config`).

A TV's events fire in order, each once, at the first decision step at which its trigger
holds: ``at`` a time, ``within`` a bumper distance of the EV, or ``after`` some time since
the TV's previous event (since the start for the first one). What an event does to the
TV's driving is the TV's business (:class:`gridmpc_env.vehicles.TargetVehicle`).
"""

from __future__ import annotations

from collections.abc import Sequence

from gridmpc_env.tv_config import EventConfig

_EPS = 1e-9


class EventScript:
    """The events still to come of one TV."""

    def __init__(self, events: Sequence[EventConfig]) -> None:
        self.pending = list(events)
        self.last_fired = 0.0
        """Time of the previous event (the episode start before the first) [s]."""

    def fire(self, time: float, distance: float) -> list[EventConfig]:
        """The events due at ``time`` [s] with the TV at bumper ``distance`` [m] from the EV,
        in order; they are removed from the script."""
        fired = []
        while self.pending and self._due(self.pending[0], time, distance):
            fired.append(self.pending.pop(0))
            self.last_fired = time
        return fired

    def _due(self, event: EventConfig, time: float, distance: float) -> bool:
        if event.at is not None:
            return time >= event.at - _EPS
        if event.within is not None:
            return distance <= event.within
        return event.after is not None and time >= self.last_fired + event.after - _EPS
