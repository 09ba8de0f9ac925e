"""The real-time offboard loop's guards: never act on a stale state, never catch up after a stall,
and the SCHED_FIFO priority PX4 gives its control threads.

A state that stopped coming (a frozen or spoofed stream, a signing lockout, a stalled autopilot)
must not be flown on for seconds: older than ``hold_s`` the last setpoint is sent again and the
controller does not step; older than ``timeout_s`` the flight gives up (FlightError) and the
autopilot's offboard-loss failsafe takes over. After a stall of the offboard itself the ticks it
missed are dropped, not run back to back on one old state (docs/faults.md, "Process faults").
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Callable

__all__ = ["StateGuard", "StaleState", "realtime_priority"]

log = logging.getLogger(__name__)


class StaleState(RuntimeError):
    """The state is older than the guard's timeout."""


class StateGuard:
    """Counts and decides; ``stale_holds`` and ``skipped_ticks`` go into the flight's outcome."""

    def __init__(self, hold_s: float, timeout_s: float):
        self.hold_s = float(hold_s)
        self.timeout_s = float(timeout_s)
        self.stale_holds = 0  # ticks not computed because the state was older than hold_s
        self.skipped_ticks = 0  # ticks dropped after a stall of this process

    def skip_missed(self, now: float, t0: float, k: int, dt: float) -> int:
        """The tick count to go on from at ``now`` (tick k+1 was due at t0 + (k+1) dt): more than
        one period late, the ticks missed are dropped and counted."""
        behind = int((now - t0) / dt) - (k + 1)
        if behind < 1:
            return k
        self.skipped_ticks += behind
        log.warning("control loop %.0f ms late: %d ticks skipped, no catch-up", (now - t0 - (k + 1) * dt) * 1e3,
                    behind)
        return k + behind

    def too_old(self, now: float, client, last_setpoint: Callable[[], bytes] | None) -> bool:
        """Whether the client's state is too old to act on at ``now`` (then the last setpoint, if
        any, is sent again); raises :class:`StaleState` past ``timeout_s``."""
        age = now - client.odometry_wall if client.odometry_wall is not None else 0.0
        if age <= self.hold_s:
            return False
        if age > self.timeout_s:
            raise StaleState(f"the autopilot's state is {age:.1f} s old (frozen or spoofed stream): giving up")
        self.stale_holds += 1
        if self.stale_holds % 25 == 1:
            log.warning("state %.0f ms old: holding the last setpoint", age * 1e3)
        if last_setpoint is not None:
            client.send_frame(last_setpoint())
        return True


@contextlib.contextmanager
def realtime_priority(priority: int):
    """SCHED_FIFO for the real-time loop, as PX4 runs its control threads; quietly skipped where the
    system refuses it (no privilege, no such policy)."""
    old = None
    if priority > 0 and hasattr(os, "sched_setscheduler"):
        try:
            old = (os.sched_getscheduler(0), os.sched_getparam(0))
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (OSError, PermissionError) as exc:
            log.info("real-time scheduling not available (%s); running with the default scheduler", exc)
            old = None
    try:
        yield
    finally:
        if old is not None:
            with contextlib.suppress(OSError):
                os.sched_setscheduler(0, old[0], old[1])
