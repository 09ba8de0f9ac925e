"""PX4's failure detector, attitude part, and what the commander does when it fires.

The test is PX4's ``FailureDetector::updateAttitudeStatus``
(src/modules/commander/failure_detector/FailureDetector.cpp): ``|roll|`` beyond ``FD_FAIL_R`` or
``|pitch|`` beyond ``FD_FAIL_P`` (ZYX Euler angles of the estimated attitude; a limit of 0 disables
its test), each through a hysteresis that turns true only once the condition has held for
``FD_FAIL_R_TTRI`` / ``FD_FAIL_P_TTRI`` and false at once
(:class:`fxt_offboard.base.px4_failure.Hysteresis`). It runs only while the mode controls the attitude
(``FailureDetector::update``: ``flag_control_attitude_enabled``, set by
src/modules/commander/ModeUtil/control_mode.cpp: every mode but Acro, and Offboard only with a
position, velocity, acceleration or attitude setpoint; body rates and actuators leave the attitude
to the offboard, and PX4 does not watch it then).

The reaction (src/modules/commander/failsafe/failsafe.cpp, ``checkStateAndMode``): within
``COM_LKDOWN_TKO + COM_SPOOLUP_TIME`` of arming, lockdown (the motors stop and the vehicle disarms);
later, flight termination unless the ``CBRK_FLIGHTTERM`` breaker is engaged (121212, PX4's default:
then nothing happens). The texts are Commander.cpp's. The defaults of the four FD parameters are
:mod:`fxt_offboard.base.px4_failure`'s, the ones the missions' outcome rule uses.
"""

from __future__ import annotations

import math

from fxt_offboard.base.px4_failure import Hysteresis
from sitl.autopilot.param_table import CBRK_FLIGHTTERM_KEY
from sitl.autopilot.parameters import ParamStore

__all__ = ["FailureDetector", "CBRK_FLIGHTTERM_KEY", "LOCKDOWN_TEXT", "TERMINATE_TEXT"]
LOCKDOWN_TEXT = "Critical failure detected: lockdown"
TERMINATE_TEXT = "Critical failure detected: terminate flight"


class FailureDetector:
    """The roll and pitch flags of PX4's failure detector (module docstring)."""

    def __init__(self, params: ParamStore):
        self.params = params
        self.roll = Hysteresis()
        self.pitch = Hysteresis()

    def reset(self) -> None:
        self.roll.reset()
        self.pitch.reset()

    @property
    def critical(self) -> bool:
        """PX4's ``fd_critical_failure`` (the attitude part of it)."""
        return self.roll.state or self.pitch.state

    def update(self, now: float, roll: float, pitch: float, attitude_controlled: bool) -> bool:
        """One estimator update (angles in rad); returns :attr:`critical`."""
        if not attitude_controlled:
            self.reset()
            return False
        p = self.params
        lim_r, lim_p = abs(math.radians(p["FD_FAIL_R"])), abs(math.radians(p["FD_FAIL_P"]))
        self.roll.update(lim_r > 1e-7 and abs(roll) > lim_r, now, p["FD_FAIL_R_TTRI"])
        self.pitch.update(lim_p > 1e-7 and abs(pitch) > lim_p, now, p["FD_FAIL_P_TTRI"])
        return self.critical

    def reason(self) -> str:
        return " and ".join(n for n, h in (("roll", self.roll), ("pitch", self.pitch)) if h.state)
