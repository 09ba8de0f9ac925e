"""The autopilot's parameters (MAVLink parameter protocol) over the table of
:mod:`sitl.autopilot.param_table`: typed, range-checked, PX4 names and meanings. Values travel in
PARAM_VALUE's float32 ``param_value``; integer parameters (MAV_PARAM_TYPE_INT32) use PX4's
byte-wise encoding, the int32's four bytes in the float field
(MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE), which is how MAVSDK, MAVProxy and QGroundControl
decode a PX4's integers (:func:`fxt_offboard.mavlink.px4.encode_param_value`).

The controllers read their gains and limits from here (:func:`apply_params`): the rate loop from
MC_*RATE_* in PX4's normalized form, the attitude loop from MC_*_P and the rate limits, the position
cascade from MPC_* (hover thrust MPC_THR_HOVER, speed and tilt limits).

A PARAM_REQUEST_LIST is streamed, as PX4's mavlink module streams it: the request only marks the
link's list as due from index 0, and :meth:`ParamProtocol.service` (every control period, and while
a lockstep server waits) sends at most LIST_PER_SERVICE PARAM_VALUEs per link, within a byte budget
per link (LIST_RATE, docs/faults.md). A list is never sent at once, so neither the tick nor the
telemetry waits behind it, and a flood of list requests costs no more bandwidth than one list."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterator

from pymavlink.dialects.v20 import common as mavlink

from fxt_offboard.control.rate_control import (
    PX4_RATE_DEFAULTS,
    RATE_AXES,
    RateController,
    RateGains,
    rate_gains_from_params,
    torque_authority,
)
from fxt_offboard.mavlink.budget import Rate, SendBudget
from fxt_offboard.mavlink.link import Framer
from fxt_offboard.mavlink.px4 import decode_param_value, encode_param_value
from sitl.autopilot.attitude_control import AttitudeGains
from sitl.autopilot.param_table import (
    OBL_ACT_HOLD,
    OBL_ACT_LAND,
    PARAM_SPECS,
    READ_ONLY,
    ParamSpec,
    airframe_defaults,
)
from sitl.autopilot.position_control import PositionController, PositionGains

__all__ = ["ParamSpec", "ParamError", "ParamStore", "PARAM_SPECS", "OBL_ACT_LAND", "OBL_ACT_HOLD", "rate_gains_from",
           "attitude_gains_from", "position_gains_from", "apply_params", "rate_controller_for", "ParamProtocol",
           "vehicle_torque_max", "LIST_PER_SERVICE", "LIST_RATE"]

log = logging.getLogger(__name__)

# a parameter list streams at most this many PARAM_VALUEs per link and service call (PX4 sends up to
# 20 per pass of its mavlink loop on a UDP link, 3 on a serial radio) ...
LIST_PER_SERVICE = 20
# ... and at most these bytes per link: 10 kB/s, a datagram's worth at once (a list of 82 PARAM_VALUEs
# of 37 bytes takes about 0.2 s, next to about 60 kB/s of telemetry at a 250 Hz control rate)
LIST_RATE = Rate(per_s=10_000.0, burst=1_400.0)


class ParamError(ValueError):
    """Unknown name, wrong type or out-of-range value."""


def vehicle_torque_max(af) -> tuple[float, float, float]:
    """The airframe's torque of a full-scale normalized torque per axis [N m]."""
    return torque_authority(af.arm_length, af.thrust_coeff, af.drag_coeff, af.omega_max)


