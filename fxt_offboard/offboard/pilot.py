"""Respect the pilot: the offboard watches the autopilot's mode and arming state in its HEARTBEAT
and gives the vehicle up for good once someone else has taken it.

PX4's rule for a companion computer is that it must not take control back once the vehicle leaves
Offboard because of anyone else: a GCS switching to Hold or Position, a failsafe, a force disarm.
So once the flight has seen the vehicle armed in OFFBOARD, any heartbeat that shows it disarmed or
in another mode (besides the AUTO.LAND the offboard itself asked for at the end) ends the flight:
no more setpoints, no LAND, no mode requests (docs/faults.md, "Attacks and takeovers").
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from fxt_offboard.mavlink.px4 import AutoSub, Main, mode_name

__all__ = ["PilotWatch", "TakenOver", "TAKEN_OVER_EXIT"]

TAKEN_OVER_EXIT = 5  # fxt fly's exit status when the vehicle was taken from it
_OFFBOARD = (Main.OFFBOARD, 0)
_LAND = (Main.AUTO, AutoSub.LAND)


class TakenOver(RuntimeError):
    """Someone else (a GCS, a failsafe, a disarm) took the vehicle out of OFFBOARD."""


class PilotWatch:
    """Decides from the autopilot's heartbeat whether the vehicle is still the offboard's.

    ``ours`` becomes true at the first heartbeat showing the vehicle armed in OFFBOARD; before that
    nothing is concluded (the mode request and the arming may still be on their way)."""

    def __init__(self) -> None:
        self.ours = False
        self.reason: str | None = None

    def check(self, heartbeat, landing: bool) -> None:
        """Raise :class:`TakenOver` when ``heartbeat`` shows the vehicle taken; ``landing``: the
        offboard has asked for AUTO.LAND (then that mode, and the disarm after it, are its own)."""
        if heartbeat is None:
            return
        armed = bool(heartbeat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        mode = ((heartbeat.custom_mode >> 16) & 0xFF, (heartbeat.custom_mode >> 24) & 0xFF)
        if armed and mode == _OFFBOARD:
            self.ours = True
            return
        if not self.ours or (landing and (mode == _LAND or not armed)):
            return
        self.reason = self._why(heartbeat, armed, mode)
        raise TakenOver(self.reason)

    @staticmethod
    def _why(heartbeat, armed: bool, mode: tuple[int, int]) -> str:
        name = mode_name(*mode)
        if not armed:
            return f"taken over: disarmed in flight (mode {name})"
        if heartbeat.system_status == mavlink.MAV_STATE_CRITICAL:
            return f"taken over: the failsafe switched to {name}"
        return f"taken over: left OFFBOARD for {name} (a pilot or a ground station)"
