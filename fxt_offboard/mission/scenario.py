"""A mission's truth model: the plant of the vehicle it flies (:attr:`Mission.vehicle
<fxt_offboard.mission.mission.Mission.vehicle>`: airframe, inertia scale, motor lag, disturbances),
its initial state and what its sensors add (noise, delay). The in-process simulator builds its
plant here and the SITL from the same vehicle config, so both fly exactly the same physics."""

from __future__ import annotations

import math

from fxt_offboard.mission.mission import Mission
from fxt_offboard.plant.dynamics import QuadrotorPlant
from fxt_offboard.plant.vehicle_config import SensorNoise

__all__ = ["build_plant", "initial_plant_state", "disturbance_onsets", "SensorNoise", "delay_ticks"]


def build_plant(mission: Mission) -> QuadrotorPlant:
    """The truth model of a mission's vehicle (airframe, inertia and mass scales, motor lag, disturbances)."""
    return mission.vehicle.build_plant()


def initial_plant_state(mission: Mission, plant: QuadrotorPlant) -> list[float]:
    """The plant state vector at t = 0 from the mission's ``[initial]`` table."""
    return mission.vehicle.initial_state(plant)


def disturbance_onsets(mission: Mission) -> dict[str, float]:
    """Earliest onset of force-type (``onset_trans``) and moment-type (``onset_rot``) disturbances [s]."""
    out: dict[str, float] = {}
    parts = mission.build_disturbance()
    for d in getattr(parts, "parts", (parts,)):
        for key, kinds in (("onset_trans", ("force", "both")), ("onset_rot", ("moment", "both"))):
            if d.kind in kinds:
                out[key] = min(out.get(key, math.inf), d.onset)
    return out


def delay_ticks(mission: Mission) -> int:
    """The measurement delay in whole control periods (``scenario.sensors.delay_s`` rounded)."""
    return mission.scenario.sensors.delay_ticks(mission.control_dt)
