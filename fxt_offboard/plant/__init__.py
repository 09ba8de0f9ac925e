"""The plant: pure 6-DOF quadrotor dynamics and disturbance models (no sockets, no clocks, no
MAVLink)."""
