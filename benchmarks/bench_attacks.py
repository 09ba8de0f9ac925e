"""The real-time SITL under a request flood (run on demand: ``python3 benchmarks/bench_attacks.py``).

The SITL's real-time loop (250 Hz, step_z) serves in this process while a second process floods
its offboard and GCS ports at ``--rate`` datagrams/s from ``--ports`` source ports with the mix of
docs/faults.md ("Attacks and takeovers"): PARAM_REQUEST_LIST, REQUEST_MESSAGE and COMMAND_LONG
requests, and frames with a bad signature, each on a new stream. Both links first adopt a partner
(a socket of this process that sent a heartbeat), as a live flight would have; ``--from-partner``
floods from those partners instead (the worst case: the adopted GCS itself floods requests).

Printed: the tick period's mean and p99 / max deviation from 4 ms (without and with the flood, both
measured in the same run, so a loaded machine's own jitter shows as the baseline), the process's
resident memory at the start and end of the flood, what the links dropped and how many bytes of
parameter lists the flood's requests got streamed.
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import multiprocessing as mp
import socket
import threading
import time
from pathlib import Path

from pymavlink.dialects.v20 import common as M

from fxt_offboard.analysis.metrics import period_jitter
from fxt_offboard.mavlink.transport import UdpEndpoint, free_udp_ports
from fxt_offboard.mission import load_mission
from sitl.autopilot.server import SitlServer

ROOT = Path(__file__).resolve().parents[1]
KEY = bytes(range(32))


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 1e6


def _flood_frames(n_streams: int) -> list[bytes]:
    """Requests from many sources, and bad-signature heartbeats on ever new streams."""
    out = []
    for k in range(n_streams):
        enc = M.MAVLink(None, 255 if k % 2 else 200 + k % 50, k % 250)  # half from an allowed GCS id
        out.append(bytes(enc.param_request_list_encode(1, 1).pack(enc)))
        out.append(bytes(enc.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                                 0, 0, 0, 0, 0, 0).pack(enc)))
        out.append(bytes(enc.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 3, 0, 0, 0, 0).pack(enc)))
        hb = bytearray(enc.heartbeat_encode(6, 8, 0, 0, 0).pack(enc))
        hb[2] |= 1
        out.append(bytes(hb) + bytes([k % 256]) + (10 ** 12 + k).to_bytes(6, "little") + b"\x00" * 6)
    return out


def _flooder(targets, rate: float, n_ports: int, seconds: float, bind_ports, go) -> None:
    socks = []
    for i in range(n_ports):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", bind_ports[i] if bind_ports else 0))
        s.setblocking(False)
        socks.append(s)
    frames = _flood_frames(4096)
    go.wait()
    t0 = time.perf_counter()
    sent = 0
    while (now := time.perf_counter()) - t0 < seconds:
        due = int((now - t0) * rate)
        while sent < due:
            s = socks[sent % len(socks)]
            with contextlib.suppress(OSError):
                s.sendto(frames[sent % len(frames)], targets[sent % len(targets)])
            sent += 1
        time.sleep(0.0005)
    print(f"flooder: {sent} datagrams in {time.perf_counter() - t0:.1f} s "
          f"({sent / (time.perf_counter() - t0):.0f}/s) from {len(socks)} ports")


def _serve(srv: SitlServer, baseline_s: float, flood_s: float, go, rss: list[float]) -> tuple[list, list]:
    """One run of the server: ``baseline_s`` undisturbed, then ``go`` starts the flood for
    ``flood_s``; the clock time of every tick of each part, and the memory sampled once a second."""
    base: list[float] = []
    flood: list[float] = []
    t0 = time.monotonic()
    state = {"next_rss": 0.0}

    def until() -> bool:
        now = time.monotonic() - t0
        if now < baseline_s:
            base.append(time.perf_counter())
            return False
        if not go.is_set():
            rss.append(_rss_mb())
            go.set()
            state["next_rss"] = now + 1.0
        flood.append(time.perf_counter())
        if now >= state["next_rss"]:
            rss.append(_rss_mb())
            state["next_rss"] = now + 1.0
        return now >= baseline_s + flood_s

    srv.run(until=until)
    return base, flood


def _report(label: str, stamps: list[float], dt: float) -> dict:
    periods = [b - a for a, b in itertools.pairwise(stamps)]
    j = period_jitter(periods, dt)
    print(f"{label}: {j['n']} ticks, mean period {j['mean_ms']:.3f} ms, p99 |error| {j['p99_dev_ms']:.3f} ms, "
          f"max {j['max_dev_ms']:.3f} ms")
    return j


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=30_000.0, help="flood datagrams/s (all ports together)")
    ap.add_argument("--ports", type=int, default=64, help="source ports of the flood")
    ap.add_argument("--seconds", type=float, default=60.0, help="flood duration [s]")
    ap.add_argument("--baseline-seconds", type=float, default=5.0, help="undisturbed serving first [s]")
    ap.add_argument("--signed", action="store_true",
                    help="the SITL requires signing (bad signatures then cost a check)")
    ap.add_argument("--from-partner", action="store_true", help="flood from the adopted partners' own ports")
    args = ap.parse_args()

    mission = load_mission(ROOT / "missions" / "step_z.toml")
    p_off, p_gcs, p_off_peer, p_gcs_peer = free_udp_ports(4)
    eps = [("offboard", UdpEndpoint(("127.0.0.1", p_off), ("127.0.0.1", p_off_peer))),
           ("gcs", UdpEndpoint(("127.0.0.1", p_gcs), ("127.0.0.1", p_gcs_peer)))]
    srv = SitlServer(mission.vehicle, eps, lockstep=False, signing_key=KEY if args.signed else None)
    alive = threading.Event()
    if not args.from_partner:  # the partners: this process's sockets, heard at 10 Hz as a live link is
        threading.Thread(target=_partners, args=([(p_off, p_off_peer), (p_gcs, p_gcs_peer)], alive),
                         daemon=True).start()
        time.sleep(0.3)
    dt = mission.control_dt
    go = mp.Event()
    bind = [p_off_peer, p_gcs_peer] if args.from_partner else None
    proc = mp.Process(target=_flooder, args=([("127.0.0.1", p_off), ("127.0.0.1", p_gcs)], args.rate,
                                             2 if args.from_partner else args.ports, args.seconds, bind, go))
    proc.start()
    rss: list[float] = []
    base, flood = _serve(srv, args.baseline_seconds, args.seconds, go, rss)
    proc.join(timeout=10)
    quiet = _report("no flood", base, dt)
    loud = _report(f"flood {args.rate:.0f}/s", flood, dt)
    print(f"p99 period error: {quiet['p99_dev_ms']:.2f} ms without the flood, {loud['p99_dev_ms']:.2f} ms with it "
          f"(same run, {args.baseline_seconds:g} s then {args.seconds:g} s)")
    print(f"memory: {rss[0]:.1f} MB when the flood started, {rss[-1]:.1f} MB at its end, max {max(rss):.1f} MB "
          f"(growth {max(rss) - rss[0]:+.1f} MB over {args.seconds:.0f} s)")
    c = srv.ap.counters
    print(f"links: {sum(e.strangers for e in srv.endpoints)} stranger datagrams dropped, "
          f"{sum(e.budget_stops for e in srv.endpoints)} reads stopped at a budget; "
          f"{c.requests_limited} requests over budget, {srv.ap.unsigned_rejected} badly signed refused, "
          f"{srv.stats.stalls} stalls dropped ({srv.stats.lost_wall_s:.3f} s); parameter lists: "
          f"{srv.ap.param_protocol.budget.spent} bytes streamed, {srv.ap.param_protocol.lists_restarted} restarted")
    alive.set()
    srv.close()


def _partners(pairs, stop: threading.Event) -> None:
    """Heartbeats at 10 Hz from each link's partner port (what they are sent is read and dropped)."""
    socks = []
    for port, peer in pairs:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", peer))
        s.setblocking(False)
        socks.append((s, port))
    enc = M.MAVLink(None, 255, 190)
    while not stop.wait(0.1):
        for s, port in socks:
            s.sendto(bytes(enc.heartbeat_encode(6, 8, 0, 0, 0).pack(enc)), ("127.0.0.1", port))
            try:
                while s.recv(65535):
                    pass
            except BlockingIOError:
                pass


if __name__ == "__main__":
    main()
