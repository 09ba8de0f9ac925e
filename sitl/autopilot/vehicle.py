"""The simulated vehicle behind the autopilot face: plant + the autopilot's inner stack (PX4-like
body-rate loop, position/attitude cascade, mixer) + a ground. Pure: no sockets, no clocks, no MAVLink.

The autopilot decides *what* to fly (a :class:`VehicleCommand` per loop period); the vehicle
flies it: direct rotor speeds are held over the period (exactly as the in-process simulation does),
rate and attitude setpoints go through the rate loop at the plant rate.

Ground: a flat floor at ``ground_z`` (paper frame, z up). Contact is a projection after each plant
step (the floor stops downward motion and levels the vehicle); ``on_ground`` reports it. Before the
first arming the vehicle is held at its initial state (a launch hold: the mission may start in the
air, as the paper's does), so the time spent connecting, switching modes and arming does not move it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from fxt_offboard.base.rotations import euler_zyx_from_quat, quat_from_euler_zyx
from fxt_offboard.control.allocation import Allocator
from fxt_offboard.control.rate_control import RateController
from fxt_offboard.plant.dynamics import QuadrotorPlant
from sitl.autopilot.attitude_control import AttitudeController
from sitl.autopilot.estimator import Estimator
from sitl.autopilot.position_control import PositionController

__all__ = [
    "Vehicle",
    "VehicleCommand",
    "MotorsCommand",
    "RatesCommand",
    "AttitudeCommand",
    "PositionCommand",
    "IdleCommand",
]

V3 = tuple[float, float, float]


class VehicleCommand:
    """Base of what the autopilot asks the vehicle to do over one control period."""


@dataclass(frozen=True, slots=True)
class IdleCommand(VehicleCommand):
    """Disarmed: rotors stopped."""


@dataclass(frozen=True, slots=True)
class MotorsCommand(VehicleCommand):
    """Direct rotor speeds [rad/s], airframe order."""

    omega: tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class RatesCommand(VehicleCommand):
    """Body-rate setpoint (FLU, rad/s) and collective thrust [N], through the rate loop."""

    rate_sp: V3
    thrust: float


@dataclass(frozen=True, slots=True)
class AttitudeCommand(VehicleCommand):
    """Attitude setpoint (q_wxyz FLU->ENU) and collective thrust [N]."""

    q_sp: tuple[float, float, float, float]
    thrust: float
    yaw_rate_ff: float = 0.0


@dataclass(frozen=True, slots=True)
class PositionCommand(VehicleCommand):
    """Position and/or velocity setpoint in ENU (None, or a NaN component: that axis not given) and yaw
    (ENU, rad; NaN: hold the heading) for the autopilot's own cascade, with optional yaw-rate
    feed-forward [rad/s] and speed limits [m/s] for this command (cruise, climb, descent)."""

    pos_sp: V3 | None
    vel_sp: V3 | None
    yaw_sp: float
    yaw_rate: float = 0.0
    acc_sp: V3 | None = None
    speed_xy: float | None = None
    speed_up: float | None = None
    speed_down: float | None = None

    @property
    def wants_climb(self) -> bool:
        """Asks to go up (PX4's takeoff check: a position setpoint 0.2 m above, or a climb faster than 0.3 m/s)."""
        return False if self.vel_sp is None else (self.vel_sp[2] > 0.3)

    def climb_from(self, z: float) -> bool:
        """Asks to go up from altitude ``z`` [m, ENU]."""
        if self.pos_sp is not None and self.pos_sp[2] == self.pos_sp[2] and self.pos_sp[2] > z + 0.2:
            return True
        return self.wants_climb


class Vehicle:
    """Plant + inner stack + ground, advanced one control period at a time."""

    def __init__(
        self,
        plant: QuadrotorPlant,
        initial_state: Sequence[float],
        rate_ctrl: RateController,
        pos_ctrl: PositionController,
        att_ctrl: AttitudeController,
        plant_dt: float,
        ground_z: float = 0.0,
        estimator: Estimator | None = None,
    ):
        af = plant.airframe
        self.plant = plant
        self.initial_state = list(initial_state)
        self.rate_ctrl = rate_ctrl
        self.pos_ctrl = pos_ctrl
        self.att_ctrl = att_ctrl
        self.plant_dt = float(plant_dt)
        self.ground_z = float(ground_z)
        self.alloc = Allocator(af.arm_length, af.thrust_coeff, af.drag_coeff, af.omega_min, af.omega_max)
        self.thrust_max = af.thrust_max
        self.estimator = estimator
        self.reset()

    def reset(self) -> None:
        self.x = list(self.initial_state)
        self.held = True  # launch hold until the first arming
        self.rotor_cmd: tuple[float, float, float, float] = (self.x[13], self.x[14], self.x[15], self.x[16])
        self.saturated = False
        self.last_thrust = 0.0
        # the inner loop's setpoints of the last period (None where it did not run): what the flight
        # log records as vehicle_rates_setpoint and vehicle_attitude_setpoint
        self.rate_sp: V3 | None = None
        self.q_sp: tuple[float, float, float, float] | None = None
        self.on_ground = self.x[2] <= self.ground_z + 1e-6
        self.rate_ctrl.reset()
        self.pos_ctrl.reset()
        # ground truth at the start of the last period, computed on demand from (t, state, rotors)
        self._truth_at: tuple | None = None
        self._truth: tuple[float, ...] = (0.0,) * 12
        if self.estimator is not None:
            self.estimator.reset()

    # ------------------------------------------------------------------ state views (paper frame)
    @property
    def pos(self) -> V3:
        return (self.x[0], self.x[1], self.x[2])

    @property
    def vel(self) -> V3:
        return (self.x[3], self.x[4], self.x[5])

    @property
    def q(self) -> tuple[float, float, float, float]:
        return (self.x[6], self.x[7], self.x[8], self.x[9])

    @property
    def omega(self) -> V3:
        return (self.x[10], self.x[11], self.x[12])

    @property
    def rotor(self) -> tuple[float, float, float, float]:
        """Actual rotor speeds [rad/s] (the command with ideal rotors)."""
        if self.plant.motor_lag > 0.0:
            return (self.x[13], self.x[14], self.x[15], self.x[16])
        return self.rotor_cmd

    @property
    def euler(self) -> V3:
        return euler_zyx_from_quat(self.q)

    def release(self) -> None:
        """End the launch hold (called on arming)."""
        self.held = False

    # ------------------------------------------------------------------ stepping
    def step(self, t: float, cmd: VehicleCommand, dt: float) -> None:
        """Fly ``cmd`` over the control period [t, t + dt) (a whole number of plant steps), then
        update the streamed estimate.

        The vehicle keeps no clock of its own: the caller's ``t`` is the period's start.
        """
        self._fly_period(t, cmd, dt)
        if self.estimator is not None:
            self.estimator.update(self.x)

    def _fly_period(self, t: float, cmd: VehicleCommand, dt: float) -> None:
        h = self.plant_dt
        n = max(1, int(round(dt / h)))
        if self.held:
            self._truth_at = None
            self._truth = (0.0,) * 6 + tuple(self.plant.disturbance_at(t))
            return
        if isinstance(cmd, MotorsCommand):
            self._record_truth(t, cmd.omega)
            self.rotor_cmd = self.plant.clip_command(cmd.omega)
            self.saturated = any(w <= self.plant.airframe.omega_min or w >= self.plant.airframe.omega_max
                                 for w in cmd.omega)
            self.x = self.plant.advance(t, self.x, self.rotor_cmd, h, n)
            self._ground()
            self.rate_sp = self.q_sp = None
            return
        q_sp = None
        if isinstance(cmd, IdleCommand):
            rate_sp, thrust = None, 0.0
        elif isinstance(cmd, RatesCommand):
            rate_sp, thrust = cmd.rate_sp, cmd.thrust
        elif isinstance(cmd, AttitudeCommand):
            rate_sp = self.att_ctrl.step(cmd.q_sp, self.q, cmd.yaw_rate_ff)
            thrust, q_sp = cmd.thrust, cmd.q_sp
        elif isinstance(cmd, PositionCommand):
            thrust, rate_sp, q_sp = self.pos_ctrl.step(cmd.pos_sp, cmd.vel_sp, cmd.yaw_sp, self.pos, self.vel,
                                                    self.q, dt, yaw_rate_ff=cmd.yaw_rate, speed_up=cmd.speed_up,
                                                    speed_down=cmd.speed_down, speed_xy=cmd.speed_xy,
                                                    acc_ff=cmd.acc_sp)
        else:
            raise TypeError(f"unknown vehicle command {cmd!r}")
        thrust = min(max(thrust, 0.0), self.thrust_max)
        self.last_thrust = thrust
        self.rate_sp, self.q_sp = rate_sp, q_sp
        for k in range(n):
            tk = t + k * h
            if rate_sp is None:
                om = (0.0, 0.0, 0.0, 0.0)
                self.saturated = False
            else:
                tq = self.rate_ctrl.step(rate_sp, self.omega, h, saturated=self.saturated)
                om, _, _, self.saturated = self.alloc.allocate(thrust, tq[0], tq[1], tq[2])
            if k == 0:
                self._record_truth(tk, om)
            self.rotor_cmd = om
            self.x = self.plant.step(tk, self.x, om, h)
            self._ground()

    def _record_truth(self, t: float, om: Sequence[float]) -> None:
        # only remember where the period started; the truth is computed when asked for, after the
        # tick's state has gone out (off the lockstep critical path)
        self._truth_at = (t, list(self.x), tuple(om))

    @property
    def truth(self) -> tuple[float, ...]:
        """Ground truth at the start of the last period: linear acceleration (ENU, m/s^2), Euler-angle
        acceleration (rad/s^2), external force (ENU, N) and moment (FLU, N m)."""
        if self._truth_at is not None:
            t, x, om = self._truth_at
            self._truth_at = None
            self._truth = self.plant.truth(t, x, om)
        return self._truth

    def _ground(self) -> None:
        x = self.x
        gz = self.ground_z
        if x[2] > gz:
            self.on_ground = False
            return
        # on or below the floor: stop downward motion, level the airframe, keep the heading
        thrust_up = self.plant.thrust_torque(self.rotor)[0]
        weight = self.plant.mass * self.plant.airframe.gravity
        x[2] = gz
        if x[5] < 0.0 or thrust_up < weight:
            yaw = euler_zyx_from_quat(x[6:10])[2]
            x[3] = x[4] = x[5] = 0.0
            x[6:10] = list(quat_from_euler_zyx(0.0, 0.0, yaw))
            x[10] = x[11] = x[12] = 0.0
        self.on_ground = True

    @property
    def thrust_now(self) -> float:
        """Collective thrust of the actual rotor speeds [N]."""
        return self.plant.thrust_torque(self.rotor)[0]

