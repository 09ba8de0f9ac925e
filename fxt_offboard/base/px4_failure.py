"""PX4's failure-detector defaults, one copy: the SITL's FD_* parameters and the missions' outcome
rule (:mod:`fxt_offboard.mission.loss`) read them from here.

Source: src/modules/commander/failure_detector/failure_detector_params.c (PX4 v1.14).
"""

__all__ = ["FD_FAIL_DEG", "FD_FAIL_TTRI_S"]

#: FD_FAIL_R and FD_FAIL_P [deg]
FD_FAIL_DEG = 60.0
#: FD_FAIL_R_TTRI and FD_FAIL_P_TTRI [s]
FD_FAIL_TTRI_S = 0.3
