"""Link-delay compensation for the real-time outputs (a Smith-predictor-style state prediction,
docs/design.md §16).

Over a link with latency, the state the offboard receives is old and the rotor speeds it sends act
later still: with 20 ms each way the cascade sees about 45 ms of dead time, which the stiff attitude
loop of the recommended profile does not tolerate (the paper does not consider a link). The
predictor propagates the measured state over that dead time with the controller's own nominal model
(the airframe's nominal inertia, no disturbance) and the commands already on their way, so the
controller acts on the state its command will meet. Model errors (inertia mismatch, disturbances)
are left to the feedback and the observers, as usual.

The commands in flight are rotor speeds (``motors``), or with a ``rate_loop``
(:class:`~fxt_offboard.offboard.rate_model.RateLoopModel`, ``rates``) body-rate setpoints and
thrusts, which the modelled autopilot rate loop turns into rotor speeds at every plant step of the
prediction, as the autopilot does on the vehicle. The model's integrator starts at zero in every
prediction: on the nominal plant without disturbance there is nothing for it to hold.

Pure: no sockets, no clocks. Times are the autopilot's (simulated) seconds; the caller estimates the
dead time (e.g. from TIMESYNC round trips) and says when each command will take effect.
"""

from __future__ import annotations

import bisect
import math
from collections import deque

from fxt_offboard.base.airframe import Airframe
from fxt_offboard.base.rotations import euler_zyx_from_quat
from fxt_offboard.control.controllers import VehicleState
from fxt_offboard.offboard.rate_model import RateLoopModel
from fxt_offboard.plant.dynamics import QuadrotorPlant

__all__ = ["DelayPredictor"]


class DelayPredictor:
    """Predicts ``VehicleState`` forward under the commands in flight, in steps of at most ``step``
    seconds (with a rate loop: the autopilot's rate-loop period, the plant step)."""

    def __init__(self, airframe: Airframe, step: float, max_horizon: float = 0.5,
                 rate_loop: RateLoopModel | None = None):
        if not step > 0.0:
            raise ValueError("step must be > 0")
        self.plant = QuadrotorPlant(airframe)  # nominal: J0, ideal rotors, no disturbance
        self.step_s = float(step)
        self.max_horizon = float(max_horizon)
        self.rate_loop = rate_loop
        self._t: deque[float] = deque()
        self._u: deque[tuple] = deque()

    def reset(self) -> None:
        self._t.clear()
        self._u.clear()

    def record(self, t_apply: float, command) -> None:
        """A command that takes effect at ``t_apply`` (commands must come in time order): four rotor
        speeds [rad/s], or with a rate loop ``(rate_sp_flu, thrust_n)`` ([rad/s] FLU, [N])."""
        if self._t and t_apply < self._t[-1]:
            t_apply = self._t[-1]
        self._t.append(t_apply)
        self._u.append(tuple(command))
        while len(self._t) > 2 and self._t[1] < t_apply - 2.0 * self.max_horizon:
            self._t.popleft()
            self._u.popleft()

    def _command_at(self, t: float):
        i = bisect.bisect_right(self._t, t + 1e-9) - 1
        return self._u[i] if i >= 0 else None

    def predict(self, state: VehicleState, t_state: float, t_target: float) -> VehicleState:
        """The state at ``t_target`` from the one measured at ``t_state``."""
        horizon = t_target - t_state
        if horizon <= 0.0 or not self._t:
            return state
        horizon = min(horizon, self.max_horizon)
        p = self.plant
        x = p.initial_state(state.pos, state.vel, state.euler, state.omega)
        t = t_state
        n = max(1, int(math.ceil(horizon / self.step_s - 1e-9)))
        h = horizon / n
        rl = self.rate_loop
        if rl is not None:
            rl.reset()
        for _ in range(n):
            u = self._command_at(t)
            if u is None:
                return state
            if rl is not None:
                u = rl.step(u[0], u[1], (x[10], x[11], x[12]), h)
            x = p.step(t, x, u, h)
            t += h
        if not math.isfinite(sum(x)):
            return state
        return VehicleState((x[0], x[1], x[2]), (x[3], x[4], x[5]), euler_zyx_from_quat(x[6:10]), (x[10], x[11], x[12]))
