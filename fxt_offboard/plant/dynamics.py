"""Pure 6-DOF quadrotor dynamics (docs/design.md §2.2): Newton-Euler in body rates, quaternion attitude,
rotor thrust (2.3) and torques (2.5), gyroscopic term, optional first-order motor lag, fixed-step
RK4 with the rotor command held over the step.

Frames (the paper's, docs/design.md §1): inertial x, y, z with z **up** (ENU) and body x forward, y left,
z up (FLU); ``q_wxyz`` rotates body vectors into the inertial frame. MAVLink's NED/FRD is
converted elsewhere, never here.

State vector ``x`` (index constants below): ``pos_enu[3], vel_enu[3], q_wxyz[4], omega_flu[3],
rotor_omega[4]``; methods take any sequence and return lists of floats.

The arithmetic is the compiled core of :mod:`fxt_offboard.plant.kernels`; this class holds one plant's
parameters and disturbance table and calls it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from fxt_offboard.base.airframe import Airframe
from fxt_offboard.base.rotations import euler_zyx_from_quat, quat_from_euler_zyx
from fxt_offboard.plant import kernels as K
from fxt_offboard.plant.disturbances import Disturbance, NoDisturbance

__all__ = [
    "QuadrotorPlant",
    "POS",
    "VEL",
    "QUAT",
    "OMEGA",
    "ROTOR",
    "N_STATES",
]

POS = slice(0, 3)
VEL = slice(3, 6)
QUAT = slice(6, 10)
OMEGA = slice(10, 13)
ROTOR = slice(13, 17)
N_STATES = 17


class QuadrotorPlant:
    """Truth model of docs/design.md §2.2 for one airframe and one scenario.

    ``inertia_scale`` multiplies the airframe's nominal inertia (J = kJ J0, the paper's 30 %
    uncertainty), ``mass_scale`` its mass; ``motor_lag`` is the first-order rotor time constant [s] (0 = ideal rotors);
    ``disturbance`` adds external force (inertial) and moment (body); ``time_grid`` > 0 snaps
    disturbance times onto that grid (the half plant step; :func:`fxt_offboard.plant.kernels.disturbance_at`).
    """

    def __init__(
        self,
        airframe: Airframe,
        inertia_scale: float | Sequence[float] = 1.0,
        motor_lag: float = 0.0,
        disturbance: Disturbance | None = None,
        time_grid: float = 0.0,
        mass_scale: float = 1.0,
    ):
        if isinstance(inertia_scale, (int, float)):
            ks = (float(inertia_scale),) * 3
        else:
            ks = tuple(float(k) for k in inertia_scale)  # type: ignore[assignment]  # its length is checked below
        if len(ks) != 3 or not all(k > 0 and math.isfinite(k) for k in ks):
            raise ValueError("inertia_scale must be positive and finite")
        if not (mass_scale > 0.0 and math.isfinite(mass_scale)):
            raise ValueError("mass_scale must be positive and finite")
        if not (motor_lag >= 0.0 and math.isfinite(motor_lag)):
            raise ValueError("motor_lag must be >= 0 s")
        if not (time_grid >= 0.0 and math.isfinite(time_grid)):
            raise ValueError("time_grid must be >= 0 s")
        self.airframe = airframe
        self.inertia_scale = ks
        self.inertia = tuple(k * j for k, j in zip(ks, airframe.inertia))
        self.mass = float(mass_scale) * airframe.mass
        self.motor_lag = float(motor_lag)
        self.disturbance = disturbance if disturbance is not None else NoDisturbance()
        self.has_drag = any(c > 0.0 for c in airframe.linear_drag)
        self.params = plant_params(airframe, self.inertia, self.motor_lag, time_grid, self.mass)
        self.dist_table = self.disturbance.table()
        self._x = np.empty(N_STATES)
        self._u = np.empty(4)
        self._xd = np.empty(N_STATES)
        K.advance.load()  # now, not at the first step of a real-time loop
        K.derivatives.load()
        K.truth.load()
        self._truth = np.empty(12)

    # ----------------------------------------------------------------------------- helpers
    def initial_state(
        self,
        pos_enu: Sequence[float] = (0.0, 0.0, 0.0),
        vel_enu: Sequence[float] = (0.0, 0.0, 0.0),
        euler: Sequence[float] = (0.0, 0.0, 0.0),
        omega_flu: Sequence[float] = (0.0, 0.0, 0.0),
        rotor_omega: Sequence[float] | None = None,
    ) -> list[float]:
        """A state vector; rotors default to the hover speed."""
        if rotor_omega is None:
            rotor_omega = (self.airframe.hover_omega,) * 4
        x = [*map(float, pos_enu), *map(float, vel_enu), *quat_from_euler_zyx(*euler),
             *map(float, omega_flu), *map(float, rotor_omega)]
        if len(x) != N_STATES or not all(math.isfinite(v) for v in x):
            raise ValueError("initial state must hold 17 finite numbers")
        return x

    def clip_command(self, u: Sequence[float]) -> tuple[float, float, float, float]:
        """Rotor-speed command -> what the ESCs can do, [omega_min, omega_max]; non-finite is an error."""
        if len(u) != 4:
            raise ValueError("rotor command needs 4 values")
        lo, hi = self.airframe.omega_min, self.airframe.omega_max
        out = []
        for w in u:
            if not math.isfinite(w):
                raise ValueError(f"non-finite rotor command {tuple(u)!r}")
            out.append(lo if w < lo else (hi if w > hi else w))
        return (out[0], out[1], out[2], out[3])

    def thrust_torque(self, om: Sequence[float]) -> tuple[float, float, float, float]:
        """Rotor speeds -> (T [N], tau_x, tau_y, tau_z [N m]) by (2.3) and (2.5)."""
        return K.thrust_torque(self.params, om[0], om[1], om[2], om[3])

    def disturbance_at(self, t: float) -> tuple[float, float, float, float, float, float]:
        """The external force (inertial, N) and moment (body, N m) the plant feels at ``t``."""
        return K.disturbance_at(self.dist_table, t, self.params[K.PP_GRID])

    # ----------------------------------------------------------------------------- dynamics
    def derivatives(self, t: float, x: Sequence[float], u: Sequence[float]) -> list[float]:
        """dx/dt for rotor command ``u`` [rad/s] (clipped to the rotor limits)."""
        self._x[:] = x
        self._u[:] = self.clip_command(u)
        K.derivatives(self.params, self.dist_table, t, self._x, self._u, self._xd)
        return self._xd.tolist()

    def truth(self, t: float, x: Sequence[float], u: Sequence[float]) -> tuple[float, ...]:
        """Linear acceleration (ENU), Euler-angle accelerations and external force (ENU) and moment
        (FLU) at ``t`` for rotor command ``u`` (:func:`fxt_offboard.plant.kernels.truth`): 12 values."""
        self._x[:] = x
        self._u[:] = u
        if not K.truth(self.params, self.dist_table, t, self._x, self._u, self._xd, self._truth):
            raise ValueError(f"non-finite rotor command {tuple(u)!r}")
        return tuple(self._truth.tolist())

    def step(self, t: float, x: Sequence[float], u: Sequence[float], h: float) -> list[float]:
        """One classic RK4 step of length ``h`` with ``u`` held (zero-order hold)."""
        return self.advance(t, x, u, h, 1)

    def advance(self, t: float, x: Sequence[float], u: Sequence[float], h: float, n: int) -> list[float]:
        """``n`` RK4 steps of length ``h`` from time ``t`` with ``u`` held over all of them
        (:func:`fxt_offboard.plant.kernels.advance`). A non-finite command is an error."""
        xa = self._x
        xa[:] = x
        self._u[:] = u
        if not K.advance(self.params, self.dist_table, t, xa, self._u, h, n):
            raise ValueError(f"non-finite rotor command {tuple(u)!r}")
        return xa.tolist()

    # ----------------------------------------------------------------------------- reporting
    @staticmethod
    def euler(x: Sequence[float]) -> tuple[float, float, float]:
        """ZYX Euler angles (phi, theta, psi) of a state [rad]."""
        return euler_zyx_from_quat(x[6:10])


def plant_params(airframe: Airframe, inertia: Sequence[float], motor_lag: float, time_grid: float,
                 mass: float | None = None) -> np.ndarray:
    """The plant parameter vector of :mod:`fxt_offboard.plant.kernels` (layout ``PP_*``); ``mass``
    defaults to the airframe's."""
    af = airframe
    pp = np.zeros(K.PP_SIZE)
    pp[K.PP_MASS] = af.mass if mass is None else mass
    pp[K.PP_GRAVITY], pp[K.PP_JR] = af.gravity, af.rotor_inertia
    pp[K.PP_J:K.PP_J + 3] = inertia
    pp[K.PP_RHO], pp[K.PP_LRHO], pp[K.PP_RHOBAR] = af.thrust_coeff, af.arm_length * af.thrust_coeff, af.drag_coeff
    pp[K.PP_OMEGA_MIN], pp[K.PP_OMEGA_MAX], pp[K.PP_LAG] = af.omega_min, af.omega_max, motor_lag
    pp[K.PP_DRAG:K.PP_DRAG + 3] = af.linear_drag
    pp[K.PP_GRID] = time_grid
    return pp
