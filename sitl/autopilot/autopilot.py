"""The PX4 face of the SITL: the autopilot's rooms composed, and the routing of MAVLink between
them and the links. It holds a :class:`~sitl.autopilot.vehicle.Vehicle`; it is not one. No sockets
and no clocks here: the server passes time in and moves bytes.

Rooms, as in PX4: :class:`~sitl.autopilot.commander.Commander` (arming, modes, failsafe),
:class:`~sitl.autopilot.setpoints.SetpointIntake` (offboard setpoints),
:class:`~sitl.autopilot.streams.Streams` (telemetry),
:class:`~sitl.autopilot.parameters.ParamProtocol` (parameters). Conventions follow PX4
(docs/mavlink.md): sysid 1 / compid 1, MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4,
custom_mode = main << 16 | sub << 24, NED/FRD on the wire.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence

from pymavlink.dialects.v20 import common as mavlink

from fxt_offboard.mavlink.budget import RequestBudget
from fxt_offboard.mavlink.codec import FastMessage
from fxt_offboard.mavlink.link import Framer, Receiver
from fxt_offboard.mavlink.px4 import AutoSub
from sitl.autopilot.commander import FORCE_DISARM_MAGIC, Commander
from sitl.autopilot.commands import Cmd, CommandHandler
from sitl.autopilot.ftp import ftp_nak
from sitl.autopilot.log_handler import LogHandler
from sitl.autopilot.log_store import LogStore
from sitl.autopilot.logger import FlightLogger
from sitl.autopilot.mission_protocol import MissionProtocol
from sitl.autopilot.parameters import ParamProtocol, ParamStore, apply_params
from sitl.autopilot.setpoints import SetpointIntake
from sitl.autopilot.streams import Streams
from sitl.autopilot.vehicle import Vehicle, VehicleCommand

__all__ = ["Autopilot", "Link", "Counters", "FORCE_DISARM_MAGIC"]

log = logging.getLogger(__name__)

M = mavlink
# setpoints arrive every tick: decoded without pymavlink when clean and unsigned
_FAST_IN = (FastMessage.from_class(M.MAVLink_set_actuator_control_target_message),
            FastMessage.from_class(M.MAVLink_set_attitude_target_message))
BATCH_BYTES = 1400  # frames packed into one datagram up to this size (as PX4 fills its UDP datagrams)
# requests whose answers cost work: rate-limited per source (fxt_offboard.mavlink.budget)
_REQUEST_KIND = {"PARAM_REQUEST_LIST": "param_list", "PARAM_REQUEST_READ": "param_read", "COMMAND_LONG": "command",
                 "COMMAND_INT": "command", "MISSION_REQUEST_LIST": "list", "LOG_REQUEST_LIST": "list",
                 "TIMESYNC": "param_read", "FILE_TRANSFER_PROTOCOL": "param_read"}


class Link:
    """One MAVLink peer: its own receive path and its own way to send bytes."""

    def __init__(self, name: str, send: Callable[[bytes], None], receiver: Receiver):
        self.name = name
        self.send = send
        self.receiver = receiver


class Counters:
    """What the autopilot received and refused so far (a live view over its links and rooms)."""

    def __init__(self, ap: Autopilot):
        self._ap = ap

    @property
    def frames_in(self) -> int:
        return sum(lk.receiver.frames_in for lk in self._ap.links)

    @property
    def bad_frames(self) -> int:
        """Bad CRC, unparseable, junk, and messages whose handling raised."""
        return sum(lk.receiver.bad_frames for lk in self._ap.links) + self._ap.handler_errors

    @property
    def setpoints(self) -> int:
        return self._ap.intake.counters.setpoints

    @property
    def setpoints_rejected(self) -> int:
        return self._ap.intake.counters.setpoints_rejected

    @property
    def setpoints_stale(self) -> int:
        return self._ap.intake.counters.setpoints_stale

    @property
    def commands(self) -> int:
        return self._ap.commands

    @property
    def foreign_ignored(self) -> int:
        """Addressed to another system or component."""
        return self._ap.foreign_ignored

    @property
    def stranger_ignored(self) -> int:
        """From a system id that is not allowed."""
        return self._ap.stranger_ignored

    @property
    def handler_errors(self) -> int:
        """Messages whose handling raised (counted in bad_frames too)."""
        return self._ap.handler_errors

    @property
    def requests_limited(self) -> int:
        """Requests dropped by the per-source budget (a flood of parameter lists or commands)."""
        return self._ap.requests.limited

    def __repr__(self) -> str:
        names = ("frames_in", "bad_frames", "setpoints", "setpoints_rejected", "setpoints_stale", "commands",
                 "foreign_ignored", "stranger_ignored", "handler_errors", "requests_limited")
        return "Counters(" + ", ".join(f"{n}={getattr(self, n)}" for n in names) + ")"



class _Batch:
    """The reusable context of :meth:`Autopilot.batch` (called every tick: no generator per call)."""

    __slots__ = ("ap",)

    def __init__(self, ap: Autopilot):
        self.ap = ap

    def __enter__(self) -> None:
        self.ap._begin_batch()

    def __exit__(self, *exc) -> None:
        self.ap._end_batch()

class Autopilot:
    """PX4-like autopilot over a vehicle. Time ``now`` is simulated seconds since boot.

    ``signing_key``: MAVLink 2 signing: everything sent is signed, only frames signed with the key
    are acted on. ``allowed_sysids``: system ids whose commands, setpoints and parameter writes are
    obeyed besides ours (the companion on the vehicle), MAVSDK's default 245 and QGroundControl's /
    MAVProxy's 255; others are ignored and counted. ``log_store``: where each armed flight's ULog
    goes and which logs the log protocol serves (None: no flight logs, an empty log list).
    ``px4_only``: only what a real PX4 v1.14 sends and accepts (docs/mavlink.md, "What only the
    SITL does"): no ground truth, no ACTUATOR_OUTPUT_STATUS or ESC_STATUS, SET_ACTUATOR_CONTROL_TARGET
    ignored (PX4 removed it in v1.14).
    """

    def __init__(self, vehicle: Vehicle, control_dt: float, params: ParamStore | None = None,
                 sysid: int = 1, compid: int = 1, lockstep: bool = False, signing_key: bytes | None = None,
                 allowed_sysids: Sequence[int] = (), log_store: LogStore | None = None, mission_name: str = "",
                 px4_only: bool = False):
        self.vehicle = vehicle
        self.control_dt = float(control_dt)
        self.params = params if params is not None else ParamStore()
        self.params.adopt_airframe(vehicle.plant.airframe)
        apply_params(self.params, vehicle)
        self.params.set_internal("SIM_LOCKSTEP", 1 if lockstep else 0)
        self.sysid, self.compid = sysid, compid
        self.lockstep = lockstep
        self.signing_key = signing_key
        self.framer = Framer(sysid, compid, signing_key)
        self.links: list[Link] = []
        self.allowed_sysids: set[int] = {sysid, 245, 255, *(int(s) for s in allowed_sysids)}
        self.status_texts: list[tuple[int, str]] = []
        self._text_id = 0
        self._batch: bytearray | None = None
        self._batcher = _Batch(self)
        self.commands = 0  # commands handled
        self.foreign_ignored = 0
        self.stranger_ignored = 0
        self.handler_errors = 0
        self.requests = RequestBudget()
        self._request_now: float | None = None  # the clock time of the datagram being handled
        self.counters = Counters(self)
        self.logger: FlightLogger | None = None
        self.intake = SetpointIntake(vehicle, self.say, lambda: self.commander.home[2])
        self.commander = Commander(vehicle, self.params, self.say, self.heartbeat, lambda: self.intake.sp,
                                   self._item_reached)
        self.missions = MissionProtocol(self.framer, self.send, self._new_mission, self.say)
        self.streams = Streams(self.framer, self.send, vehicle, self.commander, self.intake, self.params,
                               lambda: self.counters.bad_frames, self._mission_status, px4_only)
        self.logger = (FlightLogger(log_store, vehicle, self.commander, self.params, lambda: self.streams.battery,
                                    sysid, compid, mission_name) if log_store is not None else None)
        self.log_handler = LogHandler(log_store, self.framer, self.send)
        self.param_protocol = ParamProtocol(self.params, self.framer, self.send, self.say, vehicle,
                                            self.logger.param_changed if self.logger is not None else
                                            (lambda name: None))
        self.command_handler = CommandHandler(self.commander, self.streams, self.missions, self.say)
        self._handlers = {
            "COMMAND_LONG": self._on_command,
            "COMMAND_INT": self._on_command,
            "SET_MODE": self._on_set_mode,
            "SET_ATTITUDE_TARGET": lambda link, msg, now: self.intake.attitude_target(msg, now),
            "SET_ACTUATOR_CONTROL_TARGET": lambda link, msg, now: self.intake.actuator_target(msg, now),
            "SET_POSITION_TARGET_LOCAL_NED": lambda link, msg, now: self.intake.position_target(msg, now),
            "SET_POSITION_TARGET_GLOBAL_INT": lambda link, msg, now: self.intake.global_target(msg, now),
            "PARAM_REQUEST_LIST": lambda link, msg, now: self.param_protocol.request_list(link, msg),
            "PARAM_REQUEST_READ": lambda link, msg, now: self.param_protocol.request_read(link, msg),
            "PARAM_SET": lambda link, msg, now: self.param_protocol.set(link, msg),
            "MISSION_COUNT": self.missions.count,
            "MISSION_ITEM_INT": self.missions.item,
            "MISSION_ITEM": self.missions.item,
            "MISSION_REQUEST_LIST": self.missions.request_list,
            "MISSION_REQUEST_INT": self.missions.request_item,
            "MISSION_REQUEST": self.missions.request_item,
            "MISSION_CLEAR_ALL": self.missions.clear_all,
            "MISSION_ACK": self.missions.ack,
            "MISSION_SET_CURRENT": self._on_mission_set_current,
            "FILE_TRANSFER_PROTOCOL": lambda link, msg, now: self.send(ftp_nak(self.framer, msg), link),
            "LOG_REQUEST_LIST": self.log_handler.request_list,
            "LOG_REQUEST_DATA": self.log_handler.request_data,
            "LOG_REQUEST_END": self.log_handler.request_end,
            "LOG_ERASE": self.log_handler.erase,
        }
        if px4_only:
            del self._handlers["SET_ACTUATOR_CONTROL_TARGET"]
        self.px4_only = px4_only
        self._unfiltered = {"TIMESYNC": self._on_timesync}  # answered to anyone (a link-level service)

    def reset(self) -> None:
        self.intake.reset()
        self.commander.reset()
        self.streams.reset()
        self.param_protocol.reset()
        self.status_texts = []

    # ------------------------------------------------------------------ links and output
    def add_link(self, name: str, send: Callable[[bytes], None]) -> Link:
        link = Link(name, send, Receiver(self.signing_key, fast=_FAST_IN))
        self.links.append(link)
        return link

    def send(self, frame: bytes, link: Link | None = None) -> None:
        """A frame to one link, or to all (packed into the current batch, if any)."""
        if link is not None:
            link.send(frame)
            return
        b = self._batch
        if b is None:
            for lk in self.links:
                lk.send(frame)
            return
        if b and len(b) + len(frame) > BATCH_BYTES:
            data = bytes(b)
            for lk in self.links:
                lk.send(data)
            b.clear()
        b += frame

    def batch(self) -> _Batch:
        """A context: frames broadcast inside share datagrams of up to BATCH_BYTES (a system call per
        message saved)."""
        return self._batcher

    def _begin_batch(self) -> None:
        self._batch = bytearray()

    def _end_batch(self) -> None:
        b, self._batch = self._batch, None
        if b:
            data = bytes(b)
            for lk in self.links:
                lk.send(data)

    def say(self, severity: int, text: str) -> None:
        """A STATUSTEXT to every link; longer than its 50 bytes, in chunks sharing one ``id`` with
        ``chunk_seq`` 0, 1, ... (MAVLink 2), the last one NUL-terminated (an empty chunk when the text
        fills the previous ones exactly), as PX4 sends them."""
        log.info("%s", text)
        self.status_texts.append((severity, text))
        if self.logger is not None:
            self.logger.text(severity, text)
        data = text.encode()
        enc = self.framer.enc
        if len(data) <= 50:
            self.send(self.framer.pack(enc.statustext_encode(severity, data)))
            return
        self._text_id = self._text_id % 65535 + 1
        chunks = [data[i:i + 50] for i in range(0, len(data), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")
        for k, chunk in enumerate(chunks):
            self.send(self.framer.pack(enc.statustext_encode(severity, chunk, self._text_id, k)))

    def heartbeat(self, now: float) -> None:
        """A HEARTBEAT now (on every state change, and once per wall second from a paused lockstep server)."""
        self.send(self.streams.heartbeat(now))

    # ------------------------------------------------------------------ state
    @property
    def unsigned_rejected(self) -> int:
        """Frames refused for a missing or wrong signature (signing on)."""
        return sum(lk.receiver.unsigned_rejected for lk in self.links)

    # ------------------------------------------------------------------ input
    def receive(self, link: Link, data: bytes, now: float, wall: float | None = None) -> None:
        """Parse a datagram from ``link`` and act on every valid message in it. ``wall``: the
        server's clock time, which refills the request budgets (simulated time may stand still)."""
        self._request_now = wall
        for msg in link.receiver.parse(data):
            try:
                self.handle(link, msg, now)
            except Exception as exc:  # noqa: BLE001 -- any input-triggered failure must stay contained
                self.handler_errors += 1
                log.warning("message %s from %s rejected: %s: %s", msg.get_type(), link.name, type(exc).__name__,
                            exc)

    def _for_us(self, msg) -> bool:
        """Addressed to us (or broadcast) and from a system we take orders from."""
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        if ts not in (0, self.sysid) or tc not in (0, self.compid):
            self.foreign_ignored += 1
            return False
        if msg.get_srcSystem() not in self.allowed_sysids:
            self.stranger_ignored += 1
            return False
        return True

    def _within_budget(self, link: Link, msg, msg_type: str, now: float) -> bool:
        """A request that costs answers: within its source's and its link's budget (PX4 paces what it
        answers); anything else passes."""
        kind = _REQUEST_KIND.get(msg_type)
        if kind is None:
            return True
        t = self._request_now if self._request_now is not None else now
        return self.requests.allow((link.name, msg.get_srcSystem(), msg.get_srcComponent()), kind, t, link.name)

    def handle(self, link: Link, msg, now: float) -> None:
        t = msg.get_type()
        handler = self._handlers.get(t)
        if handler is not None:
            if self._for_us(msg) and self._within_budget(link, msg, t, now):
                handler(link, msg, now)
            return
        handler = self._unfiltered.get(t)
        if handler is not None and self._within_budget(link, msg, t, now):
            handler(link, msg, now)

    def _ack(self, link: Link, msg, command: int, result: int) -> None:
        enc = self.framer.enc
        self.send(self.framer.pack(enc.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(),
                                                          msg.get_srcComponent())), link)

    def _on_command(self, link: Link, msg, now: float) -> None:
        self.commands += 1
        self._ack(link, msg, msg.command, self.command_handler.handle(link, Cmd.from_message(msg), now))
        self.streams.flush_once(now, link)

    def _on_set_mode(self, link: Link, msg, now: float) -> None:
        self.commander.set_mode(msg.base_mode, (msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF, now)

    # ------------------------------------------------------------------ missions
    def _new_mission(self, items) -> None:
        nav = self.commander.nav
        nav.mission = items
        nav.current = self.missions.current
        self.streams.mission_changed()

    def _item_reached(self, seq: int) -> None:
        self.send(self.framer.pack(self.framer.enc.mission_item_reached_encode(seq)))
        self.missions.current = min(seq + 1, max(len(self.missions.mission) - 1, 0))
        self.streams.mission_changed()

    def _mission_status(self) -> tuple[int, int, int]:
        """MISSION_CURRENT's seq, total and MISSION_STATE."""
        nav = self.commander.nav
        total = len(nav.mission)
        if total == 0:
            return 0, 0, M.MISSION_STATE_NO_MISSION
        seq = min(nav.current, total - 1)
        if nav.current >= total:
            return seq, total, M.MISSION_STATE_COMPLETE
        active = self.commander.in_auto(AutoSub.MISSION)
        started = nav.current > 0 or active
        state = M.MISSION_STATE_ACTIVE if active else (M.MISSION_STATE_PAUSED if started else
                                                       M.MISSION_STATE_NOT_STARTED)
        return seq, total, state

    def _on_mission_set_current(self, link: Link, msg, now: float) -> None:
        if self.command_handler._set_current(int(msg.seq)):
            self.send(self.missions.current_frame(int(msg.seq), self._mission_status()[2]), link)

    # ------------------------------------------------------------------ link-level services
    def _on_timesync(self, link: Link, msg, now: float) -> None:
        if msg.tc1 == 0:
            self.send(self.framer.pack(self.framer.enc.timesync_encode(int(now * 1e9), msg.ts1)), link)

    # ------------------------------------------------------------------ per tick (called by the server)
    def command(self, now: float) -> VehicleCommand:
        """What the vehicle flies over the next period (mode logic and the failsafe first)."""
        return self.commander.vehicle_command(now)

    def publish(self, now: float, tick_state: bool = False, wall: float | None = None) -> None:
        """Once per control tick: the tick's state (lockstep), every stream due (Streams.publish), then
        the next share of a parameter list or log download. ``wall``: the server's clock time, which
        refills the list's byte budget (default ``now``)."""
        self.missions.tick(now)
        self.streams.publish(now, tick_state, self.batch)
        self.param_protocol.service(now if wall is None else wall)
        self.log_handler.service(now)

    def publish_tick_state(self, now: float) -> None:
        """Resend the current tick's ODOMETRY (a paused lockstep server, for late joiners)."""
        self.send(self.streams.odometry(now))

    def after_step(self, now: float) -> None:
        self.commander.after_step(now)
        if self.logger is not None:
            self.logger.update(now)

    def idle(self, now: float, wall: float | None = None) -> None:
        """While a lockstep server waits for its peer: services that must not wait for the next tick
        (a parameter list, a log download)."""
        self.param_protocol.service(now if wall is None else wall)
        self.log_handler.service(now)

    def close(self) -> None:
        """The SITL stops: finish the flight log being written."""
        if self.logger is not None:
            self.logger.close()

    @property
    def tick_answered(self) -> bool:
        """The offboard answered the last published tick (lockstep handshake)."""
        return self.intake.answered_tick_us == self.streams.last_tick_us
