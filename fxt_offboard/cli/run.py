"""``fxt run MISSION``: the SITL and the offboard as two processes on free loopback ports (lockstep
by default), optionally through a link-fault injector; the metrics come from the tlog."""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from fxt_offboard.analysis.results import Results
from fxt_offboard.analysis.study import score_tlog
from fxt_offboard.base.config import ConfigError
from fxt_offboard.cli.common import (
    FLIGHT_FAILED_EXIT,
    LOST_CONTROL_EXIT,
    UserError,
    add_command,
    check_lockstep_rates,
    command_line,
    controllers,
    default_tlog,
    load_mission_arg,
    output_file,
    say,
    signing_key,
)
from fxt_offboard.cli.fly import add_flight_options
from fxt_offboard.mavlink.linkfault import FaultRelay, LinkFaults, RelayStats
from fxt_offboard.mavlink.transport import free_udp_ports
from fxt_offboard.offboard.pilot import TAKEN_OVER_EXIT

__all__ = ["add_parser", "run", "run_both", "RunResult"]


def add_parser(sub) -> None:
    s = add_command(sub, "run",
                    "Fly a mission over MAVLink in one command: the bundled SITL and the offboard (fxt fly) as "
                    "two processes on free loopback ports, lockstep by default, optionally through a link-fault "
                    "injector; the metrics are computed from the recorded tlog, which is kept (--tlog, else next "
                    "to --json, else in runs/). Ctrl-C lands the vehicle and reports the flight as incomplete.",
                    "fxt run step_z --controller afxtdobc --output motors --json run.json")
    add_flight_options(s)
    s.add_argument("--controller", metavar="NAMES", default="afxtdobc",
                   help="afxtdobc, esobc, ftbc, bc, a comma list, all, or your own (module:attr, file.py:attr)")
    s.add_argument("--speed", type=float, default=1.0, help="real-time rate (with --realtime)")
    s.add_argument("--json", type=Path, metavar="FILE", help="write the metrics as JSON (same schema as simulate)")
    s.add_argument("--link-loss", type=float, default=0.0, help="fault injection: datagram loss probability")
    s.add_argument("--link-delay-ms", type=float, default=0.0, help="fault injection: one-way delay [ms]")
    s.add_argument("--link-jitter-ms", type=float, default=0.0, help="fault injection: delay jitter [ms]")
    s.add_argument("--link-duplicate", type=float, default=0.0, help="fault injection: duplicate probability")
    s.add_argument("--link-seed", type=int, default=1, help="fault injection: random seed")
    s.add_argument("--px4-only", action="store_true",
                   help="the SITL sends and accepts only what a real PX4 v1.14+ does (fxt sitl --px4-only); "
                        "needs --output rates")
    s.set_defaults(func=run)


def _faults(args: argparse.Namespace) -> LinkFaults:
    try:
        return LinkFaults(args.link_loss, args.link_delay_ms, args.link_jitter_ms, args.link_duplicate, args.link_seed)
    except ValueError as exc:
        raise ConfigError("", "--link-*", "loss/duplicate in [0, 1], delays in [0, 10000] ms", str(exc)) from None


def _tlog_path(args: argparse.Namespace, mission_name: str, names: list[str], name: str) -> Path:
    """--tlog (``STEM-CONTROLLER.tlog`` for several controllers), else next to --json, else in runs/."""
    if args.tlog and len(names) == 1:
        return Path(args.tlog)
    if args.tlog:
        return Path(args.tlog).with_name(f"{Path(args.tlog).stem}-{name}.tlog")
    return default_tlog(mission_name, name, args.json, len(names) > 1)


def run(args: argparse.Namespace) -> int:
    mission = load_mission_arg(args)
    check_lockstep_rates(mission, not args.realtime)
    names = controllers(args.controller)
    signing_key(args)  # a bad key file fails here, before two processes start
    if args.px4_only and args.output != "rates":
        raise UserError("--px4-only: a real PX4 v1.14+ has no motors output (SET_ACTUATOR_CONTROL_TARGET); "
                        "use --output rates")
    faults = _faults(args)
    output_file(args.json, "--json")
    tlogs = {name: output_file(_tlog_path(args, mission.name, names, name), "--tlog") for name in names}
    results = Results({}, {}, mission, args.profile)
    ulogs: dict[str, list[Path]] = {}
    rc = 0
    for name in names:
        tlog = tlogs[name]
        r = run_both(Path(mission.source), name, args.profile, args.output, tlog, lockstep=not args.realtime,
                     speed=args.speed, quiet=args.quiet, signing_key_file=args.signing_key, faults=faults,
                     extra_fly_args=(*(("--no-delay-comp",) if args.no_delay_comp else ()), "--on-loss",
                                     args.on_loss), px4_only=args.px4_only)
        ulogs[name] = r.ulogs
        if r.relay is not None:
            st = r.relay
            say(f"link faults: dropped {st.dropped['down']}/{st.forwarded['down']} down, "
                  f"{st.dropped['up']}/{st.forwarded['up']} up; duplicated {st.duplicated['down']} down, "
                  f"{st.duplicated['up']} up")
        if r.returncode == 2:  # fxt fly said why in one line (a tlog it could not write)
            return 2
        if r.returncode not in (0, 130, TAKEN_OVER_EXIT, LOST_CONTROL_EXIT):
            kept = f"; tlog kept: {tlog}" if tlog.exists() else ""
            print(f"fxt run: the flight with {name} failed (exit {r.returncode}){kept}", file=sys.stderr)
            return FLIGHT_FAILED_EXIT
        interrupted = r.returncode == 130
        taken = r.returncode == TAKEN_OVER_EXIT
        lost = r.returncode == LOST_CONTROL_EXIT
        reason = "interrupted" if interrupted else ("taken over by the pilot or a failsafe" if taken else
                                                    "lost control" if lost else None)
        try:
            one = score_tlog(tlog, mission, name, completed=reason is None, reason=reason, wall_time=r.wall_time)
        except ValueError as exc:
            if reason is None:
                raise
            print(f"fxt run: {reason} before {name} flew ({exc}); tlog kept: {tlog}", file=sys.stderr)
            one = None
        if one is not None:
            if taken:
                one.metrics[name]["run"]["taken_over"] = True
            results.metrics.update(one.metrics)
            results.logs.update(one.logs)
        if taken:
            rc = rc or TAKEN_OVER_EXIT
        if lost:
            rc = rc or LOST_CONTROL_EXIT
        if interrupted:
            results.interrupted = name
            rc = 130
            break
    say(f"mission {mission.name}, profile {args.profile}, output {args.output}, "
          f"{'lockstep' if not args.realtime else 'real time'} over MAVLink (metrics from the tlog)")
    print(results.table(wide=args.wide), end="")
    if args.json:
        path = results.write_json(args.json, output=args.output, transport="mavlink-udp", command=command_line())
        say(f"metrics written to {path}")
    for name in names:
        if tlogs[name].exists():
            say(f"tlog: {tlogs[name]}")
        for ulog in ulogs.get(name, ()):
            say(f"flight log (the SITL's ULog): {ulog}")
    if rc == 130:
        print(f"fxt run: interrupted while flying {results.interrupted}: reported as incomplete", file=sys.stderr)
    elif rc == TAKEN_OVER_EXIT:
        print("fxt run: the vehicle was taken from the offboard (a pilot, a ground station or a failsafe): "
              "reported as incomplete, not scored as a complete mission", file=sys.stderr)
    return rc


