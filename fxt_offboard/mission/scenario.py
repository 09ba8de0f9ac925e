"""A mission's truth model: the plant it flies (airframe, inertia scale, motor lag, disturbances),
its initial state and what its sensors add (noise, delay). The in-process simulator and the SITL
build their plant here, so both fly exactly the same physics."""

from __future__ import annotations

import math

import numpy as np

from fxt_offboard.mission.mission import Mission, Sensors
from sitl.plant.dynamics import QuadrotorPlant

__all__ = ["build_plant", "initial_plant_state", "disturbance_onsets", "SensorNoise", "delay_ticks"]


def build_plant(mission: Mission) -> QuadrotorPlant:
    """The truth model of a mission's scenario (airframe, inertia and mass scales, motor lag, disturbances)."""
    sc = mission.scenario
    return QuadrotorPlant(mission.airframe, sc.inertia_scale, sc.motor_lag, mission.build_disturbance(),
                          time_grid=0.5 * mission.plant_dt, mass_scale=sc.mass_scale)


def initial_plant_state(mission: Mission, plant: QuadrotorPlant) -> list[float]:
    """The plant state vector at t = 0 from the mission's ``[initial]`` table."""
    ini = mission.initial
    return plant.initial_state(ini.pos_enu, ini.vel_enu, tuple(math.radians(a) for a in ini.euler_deg),
                               ini.omega_flu, ini.rotor_omega)


def disturbance_onsets(mission: Mission) -> dict[str, float]:
    """Earliest onset of force-type (``onset_trans``) and moment-type (``onset_rot``) disturbances [s]."""
    out: dict[str, float] = {}
    parts = mission.build_disturbance()
    for d in getattr(parts, "parts", (parts,)):
        for key, kinds in (("onset_trans", ("force", "both")), ("onset_rot", ("moment", "both"))):
            if d.kind in kinds:
                out[key] = min(out.get(key, math.inf), d.onset)
    return out


class SensorNoise:
    """The mission's measurement noise, tick by tick: row ``k`` (12 values, the order of
    :meth:`~fxt_offboard.mission.mission.Sensors.std`) is what tick ``k``'s measurement gets added,
    the same however the rows are asked for (a seeded stream read in order), so the in-process
    simulator and the SITL add the same noise to the same tick."""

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


def delay_ticks(mission: Mission) -> int:
    """The measurement delay in whole control periods (``scenario.sensors.delay_s`` rounded)."""
    return int(round(mission.scenario.sensors.delay_s / mission.control_dt))
