"""The simulator's safety judges, independent of the planner (no code shared with
``gridmpc_env.grid`` or ``agents``): the at-fault classification of collisions and the
distances between bodies (:mod:`.contact`, :mod:`.geometry`), and the safety monitor of
committed fallbacks (:mod:`.monitor`) on closed-form reachable sets (:mod:`.reach`)."""

from gridmpc_env.safety.contact import KINDS, Contact, ContactTracker
from gridmpc_env.safety.monitor import Fallback, SafetyMonitor, Verdict

__all__ = ["KINDS", "Contact", "ContactTracker", "Fallback", "SafetyMonitor", "Verdict"]
