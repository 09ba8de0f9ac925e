"""The paper's cascaded filtered-backstepping controllers behind one interface (docs/design.md §3–§11).

``AFXTDOBC``  fixed-time filtered backstepping + adaptive fixed-time disturbance observers
              ((3.3), (3.26), (3.41), (3.47), (3.60) with the Cn fix, observers (3.7)-(3.10), (3.52)-(3.55))
``ESOBC``     backstepping + linear extended-state observers (docs/design.md §9)
``FTBC``      finite-time backstepping, ``A sig_delta^alpha(e)`` (docs/design.md §9)
``BC``        plain backstepping (docs/design.md §9)

All four share the cascade: position loop -> (3.41) thrust/attitude -> attitude prefilter ->
attitude loop -> normalized-to-physical torque (docs/design.md §6.4) -> allocation (docs/design.md §8), and the same
fixed-time command filters. A controller is a pure object: ``reset()``, then ``step(t, state, ref,
dt)`` per tick; no I/O, no clocks. The laws themselves are the compiled tick of
:mod:`fxt_offboard.control.cascade`; this module turns a gain profile into its parameter vector
(:func:`controller_params`) and a tick's arrays into :class:`Command` and :class:`ControllerStatus`.

NaN policy: a non-finite measurement or reference (or a tilt beyond the Euler singularity) never
reaches the rotors: the tick is rejected without touching any internal state, and the last valid
command is repeated (the hover command if there was none); ``Command.valid`` is False and
``invalid_ticks`` counts such ticks. A finite input so large that a fractional power overflows is
handled the same way, and the filters and observers are re-initialized from the next valid tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from fxt_offboard.base.airframe import Airframe
from fxt_offboard.control import cascade as C
from fxt_offboard.control.gains import Profile
from fxt_offboard.control.observers import afxtdo_gains, eso_betas, settling_bound
from fxt_offboard.control.registry import ExternalController, build_external
from fxt_offboard.control.sig import STAB_FXT, STAB_LINEAR, STAB_POWER

__all__ = [
    "CONTROLLERS",
    "VehicleState",
    "Reference",
    "Command",
    "ControllerStatus",
    "CascadeController",
    "Controller",
    "make_controller",
    "controller_params",
]

V3 = tuple[float, float, float]
CONTROLLERS = ("afxtdobc", "esobc", "ftbc", "bc")
_NAN3 = (math.nan, math.nan, math.nan)
_NAN4 = (math.nan,) * 4


@dataclass(frozen=True, slots=True)
class VehicleState:
    """Measured state in the paper frame (z up; body x fwd, y left, z up)."""

    pos: V3
    vel: V3
    euler: V3  # roll, pitch, yaw [rad]
    omega: V3  # body rates [rad/s]
    rotor: tuple[float, float, float, float] | None = None  # measured rotor speeds [rad/s], when there are


@dataclass(frozen=True, slots=True)
class Reference:
    pos: V3
    vel: V3 = (0.0, 0.0, 0.0)
    yaw: float = 0.0
    yaw_rate: float = 0.0


@dataclass(frozen=True, slots=True)
class Command:
    """One tick's output: thrust [N], body torque [N m], rotor speeds [rad/s], body-rate setpoint."""

    thrust: float
    torque: V3
    rotor: tuple[float, float, float, float]
    rate_sp: V3  # body rates a rate controller should track [rad/s] (= W(eta) w_d)
    thrust_sp: float  # collective thrust the position loop asks for, before allocation [N]
    saturated: bool
    valid: bool


@dataclass(slots=True)
class ControllerStatus:
    """Internal signals of the last tick (telemetry; NaN where a controller has no such signal)."""

    euler_cmd: V3 = _NAN3  # eta_c from (3.41)
    euler_des: V3 = _NAN3  # prefiltered eta_d
    euler_des_rate: V3 = _NAN3
    vel_des: V3 = _NAN3  # v_d of the command filter
    d_hat_trans: V3 = _NAN3  # [m/s^2]
    d_hat_rot: V3 = _NAN3  # [rad/s^2]
    trans_model: V3 = _NAN3  # observer model acceleration (T_app/m) R e3 - g e3
    rot_model: V3 = _NAN3  # tau_n_app - Cn
    h_hat_trans: V3 = _NAN3
    h_hat_rot: V3 = _NAN3
    tilt_limited: bool = False


