"""Bundled software-in-the-loop quadrotor: pure 6-DOF plant (this package's dynamics) and,
around it, the autopilot face."""
