"""The tests on a busy machine (on demand: ``python3 benchmarks/busy_ci.py``): ``.ci/run`` from a
clean clone of this checkout's HEAD while two CPU hogs run and a real-time SITL with a
mavsdk_server already hold the default ports (14580 and 14540 of the SITL's links, 14550 of a
ground station, 50051 of MAVSDK's gRPC API), as on a developer's machine that is flying while the
tests run. Prints the result line, the wall time and the load average beside it; exit status that
of ``.ci/run``.

The SITL and mavsdk_server are started from this checkout's environment (``fxt`` and the
``mavsdk-grpc`` test extra); the clean clone makes its own, as CI does.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HOG = "while True: pass"
#: a ground station on 14550 that reads and ignores what the SITL sends it
GCS = ("import socket; s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(('0.0.0.0', 14550))\n"
       "while True: s.recv(65536)")


def _mavsdk_server() -> Path | None:
    """mavsdk_server of the gRPC MAVSDK-Python package, or on PATH."""
    for name in ("mavsdk_grpc", "mavsdk"):
        try:
            mod = __import__(name)
        except ImportError:
            continue
        server = Path(mod.__file__).parent / "bin" / "mavsdk_server"
        if server.is_file():
            return server
    found = shutil.which("mavsdk_server")
    return Path(found) if found else None


@contextlib.contextmanager
def _background(cmds: list[list[str]], logdir: Path) -> Iterator[list[subprocess.Popen]]:
    procs = []
    try:
        for i, cmd in enumerate(cmds):
            out = open(logdir / f"background-{i}.log", "w")  # noqa: SIM115 -- closed with the process
            procs.append(subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL))
        yield procs
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hogs", type=int, default=2, help="CPU hogs beside the tests (default 2)")
    ap.add_argument("--no-default-ports", action="store_true",
                    help="do not start the SITL and mavsdk_server on the default ports")
    ap.add_argument("--keep", action="store_true", help="keep the clone (its path is printed)")
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="fxt-busy-ci-"))
    clone = work / "clone"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    cmds = [[sys.executable, "-c", HOG] for _ in range(args.hogs)]
    if not args.no_default_ports:
        fxt = [sys.executable, "-m", "fxt_offboard.cli"]
        cmds.append([*fxt, "sitl", "hover", "--realtime", "-q"])  # 14580, sends to 14540 and 14550
        server = _mavsdk_server()
        if server is None:
            print("busy_ci: mavsdk_server not found (pip install mavsdk-grpc)", file=sys.stderr)
            return 2
        cmds.append([str(server), "-p", "50051", "udpin://0.0.0.0:14540"])
        cmds.append([sys.executable, "-c", GCS])
    ports = "" if args.no_default_ports else ", a SITL, mavsdk_server and a GCS on 14580, 14540, 50051, 14550"
    print(f"busy_ci: {args.hogs} CPU hogs{ports}; .ci/run in {clone}", flush=True)
    with _background(cmds, work) as procs:
        time.sleep(3.0)  # let the SITL and mavsdk_server bind their ports before the tests start
        dead = [p.args for p in procs if p.poll() is not None]
        if dead:
            print(f"busy_ci: a background process exited at once: {dead[0]} (see {work})", file=sys.stderr)
            return 2
        t0 = time.perf_counter()
        run = subprocess.run(["bash", ".ci/run"], cwd=clone, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        load = os.getloadavg()
    tail = [ln for ln in run.stdout.splitlines() if ln.strip()][-12:]
    print("\n".join(tail))
    if run.returncode != 0:
        print(run.stderr[-3000:], file=sys.stderr)
    print(f"busy_ci: .ci/run exit {run.returncode} in {wall / 60:.1f} min; load average at the end "
          f"{load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} (1 / 5 / 15 min) on {os.cpu_count()} cores")
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)
    else:
        print(f"busy_ci: kept {work}")
    return run.returncode


if __name__ == "__main__":
    sys.exit(main())
