"""The simulated vehicle, apart from any mission flown on it (as Drake's ``SimulatorConfig`` stands
apart from the system it configures): the airframe, the truth model's scenario (inertia and mass
scales, motor lag, external disturbances), the sensors' noise and delay, the initial state, the
plant's integration rate and the autopilot's own loop rate.

The SITL server is configured by a :class:`VehicleConfig` alone; a mission names the vehicle it
flies (:attr:`fxt_offboard.mission.Mission.vehicle`: its airframe, ``[initial]``, ``[scenario]``,
``plant_rate_hz`` and ``autopilot_rate_hz``) and adds what only the offboard and the metrics need
(the references, its control rate, the metric windows). docs/design.md §2 gives the physics.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from fxt_offboard.base.airframe import Airframe
from fxt_offboard.base.config import check_fields, field
from fxt_offboard.plant.disturbances import Composite, Disturbance
from fxt_offboard.plant.dynamics import QuadrotorPlant

__all__ = ["VehicleConfig", "InitialState", "Sensors", "SensorNoise", "DEFAULT_LOOP_RATE_HZ"]

Vec3 = tuple[float, float, float]
_ZERO3: Vec3 = (0.0, 0.0, 0.0)
_POS_LIM = 1e4  # m
_VEL_LIM = 1e3  # m/s

#: the autopilot's loop rate when a vehicle does not say [Hz]: PX4 SITL's lockstep sensor rate
DEFAULT_LOOP_RATE_HZ = 250.0


@dataclass(frozen=True)
class InitialState:
    """State at t = 0. ``rotor_omega = None`` starts the rotors at the airframe's hover speed."""

    pos_enu: Vec3 = field(unit="m", min=-_POS_LIM, max=_POS_LIM)
    vel_enu: Vec3 = field(_ZERO3, unit="m/s", min=-_VEL_LIM, max=_VEL_LIM)
    euler_deg: Vec3 = field(_ZERO3, unit="deg, roll pitch yaw (ZYX)", min=-180.0, max=180.0)
    omega_flu: Vec3 = field(_ZERO3, unit="rad/s, body p q r", min=-1e3, max=1e3)
    rotor_omega: tuple[float, float, float, float] | None = field(None, unit="rad/s", min=0.0, max=1e5)

    @property
    def euler_rad(self) -> Vec3:
        """Initial roll, pitch, yaw [rad]."""
        r, p, y = self.euler_deg
        return (math.radians(r), math.radians(p), math.radians(y))


@dataclass(frozen=True)
class Sensors:
    """What the controller measures (docs/design.md §2.4): Gaussian noise on position, velocity,
    attitude and body rates (one standard deviation per quantity, every axis alike, from a seeded
    stream) and a measurement delay (rounded to the nearest whole loop period). All off by default."""

    pos_noise_m: float = field(0.0, unit="m", min=0.0, max=10.0)
    vel_noise_m_s: float = field(0.0, unit="m/s", min=0.0, max=10.0)
    att_noise_deg: float = field(0.0, unit="deg", min=0.0, max=30.0)
    rate_noise_rad_s: float = field(0.0, unit="rad/s", min=0.0, max=10.0)
    delay_s: float = field(0.0, unit="s", min=0.0, max=1.0)
    seed: int = field(0, doc="seed of the noise stream", min=0, max=2 ** 63 - 1)

    def __post_init__(self) -> None:
        check_fields(self)

    @property
    def noisy(self) -> bool:
        return any(s > 0.0 for s in (self.pos_noise_m, self.vel_noise_m_s, self.att_noise_deg, self.rate_noise_rad_s))

    def std(self) -> tuple[float, ...]:
        """Standard deviations of the 12 measured values: pos_enu[3] [m], vel_enu[3] [m/s], roll,
        pitch, yaw [rad], omega_flu[3] [rad/s]."""
        a = math.radians(self.att_noise_deg)
        return (self.pos_noise_m,) * 3 + (self.vel_noise_m_s,) * 3 + (a,) * 3 + (self.rate_noise_rad_s,) * 3

    def delay_ticks(self, dt: float) -> int:
        """The delay in whole periods of ``dt`` [s] (rounded)."""
        return int(round(self.delay_s / dt))


class SensorNoise:
    """The measurement noise, tick by tick: row ``k`` (12 values, the order of :meth:`Sensors.std`)
    is what tick ``k``'s measurement gets added, the same however the rows are asked for (a seeded
    stream read in order), so the in-process simulator and the SITL add the same noise to the same
    tick."""

    def __init__(self, sensors: Sensors):
        self.std = np.array(sensors.std())
        self.active = sensors.noisy
        self._rng = np.random.default_rng(sensors.seed)
        self._rows = np.zeros((0, 12))

    def rows(self, n: int) -> np.ndarray:
        """Rows 0..n-1 (an empty (0, 12) table when the sensors are noiseless)."""
        if not self.active:
            return np.zeros((0, 12))
        have = self._rows.shape[0]
        if n > have:
            more = self._rng.standard_normal((n - have, 12)) * self.std
            self._rows = np.concatenate([self._rows, more]) if have else more
        return self._rows[:n]

    def row(self, k: int) -> np.ndarray:
        """Row ``k`` (zeros when noiseless)."""
        if not self.active:
            return np.zeros(12)
        if k >= self._rows.shape[0]:
            self.rows(max(k + 1, 2 * self._rows.shape[0], 1024))
        return self._rows[k]


@dataclass(frozen=True)
class VehicleConfig:
    """One simulated vehicle: what the SITL serves and the in-process simulator flies.

    ``inertia_scale`` (a number or one per axis) and ``mass_scale`` make the plant's J and m from the
    airframe's nominal J0 and m0 (docs/design.md §2.1: the controllers keep the nominal values);
    ``motor_lag`` [s] is the rotors' first-order lag (0 = ideal); ``disturbance`` the external
    force and moment (docs/design.md §2.3); ``loop_rate_hz`` the rate of the autopilot's own loops
    (rate, attitude and position control, telemetry), whatever rate an offboard streams at.
    """

    name: str
    airframe: Airframe
    initial: InitialState
    plant_rate_hz: float = 1000.0
    loop_rate_hz: float = DEFAULT_LOOP_RATE_HZ
    inertia_scale: float | Vec3 = 1.0
    mass_scale: float = 1.0
    motor_lag: float = 0.0
    disturbance: Disturbance = dataclasses.field(default_factory=lambda: Composite([]))
    sensors: Sensors = Sensors()

    @property
    def plant_dt(self) -> float:
        """Plant integration step [s]."""
        return 1.0 / self.plant_rate_hz

    @property
    def loop_dt(self) -> float:
        """The autopilot's loop period [s]."""
        return 1.0 / self.loop_rate_hz

    def build_plant(self) -> QuadrotorPlant:
        """The truth model (docs/design.md §2): RK4 at the plant rate, the disturbance table on its
        half-step grid."""
        return QuadrotorPlant(self.airframe, self.inertia_scale, self.motor_lag, self.disturbance,
                              time_grid=0.5 * self.plant_dt, mass_scale=self.mass_scale)

    def initial_state(self, plant: QuadrotorPlant) -> list[float]:
        """The plant state vector at t = 0."""
        ini = self.initial
        return plant.initial_state(ini.pos_enu, ini.vel_enu, ini.euler_rad, ini.omega_flu, ini.rotor_omega)
