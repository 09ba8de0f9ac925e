"""``fxt sitl MISSION``: serve the bundled PX4-like autopilot on MAVLink/UDP, one terminal line per
event (a client connects, mode, arming, failsafe, the flight is over, how to stop)."""

from __future__ import annotations

import argparse
import logging
import signal
import time
from pathlib import Path

from fxt_offboard.cli.common import (
    RUNS_DIR,
    add_command,
    cores_ready,
    load_mission_arg,
    output_dir,
    port_free,
    say,
    signing_key,
)
from fxt_offboard.mavlink.px4 import mode_name
from fxt_offboard.plant.kernels import advance
from sitl.autopilot.log_store import LogStore
from sitl.autopilot.server import SitlServer, serve_udp

__all__ = ["add_parser", "run", "EventPrinter"]

STOP_HINT = "Ctrl-C to stop"
LOG_DIR = RUNS_DIR / "logs"


def add_parser(sub) -> None:
    s = add_command(sub, "sitl",
                    "Serve the bundled PX4-like autopilot (the vehicle the mission names: its airframe, scenario, "
                    "sensors, initial state and the autopilot's loop rate) on "
                    "MAVLink/UDP for fxt fly, a ground station or any MAVLink client; one line per event. "
                    "It keeps serving after a flight (for the next one) until Ctrl-C.",
                    "fxt sitl paper_steps          # then, in another terminal: fxt fly paper_steps")
    s.add_argument("mission", nargs="?", default="px4_sitl",
                   help="mission TOML file or a bundled name (the vehicle it flies: airframe, scenario, sensors, "
                        "initial state, plant rate and autopilot_rate_hz); "
                        "default px4_sitl: the PX4-like quadrotor on the ground at home")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--lockstep", dest="lockstep", action="store_true", default=True,
                   help="the default: simulated time advances when the offboard answers each tick")
    g.add_argument("--realtime", dest="lockstep", action="store_false",
                   help="a real-time clock instead (for MAVSDK, MAVProxy, QGC: clients that do not answer each tick)")
    s.add_argument("--speed", type=float, default=1.0, help="real-time rate (1 = real time, N = N times faster)")
    s.add_argument("--bind", default="127.0.0.1", help="bind address (loopback unless asked)")
    s.add_argument("--port", type=int, default=14580, help="offboard link: local port")
    s.add_argument("--remote-port", type=int, default=14540, help="offboard link: where to send first")
    s.add_argument("--gcs-port", type=int, default=18570, help="GCS link: local port")
    s.add_argument("--gcs-remote-port", type=int, default=14550, help="GCS link: where to send first")
    s.add_argument("--no-gcs", action="store_true", help="no GCS link")
    s.add_argument("--duration", type=float, help="stop after this much simulated time [s]")
    s.add_argument("--signing-key", type=Path, metavar="FILE",
                   help="MAVLink 2 signing: key file (32 bytes or a passphrase)")
    s.add_argument("--allow-sysid", type=int, action="append",
                   help="also obey commands from this system id (default: 1, 245, 255)")
    s.add_argument("--log-dir", type=Path, metavar="DIR", default=LOG_DIR,
                   help="flight logs: one ULog (.ulg) per armed flight, in DIR/YYYY-MM-DD/HH_MM_SS.ulg (UTC of "
                        "the arming) as PX4 keeps them; served to MAVLink clients (LOG_REQUEST_LIST)")
    s.add_argument("--log-name", metavar="STEM",
                   help="name the flight logs DIR/STEM.ulg (STEM-2.ulg, ... for later flights) instead of by date")
    s.add_argument("--no-log", action="store_true", help="write no flight logs (the log list stays empty)")
    s.add_argument("--px4-only", action="store_true",
                   help="send and accept only what a real PX4 v1.14+ does: no ground truth, no "
                        "ACTUATOR_OUTPUT_STATUS or ESC_STATUS, SET_ACTUATOR_CONTROL_TARGET ignored (to try "
                        "fxt fly --output rates as against a real vehicle)")
    s.add_argument("-q", "--quiet", action="store_true", help="no event lines")
    s.set_defaults(func=run)


