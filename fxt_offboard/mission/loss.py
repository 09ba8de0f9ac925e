"""When a flight counts as lost: the ``[outcome]`` table of a mission (docs/design.md §13.6).

The attitude rule is PX4's failure detector with PX4's defaults (``FD_FAIL_R``, ``FD_FAIL_P``,
``FD_FAIL_R_TTRI``, ``FD_FAIL_P_TTRI`` in src/modules/commander/failure_detector/
failure_detector_params.c; the test in ``FailureDetector::updateAttitudeStatus``): ``|roll|`` or
``|pitch|`` of the ZYX Euler angles beyond the limit, held for the trigger time. The SITL's own
failure detector reads the same defaults (:mod:`fxt_offboard.base.px4_failure`, one copy). Two
rules PX4 has no parameter for complete it: the vehicle farther from the reference path than
``path_error_m`` plus ``path_error_frac`` of the step's length, for longer than ``path_error_s``
(the path: the straight segment from the previous reference point to the current one; the share of
the step leaves a large step room to overshoot), and ground contact (``z <= ground_z_m``, z up)
faster than ``ground_speed_m_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fxt_offboard.base.config import field
from fxt_offboard.base.px4_failure import FD_FAIL_DEG, FD_FAIL_TTRI_S, Hysteresis
from fxt_offboard.mission.limits import TIME_LIMIT_S

__all__ = ["LossLimits", "LossWatch", "tilt_reason", "path_reason", "ground_reason", "loss_rule"]


@dataclass(frozen=True)
class LossLimits:
    """The limits past which a run is ``lost_control`` (module docstring); an angle of 0 disables
    that test, as in PX4."""

    roll_deg: float = field(FD_FAIL_DEG, unit="deg", min=0.0, max=180.0, doc="PX4 FD_FAIL_R")
    pitch_deg: float = field(FD_FAIL_DEG, unit="deg", min=0.0, max=180.0, doc="PX4 FD_FAIL_P")
    roll_ttri_s: float = field(FD_FAIL_TTRI_S, unit="s", min=0.02, max=5.0, doc="PX4 FD_FAIL_R_TTRI")
    pitch_ttri_s: float = field(FD_FAIL_TTRI_S, unit="s", min=0.02, max=5.0, doc="PX4 FD_FAIL_P_TTRI")
    path_error_m: float = field(5.0, unit="m", gt=0.0, max=1e4,
                                doc="distance from the reference path beyond which the run is lost ...")
    path_error_frac: float = field(0.5, min=0.0, max=100.0, doc="... plus this share of the step's length")
    path_error_s: float = field(1.0, unit="s", min=0.0, max=TIME_LIMIT_S, doc="... held this long")
    ground_z_m: float = field(0.0, unit="m", min=-1e4, max=1e4, doc="height of the ground (z up)")
    ground_speed_m_s: float = field(1.0, unit="m/s", gt=0.0, max=1e3,
                                    doc="ground contact faster than this is a crash")


# the words each rule's reason carries (written by the three functions below, read by loss_rule)
_TILT, _PATH, _GROUND = "deg beyond", "from the reference path", "hit the ground"


def tilt_reason(name: str, deg: float, limit_deg: float, hold_s: float) -> str:
    """Why the attitude rule fired (the same words whoever applies it)."""
    return f"{name} {deg:.0f} {_TILT} {limit_deg:g} deg for {hold_s:g} s"


def path_reason(dist_m: float, hold_s: float, bound_m: float) -> str:
    """Why the path rule fired."""
    where = f"{dist_m / 1e3:.3g} km" if dist_m >= 1e3 else f"{dist_m:.3g} m"
    return f"{where} {_PATH} for {hold_s:g} s (limit {bound_m:.3g} m)"


def ground_reason(speed_m_s: float) -> str:
    """Why the ground rule fired."""
    return f"{_GROUND} at {speed_m_s:.1f} m/s"


def loss_rule(reason: str | None) -> str | None:
    """Which rule a reason written above names: ``"tilt"``, ``"path"`` or ``"ground"`` (None for
    any other reason, or none)."""
    for words, rule in ((_GROUND, "ground"), (_PATH, "path"), (_TILT, "tilt")):
        if reason and words in reason:
            return rule
    return None


class LossWatch:
    """The rules of :class:`LossLimits` applied one state at a time (the offboard's view while it
    flies; :func:`fxt_offboard.analysis.outcome.detect_outcome` applies them to a whole record, and
    a test holds the two to the same answer). ``update`` returns why the run is lost, or None."""

    def __init__(self, limits: LossLimits):
        self.lim = limits
        self._held = {"roll": Hysteresis(), "pitch": Hysteresis(), "path": Hysteresis()}
        self._ref: tuple[float, float, float] | None = None
        self._prev_ref: tuple[float, float, float] | None = None

    def _path_distance(self, pos, ref) -> tuple[float, float]:
        """(distance from the path, length of the path's segment)."""
        ref = (float(ref[0]), float(ref[1]), float(ref[2]))
        if self._ref is None:
            self._ref = self._prev_ref = ref
        elif ref != self._ref:
            self._prev_ref, self._ref = self._ref, ref
        a = self._prev_ref
        assert a is not None
        ab = [ref[i] - a[i] for i in range(3)]
        ap = [float(pos[i]) - a[i] for i in range(3)]
        den = sum(v * v for v in ab)
        u = min(1.0, max(0.0, sum(ap[i] * ab[i] for i in range(3)) / den)) if den > 0.0 else 0.0
        return math.sqrt(sum((ap[i] - u * ab[i]) ** 2 for i in range(3))), math.sqrt(den)

    def update(self, t: float, pos, vel, euler, ref_pos) -> str | None:
        lim = self.lim
        for key, ang, deg, hold in (("roll", euler[0], lim.roll_deg, lim.roll_ttri_s),
                                    ("pitch", euler[1], lim.pitch_deg, lim.pitch_ttri_s)):
            a = math.degrees(abs(ang))
            if deg > 0.0 and self._held[key].update(a > deg, t, hold):
                return tilt_reason(key, a, deg, hold)
        d, length = self._path_distance(pos, ref_pos)
        bound = lim.path_error_m + lim.path_error_frac * length
        if self._held["path"].update(d > bound, t, lim.path_error_s):
            return path_reason(d, lim.path_error_s, bound)
        speed = math.sqrt(sum(float(v) ** 2 for v in vel))
        if float(pos[2]) <= lim.ground_z_m and speed > lim.ground_speed_m_s:
            return ground_reason(speed)
        return None
