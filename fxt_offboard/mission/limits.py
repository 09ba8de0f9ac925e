"""The bounds every mission value is held to, written once: the TOML schema of a mission file, the
cross-field checks of :class:`~fxt_offboard.mission.mission.Mission` (so a campaign's override is held
to them too) and the disturbance specs read them from here."""

from __future__ import annotations

__all__ = ["TIME_LIMIT_S", "RATE_LIMIT_HZ", "MAX_STEPS"]

#: the longest time a mission names (its duration, a step, an onset, a window) [s]
TIME_LIMIT_S = 1e5
#: the highest plant, control or autopilot rate [Hz]
RATE_LIMIT_HZ = 1e5
#: the most reference steps a mission holds (checked before they are read: 100,000 take ~7 s)
MAX_STEPS = 100_000