class ParamStore:
    """Current values, in PARAM_SPECS order (PARAM_VALUE's ``param_index``).

    ``overrides`` win over everything; :meth:`adopt_airframe` lays an airframe's defaults (as PX4's
    airframe files do) under them."""

    def __init__(self, overrides: dict[str, float] | None = None):
        self.specs = {s.name: s for s in PARAM_SPECS}
        self.order = [s.name for s in PARAM_SPECS]
        self.values = {s.name: float(s.default) for s in PARAM_SPECS}
        self.overridden = set()
        self.airframe = None
        for k, v in (overrides or {}).items():
            self._check(k, v)
            self.values[k] = float(v)
            self.overridden.add(k)

    def adopt_airframe(self, af) -> None:
        """The airframe's defaults for every parameter not given explicitly."""
        self.airframe = af
        defaults = airframe_defaults(af.name, af.mass * af.gravity / af.thrust_max, vehicle_torque_max(af),
                                     af.inertia)
        for k, v in defaults.items():
            if k not in self.overridden:
                self._check(k, v)
                self.values[k] = float(v)

    def __len__(self) -> int:
        return len(self.order)

    def __iter__(self) -> Iterator[str]:
        return iter(self.order)

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def index(self, name: str) -> int:
        return self.order.index(name)

    def spec(self, name: str) -> ParamSpec:
        if name not in self.specs:
            raise ParamError(f"unknown parameter {name!r}")
        return self.specs[name]

    def _check(self, name: str, value: float) -> None:
        s = self.spec(name)
        if not math.isfinite(value):
            raise ParamError(f"{name}: value must be finite, got {value!r}")
        if s.is_int and value != int(value):
            raise ParamError(f"{name}: integer parameter, got {value!r}")
        if not s.lo <= value <= s.hi:
            raise ParamError(f"{name}: {value!r} outside [{s.lo:g}, {s.hi:g}]")
        if s.choices and int(value) not in s.choices:
            raise ParamError(f"{name}: {int(value)} not one of {list(s.choices)}")

    def set(self, name: str, value: float, param_type: int | None = None) -> float:
        """Range- and type-checked write; returns the stored value."""
        s = self.spec(name)
        if name in READ_ONLY:
            raise ParamError(f"{name} is read-only")
        if param_type is not None and param_type != s.mav_type:
            raise ParamError(f"{name}: wrong type {param_type} (expected {s.mav_type})")
        self._check(name, float(value))
        self.values[name] = float(value)
        return self.values[name]

    def set_internal(self, name: str, value: float) -> None:
        """The simulator's own writes (read-only parameters included)."""
        self._check(name, float(value))
        self.values[name] = float(value)


# ---------------------------------------------------------------------------- parameters -> gains
def rate_gains_from(params: ParamStore) -> RateGains:
    """The rate loop of MC_*RATE_P/I/D/FF times MC_*RATE_K, MC_*R_INT_LIM and IMU_DGYRO_CUTOFF
    (:func:`~fxt_offboard.control.rate_control.rate_gains_from_params`, as the offboard reads them)."""
    return rate_gains_from_params({name: params[name] for name in PX4_RATE_DEFAULTS})


def attitude_gains_from(params: ParamStore) -> AttitudeGains:
    """MC_ROLL_P, MC_PITCH_P, MC_YAW_P, MC_YAW_WEIGHT and the rate limits MC_*RATE_MAX [deg/s]."""
    lim_roll, lim_pitch, lim_yaw = (max(math.radians(params[f"MC_{a}RATE_MAX"]), 1e-3) for a, _ in RATE_AXES)
    return AttitudeGains(p=(params["MC_ROLL_P"], params["MC_PITCH_P"], params["MC_YAW_P"]),
                         yaw_weight=max(params["MC_YAW_WEIGHT"], 1e-3), rate_max=(lim_roll, lim_pitch, lim_yaw))


def position_gains_from(params: ParamStore, thrust_max: float) -> PositionGains:
    """MPC_* gains (acceleration form, as PX4's) and limits; thrusts are MPC_THR_* x T_max [N]."""
    return PositionGains(pos_p=(params["MPC_XY_P"], params["MPC_Z_P"]),
                         vel_p=(params["MPC_XY_VEL_P_ACC"], params["MPC_Z_VEL_P_ACC"]),
                         vel_i=(params["MPC_XY_VEL_I_ACC"], params["MPC_Z_VEL_I_ACC"]),
                         vel_d=(params["MPC_XY_VEL_D_ACC"], params["MPC_Z_VEL_D_ACC"]),
                         vel_max_xy=max(params["MPC_XY_VEL_MAX"], 0.1), vel_max_up=params["MPC_Z_VEL_MAX_UP"],
                         vel_max_down=params["MPC_Z_VEL_MAX_DN"],
                         tilt_max=math.radians(params["MPC_TILTMAX_AIR"]),
                         thrust_min=params["MPC_THR_MIN"] * thrust_max,
                         thrust_max=max(params["MPC_THR_MAX"], params["MPC_THR_MIN"] + 1e-3) * thrust_max)


def apply_params(params: ParamStore, vehicle) -> None:
    """(Re)build the vehicle's rate, attitude and position loops from the parameters, keeping the
    controllers whose gains did not change (and so their integrators)."""
    af = vehicle.plant.airframe
    rc = vehicle.rate_ctrl
    rg = rate_gains_from(params)
    if rg != rc.gains:
        vehicle.rate_ctrl = RateController(rg, vehicle_torque_max(af))
    ag = attitude_gains_from(params)
    pg = position_gains_from(params, af.thrust_max)
    hover = params["MPC_THR_HOVER"] * af.thrust_max
    pc = vehicle.pos_ctrl
    if pc.gains != pg or pc.attitude.gains != ag or pc.hover_thrust != hover:
        try:
            vehicle.pos_ctrl = PositionController(pg, ag, af.mass, af.gravity, af.thrust_max, hover)
        except ValueError as exc:
            raise ParamError(f"position control: {exc}") from None
    if vehicle.att_ctrl.gains != ag:
        vehicle.att_ctrl = type(vehicle.att_ctrl)(ag)
    vehicle.alloc.airmode = params["MC_AIRMODE"] >= 1


