"""``fxt fly MISSION``: fly a mission over MAVLink like a companion computer (stream, OFFBOARD, arm,
fly, land), then print the flight's metrics from its tlog."""

from __future__ import annotations

import argparse
import errno
import os
import sys
from pathlib import Path

from fxt_offboard.analysis.metrics import period_jitter
from fxt_offboard.analysis.study import score_tlog
from fxt_offboard.base.config import ConfigError
from fxt_offboard.base.text import short_path
from fxt_offboard.cli.common import (
    FLIGHT_FAILED_EXIT,
    LOST_CONTROL_EXIT,
    Progress,
    UserError,
    add_command,
    add_profile_option,
    add_table_option,
    check_lockstep_rates,
    controllers,
    cores_ready,
    default_tlog,
    load_mission_arg,
    output_file,
    say,
    signing_key,
)
from fxt_offboard.control.cascade import cascade_step
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mavlink.ports import udp_port_holder
from fxt_offboard.mavlink.transport import endpoint_from_url
from fxt_offboard.offboard.flight import ON_LOSS, FlightError, FlyOptions, NoAutopilot, fly_mission
from fxt_offboard.offboard.pilot import TAKEN_OVER_EXIT

__all__ = ["add_parser", "add_flight_options", "run", "check_connect_url"]

SCHEMES = ("udpin:", "udpout:", "udp://", "serial:")


def add_flight_options(s) -> None:
    """The options ``fly`` and ``run`` share."""
    s.add_argument("mission", help="mission TOML file, or a bundled name (paper_steps, hover, step_z, "
                                   "constant_disturbance)")
    add_profile_option(s)
    s.add_argument("--output", choices=("motors", "rates"), default="motors",
                   help="motors: four rotor speeds; rates: body rates + thrust for the autopilot's rate loop")
    s.add_argument("--tlog", type=Path, metavar="FILE", help="record every frame (and the controller's internals) here "
                                             "(default: runs/MISSION-CONTROLLER-TIME.tlog; fxt run: next to --json "
                                             "when given)")
    s.add_argument("--realtime", action="store_true", help="real-time clock instead of lockstep")
    s.add_argument("--on-loss", choices=ON_LOSS, default="hold",
                   help="once the mission's loss rules fire (tilt past PX4's FD_FAIL_R/P, far off the path, "
                        "ground contact at speed): hand the vehicle to the autopilot's Hold, ask for flight "
                        "termination, or fly on (default: hold); exit 6")
    s.add_argument("--signing-key", type=Path, metavar="FILE",
                   help="MAVLink 2 signing: key file (32 bytes or a passphrase)")
    s.add_argument("--no-delay-comp", action="store_true",
                   help="real time: do not predict the state over the link's round trip (motors: the rotor "
                        "commands in flight; rates: the rate setpoints through a model of the autopilot's rate "
                        "loop)")
    add_table_option(s)
    s.add_argument("-q", "--quiet", action="store_true", help="no progress output")


def add_parser(sub) -> None:
    s = add_command(sub, "fly",
                    "Fly a mission over MAVLink like a companion computer flies PX4: stream setpoints, switch "
                    "to OFFBOARD, arm, fly the references, land; record a tlog and print the flight's metrics. "
                    "Start the autopilot first (fxt sitl MISSION in another terminal), or use fxt run for both.",
                    "fxt fly paper_steps --controller afxtdobc --tlog flight.tlog")
    add_flight_options(s)
    s.add_argument("--controller", metavar="NAMES", default="afxtdobc",
                   help="afxtdobc, esobc, ftbc, bc, or your own (module:attr, file.py:attr)")
    s.add_argument("--connect", metavar="URL", default="udpin:127.0.0.1:14540",
                   help="udpin:HOST:PORT (listen for the autopilot, as for PX4), udpout:HOST:PORT (send to it) or "
                        "serial:DEVICE[:BAUD] (a flight controller's serial port, e.g. serial:/dev/ttyACM0:921600)")
    s.add_argument("--no-metrics", action="store_true",
                   help="do not score the flight at the end (and keep no tlog unless --tlog)")
    s.set_defaults(func=run)


