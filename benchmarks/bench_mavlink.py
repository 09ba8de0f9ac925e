"""Speed and timing over MAVLink (run on demand: ``python3 benchmarks/bench_mavlink.py``).

1. Lockstep: the 100 s paper mission flown by ``fxt run`` (SITL and offboard as two processes,
   250 Hz control), wall time and real-time factor, against the in-process ``fxt simulate`` of the
   same controller measured in this run (the baseline: what the protocol costs on top).
2. Real time: ``fxt sitl --realtime`` plus the offboard's own 250 Hz timer for ``--rt-seconds`` of
   ``step_z``: mean control period and p99 / max deviation from 4 ms.
3. Codec: encode + decode of ODOMETRY by pymavlink (baseline) and by the fast path.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from fxt_offboard.analysis.flight_from_tlog import flight_from_tlog
from fxt_offboard.analysis.metrics import period_jitter
from fxt_offboard.cli.run import run_both
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mavlink.codec import FastMessage, check_v2, frame_v2
from fxt_offboard.mavlink.transport import free_udp_ports
from fxt_offboard.mission import load_mission
from fxt_offboard.offboard.flight import FlyOptions, fly_mission
from fxt_offboard.sim.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]


def lockstep(controller: str, output: str) -> None:
    mpath = ROOT / "missions" / "paper_steps.toml"
    mission = load_mission(mpath)
    t0 = time.perf_counter()
    simulate(mission, controller, load_profile("recommended"))
    base = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as d:
        tlog = Path(d) / "run.tlog"
        r = run_both(mpath, controller, "recommended", output, tlog, quiet=True)
        if r.returncode != 0:
            print(f"lockstep run failed (exit {r.returncode})")
            return
        flog = flight_from_tlog(tlog)
        size = tlog.stat().st_size
    sim_total = flog.duration + mission.control_dt  # the mission's ticks (landing excluded)
    print(f"lockstep {controller}/{output}: {r.wall_time:.2f} s wall for the whole run (start-up, mission, "
          f"landing), {mission.duration / r.wall_time:.1f}x real time over the {mission.duration:g} s mission; "
          f"in-process simulate {base:.2f} s ({mission.duration / base:.1f}x): MAVLink costs "
          f"{r.wall_time / base:.2f}x; tlog {size / 1e6:.1f} MB, {len(flog)} ticks ({sim_total:.2f} s)")


def realtime(seconds: float) -> None:
    mpath = ROOT / "missions" / "step_z.toml"
    mission = load_mission(mpath)
    p_sitl, p_off = free_udp_ports(2)
    sitl = subprocess.Popen([sys.executable, "-m", "fxt_offboard.cli", "sitl", str(mpath), "--realtime",
                             "--port", str(p_sitl), "--remote-port", str(p_off), "--no-gcs", "-q"],
                            stdin=subprocess.DEVNULL)
    try:
        t_end = time.monotonic() + seconds
        out = fly_mission(mission, "afxtdobc", load_profile("recommended"), FlyOptions(lockstep=False),
                  f"udpin:127.0.0.1:{p_off}", None, should_stop=lambda: time.monotonic() > t_end)
    finally:
        sitl.terminate()
        sitl.wait(timeout=5)
    j = period_jitter(out.periods, mission.control_dt)
    print(f"real time afxtdobc/motors at {1 / mission.control_dt:g} Hz: {j['n']} periods, mean {j['mean_ms']:.3f} ms, "
          f"p99 |deviation| {j['p99_dev_ms']:.3f} ms, max {j['max_dev_ms']:.3f} ms ({out.reason})")


def codec(n: int = 20000) -> None:
    enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    dec = mavlink.MAVLink(None)
    nan21 = [float("nan")] * 21
    t0 = time.perf_counter()
    for k in range(n):
        m = enc.odometry_encode(k, 1, 12, 1.0, 2.0, 3.0, [1.0, 0.0, 0.0, 0.0], 0.1, 0.2, 0.3, 0.01, 0.02, 0.03,
                                nan21, nan21, 0, 1, 100)
        buf = m.pack(enc)
        dec.parse_buffer(buf)
    slow = (time.perf_counter() - t0) / n
    fm = FastMessage(mavlink.MAVLink_odometry_message)
    t0 = time.perf_counter()
    for k in range(n):
        fr = frame_v2(enc, fm, fm.payload(k, 1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3, 0.01, 0.02, 0.03,
                                          *nan21, *nan21, 1, 12, 0, 1, 100))
        if check_v2(fr, fm.crc_extra):
            fm.unpack(fr[10:-2])
    fast = (time.perf_counter() - t0) / n
    print(f"ODOMETRY encode+decode: pymavlink {slow * 1e6:.1f} us, fast path {fast * 1e6:.1f} us "
          f"({slow / fast:.1f}x faster)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--controller", default="afxtdobc")
    ap.add_argument("--output", default="motors", choices=("motors", "rates"))
    ap.add_argument("--rt-seconds", type=float, default=10.0)
    args = ap.parse_args()
    codec()
    lockstep(args.controller, args.output)
    realtime(args.rt_seconds)


if __name__ == "__main__":
    main()
