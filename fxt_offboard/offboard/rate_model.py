"""The autopilot's body-rate loop as the offboard models it, for the link-delay compensation of the
rates output (docs/design.md §16, "Link-delay compensation").

With ``--output rates`` the rotors are driven by the autopilot's rate loop, not by our controller:
to predict the state over the link's dead time the offboard must know what that loop does with the
rate setpoints already on their way. This is PX4's loop in its normalized form
(``mc_rate_control``: PID on the rate error with the derivative on the measured rate, low-passed at
IMU_DGYRO_CUTOFF, feed-forward, MC_*RATE_K, the integrator attenuated for large errors and frozen on
saturation), the normalized torque scaled by the airframe's full-scale torque (its rotor layout,
:data:`fxt_offboard.base.airframe.PLUS`, docs/design.md §1 item 4) and allocated to rotor speeds
(§8). The gains are the autopilot's own, read over MAVLink before the flight (:data:`RATE_PARAMS`;
PX4's defaults for any it does not answer:
:data:`~fxt_offboard.control.rate_control.PX4_RATE_DEFAULTS`, the copy the SITL's parameter table
reads too). It is a model of the other side of the link, as the predictor's nominal plant is of
the vehicle: the offboard never imports the autopilot (README, "The house: floors").

Pure: no sockets, no clocks.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from fxt_offboard.base.airframe import Airframe
from fxt_offboard.control.allocation import Allocator
from fxt_offboard.control.rate_control import (
    PX4_RATE_DEFAULTS,
    RateController,
    RateGains,
    rate_gains_from_params,
    torque_authority,
)

__all__ = ["RateLoopGains", "RateLoopModel", "RATE_PARAMS", "PX4_RATE_DEFAULTS"]

V3 = tuple[float, float, float]

RATE_PARAMS: tuple[str, ...] = tuple(PX4_RATE_DEFAULTS)
"""The autopilot's parameters the model reads (PX4 names and units)."""


@dataclass(frozen=True)
class RateLoopGains:
    """Per body axis (roll, pitch, yaw), K applied: P [1 per rad/s], I [1 per rad], D [1 per rad/s^2],
    FF [1 per rad/s], integrator limit [-]; the D low-pass cutoff [Hz] (0: none)."""

    p: V3
    i: V3
    d: V3
    ff: V3
    int_lim: V3
    d_cutoff: float

    @classmethod
    def from_params(cls, params: Mapping[str, float]) -> RateLoopGains:
        """From the autopilot's parameter values (PX4's defaults for the missing ones), as the
        autopilot's law reads them (:func:`~fxt_offboard.control.rate_control.rate_gains_from_params`)."""
        g = rate_gains_from_params(params)
        return cls(g.p, g.i, g.d, g.ff, g.int_lim, g.d_cutoff)


class RateLoopModel:
    """Rate setpoint + collective thrust -> rotor speeds, one plant step at a time: the autopilot's
    law (:class:`~fxt_offboard.control.rate_control.RateController`, the one the SITL flies) with
    the gains read from the vehicle, then the allocation of §8."""

    def __init__(self, gains: RateLoopGains, airframe: Airframe):
        self.gains = gains
        law = RateGains(p=gains.p, i=gains.i, d=gains.d, int_lim=gains.int_lim, ff=gains.ff, d_cutoff=gains.d_cutoff)
        self.law = RateController(law, torque_authority(airframe.arm_length, airframe.thrust_coeff,
                                                        airframe.drag_coeff, airframe.omega_max))
        self.alloc = Allocator(airframe.arm_length, airframe.thrust_coeff, airframe.drag_coeff, airframe.omega_min,
                               airframe.omega_max)
        self.reset()

    def reset(self) -> None:
        self.law.reset()
        self._saturated = False

    def step(self, rate_sp_flu: Sequence[float], thrust: float, omega_flu: Sequence[float], h: float):
        """One step of ``h`` seconds: the rotor speeds [rad/s] the autopilot commands."""
        tq = self.law.step(rate_sp_flu, omega_flu, h, self._saturated)
        rotor, _, _, self._saturated = self.alloc.allocate(thrust, tq[0], tq[1], tq[2])
        return rotor
