"""Third-party client rigs for the integration tests: ``fxt sitl`` as a subprocess on free loopback
ports, a mavsdk_server bound to its offboard link (MAVSDK-Python's gRPC API), and mavproxy.py on its
GCS link driven through stdin. Every wait has a deadline; every process started is ended in ``stop``."""

from __future__ import annotations

import asyncio
import re
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
HOVER = ROOT / "missions" / "hover.toml"
LOOPBACK = "127.0.0.1"
START_S = 20.0  # deadline for a client to see the SITL
SITL_MAX_SIM_S = 150.0  # --duration: a real-time SITL stops by itself even if teardown never runs


# ---------------------------------------------------------------------------------------- helpers
def free_udp_ports(n: int) -> list[int]:
    socks = []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind((LOOPBACK, 0))
            socks.append(s)
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((LOOPBACK, 0))
        return s.getsockname()[1]


def stop_process(p: subprocess.Popen | None, grace: float = 5.0) -> None:
    if p is None or p.poll() is not None:
        return
    p.terminate()
    try:
        p.wait(grace)
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait(grace)


def tail(path: Path, n: int = 4000) -> str:
    try:
        return path.read_text(errors="replace")[-n:]
    except OSError:
        return ""


class Sitl:
    """``fxt sitl`` as a subprocess on free loopback ports; output goes to a file."""

    def __init__(self, workdir: Path, mission: Path | None = HOVER, realtime: bool = True, gcs: bool = True,
                 speed: float = 1.0, duration: float = SITL_MAX_SIM_S, log_dir: Path | None = None,
                 extra: tuple[str, ...] = ()):
        self.port, self.remote_port, self.gcs_port, self.gcs_remote_port = free_udp_ports(4)
        self.log = workdir / "sitl.log"
        self.log_dir = log_dir if log_dir is not None else workdir / "logs"  # the flight logs (.ulg)
        cmd = [sys.executable, "-m", "fxt_offboard.cli", "sitl", *([str(mission)] if mission is not None else []),
               "--port", str(self.port), "--remote-port", str(self.remote_port),
               "--duration", str(duration), "--log-dir", str(self.log_dir), *extra]
        if realtime:
            cmd += ["--realtime", "--speed", str(speed)]
        if gcs:
            cmd += ["--gcs-port", str(self.gcs_port), "--gcs-remote-port", str(self.gcs_remote_port)]
        else:
            cmd.append("--no-gcs")
        self._out = open(self.log, "wb")  # noqa: SIM115 -- the SITL's output while it runs, closed in stop()
        self.proc = subprocess.Popen(cmd, cwd=ROOT, stdout=self._out, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL)

    def check_alive(self) -> None:
        if self.proc.poll() is not None:
            pytest.fail(f"the SITL exited with code {self.proc.returncode}:\n{tail(self.log)}")

    def stop(self) -> None:
        stop_process(self.proc)
        self._out.close()


# ------------------------------------------------------------------------------------------ MAVSDK
def _mavsdk_module():
    """The gRPC MAVSDK-Python API and its mavsdk_server binary, or skip."""
    for name in ("mavsdk_grpc", "mavsdk"):
        try:
            mod = __import__(name)
        except Exception:  # noqa: BLE001 -- not installed, or a broken install: skip either way
            continue
        if not hasattr(mod, "System"):
            continue  # mavsdk >= 4 is the native binding, not the gRPC API
        server = Path(mod.__file__).parent / "bin" / "mavsdk_server"
        if not server.is_file():
            found = shutil.which("mavsdk_server")
            server = Path(found) if found else None
        if server is not None:
            return name, server
    pytest.skip("MAVSDK (pip install mavsdk-grpc) with a mavsdk_server binary is not installed")


