"""MC_AIRMODE in the SITL's mixer: at low thrust a roll demand is served by raising the collective,
without airmode the clip at the lower rotor limit takes half of the torque away."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as M

from fxt_offboard.mavlink.px4 import Main

from sitl_bench import Bench


def _roll_rate_after_a_low_thrust_roll_demand(airmode: int) -> float:
    b = Bench({"MC_AIRMODE": airmode})
    b.rates((0.0, 0.0, 0.0), 0.02)
    assert b.set_mode(Main.OFFBOARD) == M.MAV_RESULT_ACCEPTED and b.arm() == M.MAV_RESULT_ACCEPTED
    b.tick(int(0.1 / b.dt), feed=lambda: b.rates((6.0, 0.0, 0.0), 0.02))
    return b.vehicle.omega[0]


def test_airmode_rolls_at_low_thrust_where_the_plain_mixer_cannot():
    plain, air = _roll_rate_after_a_low_thrust_roll_demand(0), _roll_rate_after_a_low_thrust_roll_demand(1)
    assert air > 1.2 * plain > 0.0, (plain, air)  # (measured: 5.47 against 4.41 rad/s after 0.1 s)


@pytest.mark.parametrize("value, on", [(0, False), (1, True), (2, True)])
def test_the_parameter_switches_the_mixer(value, on):
    assert Bench({"MC_AIRMODE": value}).vehicle.alloc.airmode is on
