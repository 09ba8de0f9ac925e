"""The uORB topics the SITL's flight log records, in PX4 v1.14's names and field names (the ones
Flight Review and PlotJuggler plot), each with PX4's default logging interval (``logged_topics.cpp``;
0: every update, here every control period or on change). Frames as on PX4: NED / FRD, SI, angles
in rad, latitude/longitude in degrees (``vehicle_global_position``, ``home_position``) or 1e-7
degrees (``vehicle_gps_position``). A subset of each topic's fields: those the SITL has a value for.
"""

from __future__ import annotations

from sitl.autopilot.ulog import Topic

__all__ = ["TOPICS", "INTERVALS_S", "NAV_STATE", "ARMING_STATE_STANDBY", "ARMING_STATE_ARMED"]

U64, F, D, U8, B, I32, U32, U16 = "uint64_t", "float", "double", "uint8_t", "bool", "int32_t", "uint32_t", "uint16_t"

# vehicle_status.nav_state values (PX4 vehicle_status.msg)
NAV_STATE = {"MANUAL": 0, "ALTCTL": 1, "POSCTL": 2, "AUTO.MISSION": 3, "AUTO.LOITER": 4, "AUTO.RTL": 5,
             "ACRO": 10, "TERMINATION": 13, "OFFBOARD": 14, "STABILIZED": 15, "AUTO.TAKEOFF": 17, "AUTO.LAND": 18,
             "ORBIT": 21}
ARMING_STATE_STANDBY, ARMING_STATE_ARMED = 1, 2


def _t(name: str, *fields: tuple[str, str]) -> Topic:
    return Topic(name, ((U64, "timestamp"), *fields))


TOPICS: tuple[Topic, ...] = (
    _t("vehicle_local_position", (U64, "timestamp_sample"), (B, "xy_valid"), (B, "z_valid"), (B, "v_xy_valid"),
       (B, "v_z_valid"), (F, "x"), (F, "y"), (F, "z"), (F, "vx"), (F, "vy"), (F, "vz"), (F, "z_deriv"),
       (F, "ax"), (F, "ay"), (F, "az"), (F, "heading"), (B, "xy_global"), (B, "z_global"),
       (D, "ref_lat"), (D, "ref_lon"), (F, "ref_alt"), (F, "eph"), (F, "epv"), (F, "evh"), (F, "evv")),
    _t("vehicle_local_position_setpoint", (F, "x"), (F, "y"), (F, "z"), (F, "yaw"), (F, "yawspeed"), (F, "vx"),
       (F, "vy"), (F, "vz"), (F, "acceleration[3]"), (F, "thrust[3]")),
    _t("vehicle_attitude", (U64, "timestamp_sample"), (F, "q[4]"), (F, "delta_q_reset[4]"),
       (U8, "quat_reset_counter")),
    _t("vehicle_attitude_setpoint", (F, "yaw_sp_move_rate"), (F, "q_d[4]"), (F, "thrust_body[3]")),
    _t("vehicle_angular_velocity", (U64, "timestamp_sample"), (F, "xyz[3]"), (F, "xyz_derivative[3]")),
    _t("vehicle_rates_setpoint", (F, "roll"), (F, "pitch"), (F, "yaw"), (F, "thrust_body[3]"),
       (B, "reset_integral")),
    _t("vehicle_thrust_setpoint", (U64, "timestamp_sample"), (F, "xyz[3]")),
    _t("vehicle_torque_setpoint", (U64, "timestamp_sample"), (F, "xyz[3]")),
    _t("actuator_motors", (U64, "timestamp_sample"), (U16, "reversible_flags"), (F, "control[12]")),
    _t("actuator_outputs", (U32, "noutputs"), (F, "output[16]")),
    _t("sensor_combined", (F, "gyro_rad[3]"), (U32, "gyro_integral_dt"), (I32, "accelerometer_timestamp_relative"),
       (F, "accelerometer_m_s2[3]"), (U32, "accelerometer_integral_dt")),
    _t("vehicle_global_position", (U64, "timestamp_sample"), (D, "lat"), (D, "lon"), (F, "alt"), (F, "eph"),
       (F, "epv"), (B, "dead_reckoning")),
    _t("vehicle_gps_position", (U64, "timestamp_sample"), (I32, "lat"), (I32, "lon"), (I32, "alt"), (U8, "fix_type"),
       (F, "eph"), (F, "epv"), (F, "vel_m_s"), (F, "vel_n_m_s"), (F, "vel_e_m_s"), (F, "vel_d_m_s"), (F, "cog_rad"),
       (B, "vel_ned_valid"), (U8, "satellites_used")),
    _t("home_position", (D, "lat"), (D, "lon"), (F, "alt"), (F, "x"), (F, "y"), (F, "z"), (F, "yaw"),
       (B, "valid_alt"), (B, "valid_hpos"), (B, "valid_lpos"), (B, "manual_home")),
    _t("battery_status", (B, "connected"), (F, "voltage_v"), (F, "current_a"), (F, "current_average_a"),
       (F, "discharged_mah"), (F, "remaining"), (U8, "cell_count"), (U8, "warning")),
    _t("vehicle_status", (U64, "armed_time"), (U64, "takeoff_time"), (U8, "arming_state"), (U8, "nav_state"),
       (U8, "nav_state_user_intention"), (U8, "vehicle_type"), (B, "failsafe"), (U8, "system_type"),
       (U8, "system_id"), (U8, "component_id"), (B, "is_vtol"), (B, "pre_flight_checks_pass")),
    _t("vehicle_land_detected", (B, "freefall"), (B, "ground_contact"), (B, "maybe_landed"), (B, "landed"),
       (B, "in_descend"), (B, "has_low_throttle"), (B, "vertical_movement"), (B, "horizontal_movement")),
)

# PX4's default intervals [s]; 0: every control period (vehicle_status, vehicle_land_detected and
# home_position: on change, and vehicle_status at least once a second, as the commander publishes it)
INTERVALS_S: dict[str, float] = {
    "vehicle_local_position": 0.1, "vehicle_local_position_setpoint": 0.1, "vehicle_attitude": 0.05,
    "vehicle_attitude_setpoint": 0.05, "vehicle_angular_velocity": 0.02, "vehicle_rates_setpoint": 0.02,
    "vehicle_thrust_setpoint": 0.02, "vehicle_torque_setpoint": 0.02, "actuator_motors": 0.1,
    "actuator_outputs": 0.1, "sensor_combined": 0.0, "vehicle_global_position": 0.2, "vehicle_gps_position": 0.5,
    "home_position": 1.0, "battery_status": 0.2, "vehicle_status": 1.0, "vehicle_land_detected": 1.0,
}
