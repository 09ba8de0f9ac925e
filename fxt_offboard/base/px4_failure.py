"""PX4's failure-detector defaults and its hysteresis, one copy: the SITL's failure detector and FD_*
parameters and the missions' outcome rule (:mod:`fxt_offboard.mission.loss`) read them from here.

Source: src/modules/commander/failure_detector/failure_detector_params.c (PX4 v1.14) and
src/lib/hysteresis/hysteresis.cpp.
"""

__all__ = ["FD_FAIL_DEG", "FD_FAIL_TTRI_S", "Hysteresis"]

#: FD_FAIL_R and FD_FAIL_P [deg]
FD_FAIL_DEG = 60.0
#: FD_FAIL_R_TTRI and FD_FAIL_P_TTRI [s]
FD_FAIL_TTRI_S = 0.3


class Hysteresis:
    """PX4's ``systemlib::Hysteresis`` as the failure detector sets it
    (``set_hysteresis_time_from(false, delay)``): true once the condition has held for the delay,
    counted from its first true update, false at once when it does not hold."""

    def __init__(self) -> None:
        self.state = False
        self._since: float | None = None

    def update(self, cond: bool, now: float, delay_s: float) -> bool:
        if not cond:
            self.state, self._since = False, None
        elif not self.state:
            if self._since is None:
                self._since = now
            if now - self._since >= delay_s - 1e-9:
                self.state = True
        return self.state

    def reset(self) -> None:
        self.state, self._since = False, None