_KINDS = {"afxtdobc": C.KIND_AFXTDOBC, "esobc": C.KIND_ESOBC, "ftbc": C.KIND_FTBC, "bc": C.KIND_BC}


def _stab_row(kind: int, k: float, b: float, a: float, b_exp: float, delta: float) -> tuple[float, ...]:
    if not delta >= 0.0:
        raise ValueError("delta must be >= 0")
    k_lin = k * delta ** (a - 1.0) if (delta > 0.0 and kind != STAB_LINEAR) else 0.0
    return (float(kind), k, b, a, b_exp, delta, k_lin)


def controller_params(name: str, airframe: Airframe, profile: Profile) -> tuple[np.ndarray, float | None]:
    """The parameter vector ``cp`` of :mod:`fxt_offboard.control.cascade` for a controller, an
    airframe's nominal model and a gain profile, and the observers' fixed-time bound T_ob (None
    without observers)."""
    name = name.lower()
    if name not in _KINDS:
        raise ValueError(f"unknown controller {name!r}; choose from {list(CONTROLLERS)}")
    af = airframe
    c = profile.common
    a, b = c.p / c.q, c.q / c.p
    cp = np.zeros(C.CP_SIZE)
    cp[C.CP_KIND] = _KINDS[name]
    cp[C.CP_MASS], cp[C.CP_GRAVITY], cp[C.CP_JR] = af.mass, af.gravity, af.rotor_inertia
    cp[C.CP_J0:C.CP_J0 + 3] = af.inertia
    cp[C.CP_L], cp[C.CP_RHO], cp[C.CP_RHOBAR] = af.arm_length, af.thrust_coeff, af.drag_coeff
    cp[C.CP_LO2], cp[C.CP_HI2] = af.omega_min * af.omega_min, af.omega_max * af.omega_max
    cp[C.CP_HOVER] = af.hover_omega
    cp[C.CP_PSI_MEAS], cp[C.CP_CORIOLIS], cp[C.CP_GYRO] = c.use_psi_meas, c.coriolis, c.gyro_comp
    cp[C.CP_CLAMP] = c.filt_disc == "clamp"
    cp[C.CP_MEAS_ROTOR] = c.observer_rotors == "measured"
    cp[C.CP_AIRMODE] = c.airmode
    cp[C.CP_A], cp[C.CP_B] = a, b
    cp[C.CP_FZ_MIN], cp[C.CP_TILT_MAX], cp[C.CP_WF] = c.fz_min_g * af.gravity, c.tilt_max, c.prefilter_wf
    t_ob = None
    obs_t = obs_r = C.OBS_NONE
    if name == "afxtdobc":
        g = profile.afxtdobc
        assert g is not None  # required by Profile.__post_init__
        pos, att = g.position, g.attitude
        rows = [_stab_row(STAB_FXT, k[i], bb[i], a, b, loop.delta)
                for loop, k, bb in ((pos, pos.k1, pos.b1), (pos, pos.k2, pos.b2), (att, att.k1, att.b1),
                                    (att, att.k2, att.b2)) for i in range(3)]
        sig_pos, sig_att = pos.sigma, att.sigma
        obs_t = obs_r = C.OBS_AFXTDO
        for base, o in ((C.CP_OBS_T, g.observer_trans), (C.CP_OBS_R, g.observer_rot)):
            gains = afxtdo_gains(o.kappa1, o.kappa2, o.r0, c.p, c.q, o.formula, o.eps, o.l1, o.l2, o.r1)
            cp[base + 2:base + 2 + 3 * 7] = gains.row() * 3
        t_ob = settling_bound(g.observer_trans.kappa1, g.observer_trans.kappa2, c.p, c.q)
        cp[C.CP_SAT_V], cp[C.CP_SAT_A], cp[C.CP_SHAPE_T] = pos.v_max, pos.a_brake, pos.t_shape
    else:
        bl = profile.baseline
        assert bl is not None  # required by Profile.__post_init__
        lpos, latt = bl.position, bl.attitude
        if name == "ftbc":
            ft = profile.ftbc
            kind, alpha, dp, da = STAB_POWER, ft.alpha, ft.delta_pos, ft.delta_att
        else:
            kind, alpha, dp, da = STAB_LINEAR, 1.0, 0.0, 0.0
        rows = [_stab_row(kind, k[i], 0.0, alpha, 5.0 / 3.0, d)
                for k, d in ((lpos.a1, dp), (lpos.a2, dp), (latt.a1, da), (latt.a2, da)) for i in range(3)]
        sig_pos, sig_att = lpos.sigma, latt.sigma
        if name == "esobc":
            e = profile.esobc
            obs_t = obs_r = C.OBS_ESO
            for base, w_o in ((C.CP_OBS_T, e.w_o_pos), (C.CP_OBS_R, e.w_o_att)):
                cp[base + 2 + 3 * 7:base + C.OBS_COLS] = eso_betas(e.mode, w_o, e.poles, e.literal) * 3
            cp[C.CP_OBS_R + 1] = 1.0  # the yaw output error wraps
    if len(sig_pos) != 3 or not all(v > 0.0 for v in (*sig_pos, *sig_att)):
        raise ValueError("sigma must hold 3 positive time constants")
    cp[C.CP_ISIG_POS:C.CP_ISIG_POS + 3] = [1.0 / v for v in sig_pos]
    cp[C.CP_ISIG_ATT:C.CP_ISIG_ATT + 3] = [1.0 / v for v in sig_att]
    cp[C.CP_STAB:C.CP_STAB + 12 * C.STAB_COLS] = np.array(rows).ravel()
    cp[C.CP_OBS_T], cp[C.CP_OBS_R] = obs_t, obs_r
    cp[C.CP_QTAU] = c.q_tau if obs_t != C.OBS_NONE else 0.0
    return cp, t_ob