@dataclass
class RunResult:
    returncode: int
    tlog: Path
    wall_time: float
    sitl_returncode: int | None
    relay: RelayStats | None = None  # when a fault injector sat between the two
    ulogs: list[Path] = field(default_factory=list)  # the SITL's flight logs, next to the tlog


def run_both(mission_path: Path, controller: str, profile: str, output: str, tlog: Path, lockstep: bool = True,
             speed: float = 1.0, quiet: bool = False, extra_fly_args: tuple[str, ...] = (),
             signing_key_file: Path | None = None, faults: LinkFaults | None = None,
             px4_only: bool = False) -> RunResult:
    """Launch ``fxt sitl`` and ``fxt fly`` as two processes on free loopback ports, wait for the flight,
    stop the SITL cleanly. Ctrl-C reaches both (the offboard lands, the tlog is kept). The SITL's
    flight log goes next to the tlog (``run.tlog`` -> ``run.ulg``; ``run-2.ulg`` if that exists)."""
    p_sitl, p_off = free_udp_ports(2)
    relay = None
    sitl_sends_to = p_off
    if faults is not None and faults.active:
        relay = FaultRelay(faults, ("127.0.0.1", p_sitl), ("127.0.0.1", p_off)).start()
        sitl_sends_to = relay.autopilot_facing_port
    py = [sys.executable, "-m", "fxt_offboard.cli"]
    clock = ["--lockstep"] if lockstep else ["--realtime", "--speed", str(speed)]
    sign = ["--signing-key", str(signing_key_file)] if signing_key_file is not None else []
    sitl_cmd = [*py, "sitl", str(mission_path), *clock, "--port", str(p_sitl), "--remote-port", str(sitl_sends_to),
                "--no-gcs", "-q", "--log-dir", str(tlog.parent if str(tlog.parent) else Path(".")),
                "--log-name", tlog.stem, *(["--px4-only"] if px4_only else []), *sign]
    fly_cmd = [*py, "fly", str(mission_path), "--controller", controller, "--profile", profile, "--output", output,
               "--connect", f"udpin:127.0.0.1:{p_off}", "--tlog", str(tlog), "--no-metrics",
               *(["--realtime"] if not lockstep else []), *(["-q"] if quiet else []), *sign, *extra_fly_args]
    env = dict(os.environ)
    t0 = time.perf_counter()
    wall0 = time.time()
    # the SITL gets its own session so a Ctrl-C at the terminal reaches only the offboard, which then
    # lands the vehicle on a still running autopilot; the SITL is stopped afterwards
    sitl = subprocess.Popen(sitl_cmd, env=env, stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        off = subprocess.Popen(fly_cmd, env=env, stdin=subprocess.DEVNULL)
        try:
            rc = off.wait()
        except KeyboardInterrupt:
            # the child got the same SIGINT: let it land and close its tlog
            rc = off.wait()
    finally:
        if sitl.poll() is None:
            sitl.send_signal(signal.SIGINT)
            try:
                sitl.wait(timeout=5)
            except subprocess.TimeoutExpired:
                sitl.kill()
                sitl.wait()
        if relay is not None:
            relay.stop()
    return RunResult(rc, tlog, time.perf_counter() - t0, sitl.returncode, relay.stats if relay else None,
                     _new_logs(tlog, wall0))


def _new_logs(tlog: Path, since: float) -> list[Path]:
    """The flight logs the SITL wrote next to ``tlog`` since ``since`` (wall time)."""
    folder = tlog.parent if str(tlog.parent) else Path(".")
    out = []
    for p in sorted(folder.glob(f"{tlog.stem}*.ulg")):
        rest = p.stem[len(tlog.stem):]
        if rest and not (rest.startswith("-") and rest[1:].isdigit()):
            continue
        try:
            if p.stat().st_mtime >= since - 1.0:
                out.append(p)
        except OSError:
            continue
    return out