def check_connect_url(url: str) -> None:
    """A --connect URL that names a scheme and, for udpin, a port that can be bound (else one line
    saying what to write or who holds the port)."""
    u = url.strip()
    if not u.startswith(SCHEMES):
        if u.startswith("/dev/") or u.upper().startswith("COM"):
            raise UserError(f"--connect {url!r} has no scheme: use serial:{u} (or serial:{u}:921600 with the baud "
                            "rate)")
        raise UserError(f"--connect {url!r} has no scheme: udpin:{u} (listen, as for PX4) or udpout:{u}")
    try:
        ep = endpoint_from_url(u)
    except ValueError as exc:
        raise UserError(f"--connect: {exc}") from None
    except OSError as exc:
        if u.startswith("serial:"):
            why = os.strerror(exc.errno) if isinstance(exc.errno, int) else (exc.strerror or str(exc))
            hint = ("add your user to the dialout group" if exc.errno == errno.EACCES else
                    "is the flight controller plugged in, and is that its name (ls /dev/serial/by-id)?")
            raise UserError(f"--connect {u}: cannot open the serial device ({why}): {hint}") from None
        port = u.rpartition(":")[2]
        if exc.errno == errno.EADDRINUSE:
            holder = udp_port_holder(int(port)) if port.isdigit() else None
            raise UserError(f"--connect {u}: udp port {port} is in use" + (f" by {holder}" if holder else "")
                            + ": stop it, or listen on another port (and point the autopilot there)") from None
        raise UserError(f"--connect {u}: cannot listen there ({exc.strerror})") from None
    ep.close()


def _print_outcome(out, mission, tlog: Path | None) -> None:
    say(f"{out.reason}: {out.ticks} ticks, t = {out.t_end:.2f} s"
          + (f", tlog {tlog}" if tlog else "")
          + (f"; {out.bad_frames} bad frames received" if out.bad_frames else "")
          + (f"; {out.unsigned_rejected} unsigned or badly signed frames ignored" if out.unsigned_rejected else "")
          + (f"; {out.invalid_ticks} controller ticks rejected (non-finite input)" if out.invalid_ticks else ""))
    if out.periods:
        j = period_jitter(out.periods, mission.control_dt)
        say(f"control period: mean {j['mean_ms']:.3f} ms, p99 |deviation| {j['p99_dev_ms']:.3f} ms, "
              f"max {j['max_dev_ms']:.3f} ms over {j['n']} ticks")


def run(args: argparse.Namespace) -> int:
    mission = load_mission_arg(args)
    check_lockstep_rates(mission, not args.realtime)
    profile = load_profile(args.profile)
    name = controllers(args.controller)
    if len(name) != 1:
        raise ConfigError("", "--controller", "exactly one controller", args.controller)
    check_connect_url(args.connect)
    key = signing_key(args)
    tlog = args.tlog
    if tlog is None and not args.no_metrics:
        tlog = default_tlog(mission.name, name[0], None, False)
    output_file(tlog, "--tlog")
    # a separate process flies against a separate SITL process: busy-poll in lockstep
    options = FlyOptions(output=args.output, lockstep=not args.realtime, spin=True,
                         rt_priority=10 if args.realtime else 0, delay_comp=not args.no_delay_comp,
                         on_loss=args.on_loss)
    cores_ready((cascade_step,), args.quiet)  # (the controller's; before the flight's first tick)
    try:
        out = fly_mission(mission, name[0], profile, options, args.connect.strip(), tlog,
                          progress=None if args.quiet else Progress(f"{name[0]} over MAVLink"), signing_key=key)
    except NoAutopilot as exc:
        if tlog is not None and tlog.is_file() and tlog.stat().st_size == 0:
            tlog.unlink()  # (nothing was flown, nothing was heard: no empty tlog left behind)
        print(f"fxt fly: {exc} on {args.connect.strip()}: start fxt sitl {args.mission} (or PX4's SITL), "
              "or give --connect", file=sys.stderr)
        return FLIGHT_FAILED_EXIT
    except FlightError as exc:
        kept = f"; tlog kept: {tlog}" if tlog and tlog.exists() and tlog.stat().st_size else ""
        print(f"fxt fly: {exc}{kept}", file=sys.stderr)
        return FLIGHT_FAILED_EXIT
    _print_outcome(out, mission, tlog)
    if not args.no_metrics and tlog is not None:
        try:
            res = score_tlog(tlog, mission, completed=out.completed, reason=None if out.completed else out.reason)
            print(res.table(wide=args.wide), end="")
        except ValueError as exc:
            say(f"(no metrics: {exc})")
        say(f"tlog: {tlog}")
    if out.tlog_error is not None:
        print(f"fxt fly: error: tlog {short_path(str(tlog), 24)} stopped ({out.tlog_error}); the flight went on",
              file=sys.stderr)
        return 2
    if out.taken_over and not out.reason.startswith("interrupted"):
        print(f"fxt fly: {out.reason}: let go (exit {TAKEN_OVER_EXIT})", file=sys.stderr)
        return TAKEN_OVER_EXIT
    if out.lost is not None:
        print(f"fxt fly: {out.lost} (exit {LOST_CONTROL_EXIT})", file=sys.stderr)
        return LOST_CONTROL_EXIT
    if out.completed:
        return 0
    return 130 if out.reason.startswith("interrupted") else 1