def _v3(a: np.ndarray, i: int) -> V3:
    return (float(a[i]), float(a[i + 1]), float(a[i + 2]))


class CascadeController:
    """One cascaded controller of docs/design.md §3; see :func:`make_controller` for the four variants.

    ``cp``/``cs`` are its parameter and state vectors (:mod:`fxt_offboard.control.cascade`); ``step``
    runs the compiled tick on them.
    """

    def __init__(self, name: str, airframe: Airframe, profile: Profile):
        self.name = name.lower()
        self.airframe = airframe
        self.profile = profile
        self.cp, self.t_ob_bound = controller_params(self.name, airframe, profile)
        self.cs = np.zeros(C.CS_SIZE)
        self._in = np.zeros(C.IN_SIZE)
        self._out = np.full(C.OUT_SIZE, math.nan)
        self._status: ControllerStatus | None = ControllerStatus()
        self._step = C.cascade_step.load()  # now, not at the first tick of a real-time loop

    @property
    def invalid_ticks(self) -> int:
        """Ticks rejected by the NaN policy so far."""
        return int(self.cs[C.CS_INVALID])

    def reset(self) -> None:
        """Forget all filter and observer states; the next tick initializes them (docs/design.md §11)."""
        C.cascade_reset(self.cs)
        self.cs[C.CS_HAS_LAST] = 0.0
        self._out[:] = math.nan
        self._status = ControllerStatus()

    @property
    def status(self) -> ControllerStatus:
        """The internal signals of the last valid tick (all NaN before the first and after a
        restart); built from :attr:`output` when first read after a tick."""
        if self._status is None:
            self._status = status_from(self._out)
        return self._status

    @property
    def output(self) -> np.ndarray:
        """The last tick's output vector (``OUT_*``), which a compiled loop may step in place; its
        status part always reads as :attr:`status` (NaN before the first valid tick and after a
        restart, unchanged by a rejected tick). Call :meth:`adopt_output` after such a loop."""
        return self._out

    def adopt_output(self) -> None:
        """:attr:`status` from :attr:`output` after ticks stepped outside :meth:`step`."""
        self._status = None if math.isfinite(self._out[C.OUT_EULER_DES]) else ControllerStatus()

    def hover_command(self) -> Command:
        af = self.airframe
        w = af.hover_omega
        return Command(af.mass * af.gravity, (0.0, 0.0, 0.0), (w, w, w, w), (0.0, 0.0, 0.0),
                       af.mass * af.gravity, False, False)

    def step(self, t: float, state: VehicleState, ref: Reference, dt: float) -> Command:
        """One controller tick (docs/design.md §11; NaN policy §16). ``t`` is informational (the laws
        are time invariant)."""
        inp, out = self._in, self._out
        # IN_* order: pos, vel, euler, omega, ref pos, ref vel, ref yaw, ref yaw rate, dt, rotors
        inp[:] = (*state.pos, *state.vel, *state.euler, *state.omega, *ref.pos, *ref.vel, ref.yaw, ref.yaw_rate, dt,
                  *(state.rotor if state.rotor is not None else _NAN4))
        code = self._step(self.cp, self.cs, inp, out)
        if code == C.TICK_VALID:
            self._status = None  # read from ``out`` when asked for
        elif code == C.TICK_RESTARTED:
            self._status = ControllerStatus()
        return command_from(out)


