"""When a flight counts as lost: the ``[outcome]`` table of a mission (docs/design.md §13.6).

The attitude rule is PX4's failure detector with PX4's defaults (``FD_FAIL_R``, ``FD_FAIL_P``,
``FD_FAIL_R_TTRI``, ``FD_FAIL_P_TTRI`` in src/modules/commander/failure_detector/
failure_detector_params.c; the test in ``FailureDetector::updateAttitudeStatus``): ``|roll|`` or
``|pitch|`` of the ZYX Euler angles beyond the limit, held for the trigger time. The SITL's own
failure detector reads the same defaults (:mod:`fxt_offboard.base.px4_failure`, one copy). Two
rules PX4 has no parameter for complete it: the vehicle farther than ``path_error_m`` from the
reference path for longer than ``path_error_s`` (the path: the straight segment from the previous
reference point to the current one), and ground contact (``z <= ground_z_m``, z up) faster than
``ground_speed_m_s``.
"""

from __future__ import annotations

from dataclasses import dataclass

from fxt_offboard.base.config import field
from fxt_offboard.base.px4_failure import FD_FAIL_DEG, FD_FAIL_TTRI_S
from fxt_offboard.mission.limits import TIME_LIMIT_S

__all__ = ["LossLimits"]


@dataclass(frozen=True)
class LossLimits:
    """The limits past which a run is ``lost_control`` (module docstring); an angle of 0 disables
    that test, as in PX4."""

    roll_deg: float = field(FD_FAIL_DEG, unit="deg", min=0.0, max=180.0, doc="PX4 FD_FAIL_R")
    pitch_deg: float = field(FD_FAIL_DEG, unit="deg", min=0.0, max=180.0, doc="PX4 FD_FAIL_P")
    roll_ttri_s: float = field(FD_FAIL_TTRI_S, unit="s", min=0.02, max=5.0, doc="PX4 FD_FAIL_R_TTRI")
    pitch_ttri_s: float = field(FD_FAIL_TTRI_S, unit="s", min=0.02, max=5.0, doc="PX4 FD_FAIL_P_TTRI")
    path_error_m: float = field(5.0, unit="m", gt=0.0, max=1e4,
                                doc="distance from the reference path beyond which the run is lost")
    path_error_s: float = field(1.0, unit="s", min=0.0, max=TIME_LIMIT_S, doc="... held this long")
    ground_z_m: float = field(0.0, unit="m", min=-1e4, max=1e4, doc="height of the ground (z up)")
    ground_speed_m_s: float = field(1.0, unit="m/s", gt=0.0, max=1e3,
                                    doc="ground contact faster than this is a crash")
