"""An in-process bench for the SITL's PX4 face: an Autopilot over the bundled vehicle, its links made
of in-memory datagram pipes, everything it sends decoded with pymavlink's own parser. No sockets and
no clocks: simulated time is passed in, ticks are stepped by hand exactly as SitlServer._tick does
(command -> vehicle step -> publish -> after_step)."""

from __future__ import annotations

from pathlib import Path

from pymavlink.dialects.v20 import common as M

from fxt_offboard.mavlink.px4 import AutoSub, Main, custom_mode
from fxt_offboard.mavlink.transport import MemoryPipe
from fxt_offboard.mission import load_mission
from sitl.autopilot.autopilot import Autopilot
from sitl.autopilot.parameters import ParamStore
from sitl.autopilot.server import build_vehicle

MISSIONS = Path(__file__).resolve().parents[3] / "missions"
HOVER = load_mission(MISSIONS / "hover.toml")  # starts hovering at (0, 0, 1) m
GCS = (255, 190)  # the requester in these tests: a ground station's ids
HOVER_CTRL = HOVER.airframe.hover_omega / HOVER.airframe.omega_max  # 0.6206
AUTO_FLAGS = M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
HOLD = custom_mode(Main.AUTO, AutoSub.LOITER)
LAND = custom_mode(Main.AUTO, AutoSub.LAND)
OFFBOARD = custom_mode(Main.OFFBOARD, 0)
ATT_RATES_MASK = M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE  # rates + thrust given
ATT_Q_MASK = M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE | M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE


class Peer:
    """One MAVLink peer on its own link to the autopilot (an encoder with its ids and a parser)."""

    def __init__(self, ap: Autopilot, name: str, sysid: int, compid: int):
        self.ap = ap
        ap_end, my_end = MemoryPipe.pair()
        self.link = ap.add_link(name, ap_end.send)
        self.pipe = my_end
        self.enc = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.parser = M.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.parser.robust_parsing = True
        self.datagrams = 0

    def send(self, msg, now: float) -> None:
        data = msg.pack(self.enc)
        self.enc.seq = (self.enc.seq + 1) % 256
        self.ap.receive(self.link, data, now)

    def recv(self) -> list:
        out = []
        for d in self.pipe.recv_all():
            self.datagrams += 1
            out += [m for m in (self.parser.parse_buffer(d) or []) if m.get_type() != "BAD_DATA"]
        return out


class Bench:
    """Autopilot + vehicle + a GCS peer (sysid 255, compid 190), stepped by hand."""

    def __init__(self, params: dict | None = None, mission=HOVER, lockstep: bool = False, log_store=None,
                 px4_only: bool = False):
        self.mission = mission
        self.vehicle = build_vehicle(mission.vehicle)
        self.ap = Autopilot(self.vehicle, mission.control_dt, ParamStore(params), lockstep=lockstep,
                            log_store=log_store, mission_name=mission.name, px4_only=px4_only)
        self.gcs = Peer(self.ap, "gcs", *GCS)
        self.dt = mission.control_dt
        self.k = 0  # ticks so far
        self.ap.heartbeat(0.0)
        self.ap.publish(0.0)
        self.gcs.recv()  # boot chatter

    @property
    def now(self) -> float:
        return self.k * self.dt

    # --- sending
    def send(self, msg, peer: Peer | None = None) -> None:
        (peer or self.gcs).send(msg, self.now)

    def command(self, cmd: int, *params: float, target=(1, 1), peer: Peer | None = None) -> list:
        p = list(params) + [0.0] * (7 - len(params))
        peer = peer or self.gcs
        self.send(peer.enc.command_long_encode(target[0], target[1], cmd, 0, *p), peer)
        return peer.recv()

    def ack(self, cmd: int, *params: float, peer: Peer | None = None):
        msgs = self.command(cmd, *params, peer=peer)
        acks = [m for m in msgs if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1, f"expected one COMMAND_ACK, got {[m.get_type() for m in msgs]}"
        assert acks[0].command == cmd
        return acks[0]

    def set_mode(self, main: int, sub: int = 0) -> int:
        return self.ack(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub).result

    def arm(self) -> int:
        return self.ack(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0).result

    def motors(self, controls=(HOVER_CTRL,) * 4, time_usec: int | None = None, target=(1, 1)) -> None:
        c = list(controls) + [0.0] * (8 - len(controls))
        t_us = int(round(self.now * 1e6)) if time_usec is None else time_usec
        self.send(self.gcs.enc.set_actuator_control_target_encode(t_us, 0, target[0], target[1], c))

    def rates(self, rates=(0.0, 0.0, 0.0), thrust: float = 0.5, q=(1.0, 0.0, 0.0, 0.0),
              mask: int = ATT_RATES_MASK) -> None:
        self.send(self.gcs.enc.set_attitude_target_encode(int(self.now * 1e3), 1, 1, mask, list(q),
                                                           rates[0], rates[1], rates[2], thrust))

    # --- time
    def tick(self, n: int = 1, feed=None) -> list:
        """n control ticks (like SitlServer._tick); ``feed()`` is called before each. Returns what was sent."""
        out = []
        for _ in range(n):
            if feed is not None:
                feed()
            cmd = self.ap.command(self.now)
            self.vehicle.step(self.now, cmd, self.dt)
            self.k += 1
            self.ap.publish(self.now)
            self.ap.after_step(self.now)
            out += self.gcs.recv()
        return out

    offboard_target = (0.0, 0.0, -5.0)  # NED, for feed_offboard

    def feed_offboard(self) -> None:
        """One SET_POSITION_TARGET_LOCAL_NED (LOCAL_NED, position + yaw 0: facing north) at ``offboard_target``."""
        x, y, z = self.offboard_target
        self.send(self.gcs.enc.set_position_target_local_ned_encode(int(self.now * 1e3), 1, 1, M.MAV_FRAME_LOCAL_NED,
                                                                    0b100111111000, x, y, z, 0, 0, 0, 0, 0, 0, 0.0,
                                                                    0.0))

    def heartbeat(self):
        self.ap.heartbeat(self.now)
        hb = [m for m in self.gcs.recv() if m.get_type() == "HEARTBEAT"]
        return hb[-1]


def whole_texts(statustexts) -> list[str]:
    """STATUSTEXT texts with MAVLink 2 chunks (same id, chunk_seq 0, 1, ...) joined."""
    out: list[str] = []
    parts: dict[int, list[str]] = {}
    for t in statustexts:
        if t.id == 0:
            out.append(t.text)
            continue
        parts.setdefault(t.id, []).append(t.text)
        if len(t.text) < 50:
            out.append("".join(parts.pop(t.id)))
    return out


def of_type(msgs, t: str) -> list:
    return [m for m in msgs if m.get_type() == t]