def command_from(out: np.ndarray) -> Command:
    """The :class:`Command` part of a tick's output vector."""
    o = out.tolist()
    return Command(o[C.OUT_THRUST], (o[1], o[2], o[3]), (o[4], o[5], o[6], o[7]), (o[8], o[9], o[10]),
                   o[C.OUT_THRUST_SP], o[C.OUT_SAT] != 0.0, o[C.OUT_VALID] != 0.0)


def status_from(out: np.ndarray) -> ControllerStatus:
    """The :class:`ControllerStatus` part of a valid tick's output vector."""
    return ControllerStatus(
        _v3(out, C.OUT_EULER_CMD), _v3(out, C.OUT_EULER_DES), _v3(out, C.OUT_EULER_DES_RATE), _v3(out, C.OUT_VEL_DES),
        _v3(out, C.OUT_D_HAT_T), _v3(out, C.OUT_D_HAT_R), _v3(out, C.OUT_TRANS_MODEL), _v3(out, C.OUT_ROT_MODEL),
        _v3(out, C.OUT_H_HAT_T), _v3(out, C.OUT_H_HAT_R), bool(out[C.OUT_TILT_LIMITED] != 0.0))


class Controller(Protocol):
    """What the simulator, the offboard and the rerun read of a controller: a built-in
    :class:`CascadeController` or one's own behind :class:`~fxt_offboard.control.registry.ExternalController`."""

    @property
    def name(self) -> str: ...
    @property
    def profile(self) -> Profile: ...  # the gains it was built with
    @property
    def t_ob_bound(self) -> float | None: ...  # the observer's fixed-time bound (3.21) [s]; None: none
    @property
    def invalid_ticks(self) -> int: ...
    @property
    def status(self) -> ControllerStatus: ...

    def reset(self) -> None: ...
    def step(self, t: float, state: VehicleState, ref: Reference, dt: float) -> Command: ...


def make_controller(name: str, airframe: Airframe, profile: Profile) -> CascadeController | ExternalController:
    """``afxtdobc``, ``esobc``, ``ftbc`` or ``bc`` for an airframe's nominal model and a gain profile;
    any other name is a controller of one's own, looked up by :mod:`fxt_offboard.control.registry`
    (an entry point, ``module:attr`` or ``file.py:attr``). Raises ValueError for an unknown name."""
    if name.lower() in CONTROLLERS:
        return CascadeController(name, airframe, profile)
    return build_external(name, airframe, profile, ControllerStatus, Command, CONTROLLERS)