def _param_id(msg) -> str:
    name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
    return name.rstrip("\x00")


class ParamProtocol:
    """The MAVLink parameter protocol over a :class:`ParamStore` (PARAM_REQUEST_LIST / _READ, PARAM_SET
    answered with PARAM_VALUE, as PX4 does without MAVLink FTP). Gains act at once on ``vehicle``'s
    loops. ``send(frame, link)`` delivers; ``say(severity, text)`` announces. Single reads and writes
    are answered at once; lists stream from :meth:`service` (the module's docstring)."""

    def __init__(self, params: ParamStore, framer: Framer, send: Callable[..., None],
                 say: Callable[[int, str], None], vehicle,
                 changed: Callable[[str], None] = lambda name: None) -> None:
        self.params = params
        self.framer = framer
        self.send = send
        self.say = say
        self.vehicle = vehicle
        self.changed = changed  # called with the name of a parameter whose value a PARAM_SET changed
        self.budget = SendBudget(LIST_RATE)
        self._lists: dict[object, int] = {}  # link -> index of the next PARAM_VALUE of its list
        self.lists_restarted = 0  # list requests that came while that link's list was streaming

    def value_frame(self, name: str) -> bytes:
        """PARAM_VALUE of one parameter (INT32 byte-wise, as PX4 sends them)."""
        s = self.params.spec(name)
        enc = self.framer.enc
        return self.framer.pack(enc.param_value_encode(name.encode(), encode_param_value(self.params[name], s.mav_type),
                                                       s.mav_type, len(self.params), self.params.index(name)))

    def request_list(self, link, msg) -> None:
        """The link's list is due from index 0. A request while it streams restarts it (PX4: a
        ground station that asks again lost the start), so repeats add no bandwidth."""
        if link in self._lists:
            self.lists_restarted += 1
            log.debug("parameter list requested again on %s at index %d: restarted", getattr(link, "name", link),
                      self._lists[link])
        self._lists[link] = 0

    @property
    def streaming(self) -> bool:
        """Some link's list has PARAM_VALUEs left to send."""
        return bool(self._lists)

    def service(self, now: float) -> int:
        """The next PARAM_VALUEs of each link's list, packed in one datagram per link: at most
        LIST_PER_SERVICE, and only as many as the link's byte budget holds at time ``now`` [s] (the
        server's clock); returns how many went out."""
        if not self._lists:
            return 0
        order, sent = self.params.order, 0
        for link, i in list(self._lists.items()):
            frames: list[bytes] = []
            while i < len(order) and len(frames) < LIST_PER_SERVICE:
                frame = self.value_frame(order[i])
                if not self.budget.spend(link, len(frame), now):
                    break
                frames.append(frame)
                i += 1
            if frames:
                self.send(b"".join(frames), link)
                sent += len(frames)
            if i >= len(order):
                del self._lists[link]
            else:
                self._lists[link] = i
        return sent

    def reset(self) -> None:
        """Lists in progress are dropped (a client re-requests)."""
        self._lists.clear()

    def request_read(self, link, msg) -> None:
        if msg.param_index >= 0:
            if msg.param_index < len(self.params):
                self.send(self.value_frame(self.params.order[msg.param_index]), link)
            return
        name = _param_id(msg)
        if name in self.params.specs:
            self.send(self.value_frame(name), link)

    def set(self, link, msg) -> None:
        name = _param_id(msg)
        old = self.params.values.get(name)
        try:
            self.params.set(name, decode_param_value(msg.param_value, msg.param_type), msg.param_type)
            apply_params(self.params, self.vehicle)
        except ParamError as exc:
            if old is not None:
                self.params.values[name] = old
            self.say(mavlink.MAV_SEVERITY_WARNING, f"Param set rejected: {exc}")
            if name not in self.params.specs:
                return
        if self.params.values.get(name) != old:
            self.changed(name)
        self.send(self.value_frame(name), link)  # the current value either way (PX4 behaviour)


def rate_controller_for(af) -> RateController:
    """The rate loop an airframe flies with its parameter defaults."""
    ps = ParamStore()
    ps.adopt_airframe(af)
    return RateController(rate_gains_from(ps), vehicle_torque_max(af))
