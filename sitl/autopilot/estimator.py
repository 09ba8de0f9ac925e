"""What the bundled autopilot streams as its state estimate (docs/design.md §2.4): the plant state
``delay`` loop periods ago, plus the vehicle's measurement noise of the tick, the same noise the
in-process simulator adds at the same tick (:class:`fxt_offboard.plant.vehicle_config.SensorNoise`).
Without noise and delay it is the plant state itself, bit for bit.

The autopilot's own loops (position cascade, navigator, land detector) fly on the true state, as
with a perfect estimator; only what leaves on the link is measured.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

from fxt_offboard.base.rotations import euler_zyx_from_quat, quat_from_euler_zyx
from fxt_offboard.plant.vehicle_config import SensorNoise, Sensors

__all__ = ["Estimator"]

V3 = tuple[float, float, float]


class Estimator:
    """One tick's estimate: :meth:`update` after every loop period with the plant state."""

    def __init__(self, sensors: Sensors, loop_dt: float, initial_state: Sequence[float]):
        self.sensors = sensors
        self.delay = sensors.delay_ticks(loop_dt)
        self.initial_state = list(initial_state)
        self.reset()

    def reset(self) -> None:
        self.noise = SensorNoise(self.sensors)
        self._hist: deque[list[float]] = deque(maxlen=self.delay + 1)
        self.k = -1
        self.update(self.initial_state)

    def update(self, x: Sequence[float]) -> None:
        """The estimate of the next tick (tick 0 at boot) from the plant state ``x`` reached there."""
        self.k += 1
        self._hist.append(list(x))
        src = self._hist[0]  # the state `delay` ticks ago (the initial one before that)
        self.pos: V3 = (src[0], src[1], src[2])
        self.vel: V3 = (src[3], src[4], src[5])
        self.q = (src[6], src[7], src[8], src[9])
        self.omega: V3 = (src[10], src[11], src[12])
        self.euler: V3 = euler_zyx_from_quat(self.q)
        if self.noise.active:
            n = self.noise.row(self.k).tolist()
            self.pos = (self.pos[0] + n[0], self.pos[1] + n[1], self.pos[2] + n[2])
            self.vel = (self.vel[0] + n[3], self.vel[1] + n[4], self.vel[2] + n[5])
            self.euler = (self.euler[0] + n[6], self.euler[1] + n[7], self.euler[2] + n[8])
            self.q = quat_from_euler_zyx(*self.euler)
            self.omega = (self.omega[0] + n[9], self.omega[1] + n[10], self.omega[2] + n[11])

    @property
    def yaw(self) -> float:
        return self.euler[2]
