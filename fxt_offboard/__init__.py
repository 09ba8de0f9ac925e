"""fxt-offboard: fixed-time filtered backstepping with adaptive fixed-time disturbance observers
(AFxTDOBC) and its baselines, flown in-process or over MAVLink."""

__version__ = "0.1.0"