class _QuietLockstepTimeout(logging.Filter):
    """The server's "lockstep peer silent" warning, which the event line replaces."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "lockstep peer silent" not in record.getMessage()


class EventPrinter:
    """Watches a :class:`SitlServer` between ticks and prints a line when something changes: a client
    adopted on a link, the mode, arming, the failsafe, lockstep dropped or resumed, the flight over."""

    def __init__(self, out=say):
        self.out = out
        self.srv: SitlServer | None = None
        self._peers: dict[str, object] = {}
        self._mode: str | None = None
        self._armed = False
        self._flown = False
        self._failsafe = False
        self._free = False
        self._logs = 0

    def attach(self, srv: SitlServer) -> None:
        self.srv = srv
        self._free = srv.free_running

    def _say(self, text: str) -> None:
        t = self.srv.sim_time if self.srv is not None else 0.0
        self.out(f"[t = {t:8.3f} s] {text}", flush=True)

    def poll(self) -> None:
        srv = self.srv
        if srv is None:
            return
        for link, ep in srv.links:
            peer = getattr(ep, "peer", None)
            if peer is not None and self._peers.get(link.name) != peer:
                self._peers[link.name] = peer
                self._say(f"{link.name} client connected from {peer[0]}:{peer[1]}")
        cmd = srv.ap.commander
        mode = mode_name(cmd.main, cmd.sub)
        if mode != self._mode:
            self._mode = mode
            self._say(f"mode {mode}")
        if cmd.armed != self._armed:
            self._armed = cmd.armed
            self._flown = self._flown or cmd.armed
            self._say("armed" if cmd.armed else "disarmed")
            if not cmd.armed and self._flown:
                self._say(f"flight over: landed and disarmed; serving the next flight ({STOP_HINT})")
        logger = srv.ap.logger
        if logger is not None and len(logger.files) > self._logs:
            for path in logger.files[self._logs:]:
                self._say(f"flight log {path}")
            self._logs = len(logger.files)
        if cmd.failsafe and not self._failsafe:
            self._say(f"FAILSAFE: offboard setpoints lost for COM_OF_LOSS_T = {srv.ap.params['COM_OF_LOSS_T']:g} s: "
                      f"mode {mode}")
        self._failsafe = cmd.failsafe
        if srv.free_running != self._free:
            self._free = srv.free_running
            if srv.lockstep:
                self._say(f"lockstep client silent for {srv.ap.params['SIM_LS_TIMEOUT']:g} s: running in real time "
                          f"until it answers again ({STOP_HINT})" if self._free else "lockstep client back: lockstep")


def run(args: argparse.Namespace) -> int:
    mission = load_mission_arg(args)
    key = signing_key(args)
    store = None if args.no_log else LogStore(output_dir(args.log_dir, "--log-dir"), time.time, args.log_name)
    port_free(args.bind, args.port, "--port")
    if not args.no_gcs:
        port_free(args.bind, args.gcs_port, "--gcs-port")
    cores_ready((advance,), args.quiet)  # (the plant's; before the first client connects)
    stop = {"flag": False, "interrupted": False}
    events = EventPrinter() if not args.quiet else None

    def on_term(signum, frame):
        stop["flag"] = True
        stop["interrupted"] = stop["interrupted"] or signum == signal.SIGINT

    def stop_or_watch() -> bool:
        if events is not None:
            events.poll()
        return stop["flag"]

    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGINT, on_term)
    clock = ("lockstep" if args.lockstep else f"real time x{args.speed:g}") + (", PX4 messages only" if args.px4_only
                                                                               else "")
    if not args.quiet:
        logging.getLogger("sitl.autopilot.server").addFilter(_QuietLockstepTimeout())
        say(f"SITL {mission.name}: {clock}, MAVLink on udp {args.bind}:{args.port} -> {args.remote_port}"
              + ("" if args.no_gcs else f", GCS {args.bind}:{args.gcs_port} -> {args.gcs_remote_port}")
              + ("" if store is None else f"; flight logs in {store.root}")
              + f"; waiting for a client ({STOP_HINT})", flush=True)
    srv = serve_udp(mission.vehicle, args.lockstep, args.speed, args.bind, args.port, args.remote_port,
                    None if args.no_gcs else args.gcs_port, None if args.no_gcs else args.gcs_remote_port,
                    args.duration, stop_or_watch, ready=events.attach if events is not None else None,
                    signing_key=key, allow_sysids=tuple(args.allow_sysid or ()), log_store=store,
                    px4_only=args.px4_only)
    c = srv.ap.counters
    if not args.quiet:
        say(f"SITL stopped at t = {srv.sim_time:.3f} s: {srv.stats.ticks} ticks, {c.frames_in} frames in, "
              f"{c.bad_frames} bad, {c.setpoints} setpoints ({c.setpoints_rejected} rejected), "
              f"{c.commands} commands, {c.stranger_ignored + c.foreign_ignored} ignored (not ours / not for us), "
              f"{srv.ap.unsigned_rejected} unsigned or badly signed, {srv.stats.peer_timeouts} lockstep timeouts"
              + _attack_counts(srv)
              + (f"; flight logs: {', '.join(str(p) for p in srv.ap.logger.files)}"
                 if srv.ap.logger is not None and srv.ap.logger.files else ""))
    return 130 if stop["interrupted"] else 0  # (Ctrl-C, as every command; SIGTERM or --duration: 0)


def _attack_counts(srv) -> str:
    """What the links and the budgets dropped, and the stalls dropped, when there was any (else nothing)."""
    strangers = sum(getattr(e, "strangers", 0) for e in srv.endpoints)
    parts = [f"{strangers} datagrams from strangers dropped" if strangers else "",
             f"{srv.ap.counters.requests_limited} requests over budget" if srv.ap.counters.requests_limited else "",
             f"{srv.stats.stalls} stalls ({srv.stats.lost_wall_s:.2f} s dropped, not replayed)" if srv.stats.stalls
             else ""]
    return "".join(f", {p}" for p in parts if p)

