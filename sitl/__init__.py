"""Bundled software-in-the-loop vehicle: a PX4-like autopilot (``sitl.autopilot``) over the pure
6-DOF plant that the in-process simulator flies too (:mod:`fxt_offboard.plant`), configured by a
:class:`~fxt_offboard.plant.vehicle_config.VehicleConfig`."""