class MavsdkRig:
    """A real-time SITL and a mavsdk_server listening where the SITL's offboard link sends."""

    def __init__(self, workdir: Path, mission: Path | None = HOVER, speed: float = 1.0,
                 duration: float = SITL_MAX_SIM_S):
        self.mod_name, server = _mavsdk_module()
        self.sitl = Sitl(workdir, mission, gcs=False, speed=speed, duration=duration)
        self.grpc_port = free_tcp_port()
        self.server_log = workdir / "mavsdk_server.log"
        self._out = open(self.server_log, "wb")  # noqa: SIM115 -- the server's output while it runs, closed in stop()
        self.server = subprocess.Popen(
            [str(server), "-p", str(self.grpc_port), f"udpin://{LOOPBACK}:{self.sitl.remote_port}"],
            stdout=self._out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        deadline = time.monotonic() + START_S
        while "Server started" not in tail(self.server_log, 100_000):
            self.sitl.check_alive()
            if self.server.poll() is not None or time.monotonic() > deadline:
                self.stop()
                pytest.fail(f"mavsdk_server did not discover the SITL:\n{self.logs()}")
            time.sleep(0.1)

    def logs(self) -> str:
        srv = re.sub(r"\x1b\[[0-9;]*m", "", tail(self.server_log))
        return f"--- mavsdk_server ---\n{srv}\n--- sitl ---\n{tail(self.sitl.log)}"

    def run(self, scenario, timeout: float = 45.0):
        """Run ``scenario(drone, mavsdk_module)`` with a fresh System on this server, bounded in time."""
        mod = __import__(self.mod_name)

        async def main():
            drone = mod.System(mavsdk_server_address=LOOPBACK, port=self.grpc_port)
            await asyncio.wait_for(drone.connect(), 10)
            return await scenario(drone, mod)

        try:
            return asyncio.run(asyncio.wait_for(main(), timeout))
        except Exception as exc:  # pytest's fail/xfail/skip are BaseExceptions and pass through
            if self.sitl.proc.poll() is not None:
                pytest.fail(f"the SITL died under MAVSDK ({exc!r}):\n{self.logs()}")
            raise AssertionError(f"MAVSDK scenario failed: {exc!r}\n{self.logs()}") from exc

    def stop(self) -> None:
        stop_process(self.server)
        self._out.close()
        self.sitl.stop()


async def _first(stream, timeout: float = 5.0):
    async def get():
        async for x in stream:
            return x
    return await asyncio.wait_for(get(), timeout)


async def _until(stream, pred, timeout: float):
    """The first item of ``stream`` for which ``pred`` holds (TimeoutError otherwise); the last seen
    item is reported on timeout."""
    last = []

    async def get():
        async for x in stream:
            last[:] = [x]
            if pred(x):
                return x
    try:
        return await asyncio.wait_for(get(), timeout)
    except TimeoutError:
        raise AssertionError(f"condition not met within {timeout} s; last: {last[0] if last else None}") from None


class MavproxySession:
    """mavproxy.py on the SITL's GCS link, driven through its stdin; its output is collected."""

    def __init__(self, workdir: Path, exe: str, mission: Path | None = HOVER, speed: float = 1.0):
        self.sitl = Sitl(workdir, mission, gcs=True, speed=speed)
        self.lines: list[str] = []
        self._lock = threading.Lock()
        self.proc = subprocess.Popen(
            [sys.executable, exe, f"--master=udpin:{LOOPBACK}:{self.sitl.gcs_remote_port}", "--no-state"],
            cwd=workdir, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            bufsize=1)
        self._reader = threading.Thread(target=self._read, daemon=True, name="mavproxy-out")
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            with self._lock:
                self.lines.append(line.rstrip("\n"))

    @property
    def text(self) -> str:
        with self._lock:
            return "\n".join(self.lines)

    def send(self, command: str) -> int:
        """Send a command line; returns the output position before it (for expect)."""
        mark = len(self.text)
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        return mark

    def expect(self, pattern: str, timeout: float = 10.0, since: int = 0) -> re.Match:
        deadline = time.monotonic() + timeout
        while True:
            m = re.search(pattern, self.text[since:])
            if m:
                return m
            self.sitl.check_alive()
            if self.proc.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"MAVProxy output has no /{pattern}/ after {timeout} s:\n{self.text[-4000:]}\n"
                            f"--- sitl ---\n{tail(self.sitl.log)}")
            time.sleep(0.05)

    def stop(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.stdin.close()  # end of input: MAVProxy's input loop stops it and unloads its modules
                self.proc.wait(5)
            except (OSError, ValueError, subprocess.TimeoutExpired):
                pass
        stop_process(self.proc)
        self.sitl.stop()


