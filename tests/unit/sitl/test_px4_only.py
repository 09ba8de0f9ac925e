"""``--px4-only``: the SITL sends and accepts only what a real PX4 v1.14 does (docs/mavlink.md, "What
only the SITL does"): no ground truth, no ACTUATOR_OUTPUT_STATUS or ESC_STATUS, and
SET_ACTUATOR_CONTROL_TARGET (removed from PX4 in v1.14) is ignored."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as M

from fxt_offboard.mavlink.codec import ESC_STATUS
from fxt_offboard.mavlink.px4 import encode_param_value

from sitl_bench import Bench, Main, of_type

SITL_ONLY_IDS = {M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, ESC_STATUS.id}


def _ids(b: Bench, ticks: int) -> set[int]:
    """The message ids the autopilot sends over ``ticks`` control ticks (stepped as Bench.tick does)."""
    out = set()
    for _ in range(ticks):
        b.vehicle.step(b.now, b.ap.command(b.now), b.dt)
        b.k += 1
        b.ap.publish(b.now)
        b.ap.after_step(b.now)
        for d in b.gcs.pipe.recv_all():
            i = 0
            while i + 10 <= len(d):  # frame ids by header (ESC_STATUS is unknown to pymavlink's parser)
                out.add(d[i + 7] | d[i + 8] << 8 | d[i + 9] << 16)
                i += 12 + d[i + 1] + (13 if d[i + 2] & 1 else 0)
    return out


@pytest.mark.parametrize("px4_only", [False, True])
def test_only_the_sitl_streams_rotor_speeds_and_ground_truth(px4_only):
    b = Bench(px4_only=px4_only)
    results = [b.ack(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, 4000).result,
               b.ack(M.MAV_CMD_REQUEST_MESSAGE, ESC_STATUS.id).result]
    b.send(b.gcs.enc.param_set_encode(1, 1, b"SIM_GT_ENABLE", encode_param_value(1, M.MAV_PARAM_TYPE_INT32),
                                      M.MAV_PARAM_TYPE_INT32))
    assert b.ap.params["SIM_GT_ENABLE"] == 1
    ids = _ids(b, 50)
    if px4_only:
        assert results == [M.MAV_RESULT_UNSUPPORTED] * 2
        assert not ids & SITL_ONLY_IDS and M.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY not in ids
    else:
        assert results == [M.MAV_RESULT_ACCEPTED] * 2
        assert ids >= SITL_ONLY_IDS and M.MAVLINK_MSG_ID_DEBUG_FLOAT_ARRAY in ids
    # what a PX4 streams either way
    assert {M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_GPS_RAW_INT} <= ids


def test_px4_only_ignores_actuator_setpoints_and_flies_rates():
    b = Bench(px4_only=True)
    b.tick(10, b.motors)
    # motors setpoints are no offboard setpoints to a PX4 v1.14: OFFBOARD is refused
    assert b.set_mode(Main.OFFBOARD) == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert b.ap.counters.setpoints == 0
    b.tick(10, lambda: b.rates(thrust=0.6))
    assert b.set_mode(Main.OFFBOARD) == M.MAV_RESULT_ACCEPTED
    assert b.arm() == M.MAV_RESULT_ACCEPTED
    sent = b.tick(50, lambda: b.rates(thrust=0.6))
    assert of_type(sent, "ATTITUDE") and b.ap.commander.armed
