"""A user's ordinary mistakes through the command line, each as a user makes it: one line on stderr
saying what to do, exit status 2, never a traceback; what can still be done is done.

The cases: a port already in use (a second ``fxt sitl``, ``fxt fly --connect udpin:`` on it), a
connection URL without a scheme, ``--rerun`` / ``--json`` on a tlog that is not one of ours,
missing inputs (mission, profile, signing key, tlog), outputs that cannot be written (--json, --plot,
--csv, --out, --tlog), an unknown controller, --parquet without pyarrow, a bad --speed.
"""

from __future__ import annotations

import importlib.util
import os
import socket
import struct

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from fxt_offboard.mavlink.transport import free_udp_ports

from fault_helpers import MISSIONS, fxt, stderr_lines

T0_US = 1_700_000_000_000_000


def third_party_tlog(path) -> None:
    """An ArduCopter-like log (MAVLink 2): heartbeats, attitude and global position, no 'fxt meta'."""
    ap = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    out = []
    for k in range(200):
        t = T0_US + k * 50_000
        if k % 20 == 0:
            out.append((t, mavlink2.MAVLink_heartbeat_message(mavlink2.MAV_TYPE_QUADROTOR,
                                                              mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 5, 4, 3)))
        out.append((t, mavlink2.MAVLink_attitude_message(k * 50, 0.01 * k, 0.0, 3.1 - 0.05 * k, 0.0, 0.0, 0.0)))
        out.append((t, mavlink2.MAVLink_global_position_int_message(k * 50, 473977420 + k, 85455940, 500000,
                                                                    1000 + k, 0, 0, 0, 0)))
    path.write_bytes(b"".join(struct.pack(">Q", t) + bytes(m.pack(ap)) for t, m in out))


def _one_line(r, *needles: str) -> str:
    assert r.returncode == 2, (r.returncode, r.stdout[-500:], r.stderr[-1500:])
    assert "Traceback" not in r.stderr
    lines = stderr_lines(r.stderr)
    assert len(lines) == 1, r.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


@pytest.fixture
def held_port():
    """A UDP port this test process holds."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    try:
        yield s.getsockname()[1]
    finally:
        s.close()


@pytest.fixture
def theirs(tmp_path):
    path = tmp_path / "arducopter.tlog"
    third_party_tlog(path)
    return path


# ------------------------------------------------------------------------------------ ports, URLs
def test_a_second_sitl_on_a_used_port_names_the_holder(held_port):
    # Given a port held by another process (this test)
    # When `fxt sitl` is asked to serve on it
    r = fxt("sitl", "hover", "--port", str(held_port), "--no-gcs", timeout=60)
    # Then one line says the port is in use, by which process, and how to choose another
    _one_line(r, f"127.0.0.1:{held_port} is in use", f"pid {os.getpid()}", "--port")


@pytest.mark.slow
def test_a_sitl_whose_gcs_port_is_used_says_which_option(held_port):
    (free,) = free_udp_ports(1)
    r = fxt("sitl", "hover", "--port", str(free), "--gcs-port", str(held_port), timeout=60)
    _one_line(r, f"{held_port} is in use", "--gcs-port")


@pytest.mark.slow
def test_fly_listening_on_a_used_port_names_the_holder(held_port):
    r = fxt("fly", "hover", "--connect", f"udpin:127.0.0.1:{held_port}", timeout=60)
    _one_line(r, f"port {held_port} is in use", f"pid {os.getpid()}")


@pytest.mark.slow
def test_fly_with_no_autopilot_names_the_url_and_what_to_start(tmp_path):
    # Given nothing at all on a free loopback port
    (port,) = free_udp_ports(1)
    tlog = tmp_path / "f.tlog"
    # When `fxt fly` listens there for an autopilot (it waits 10 s)
    r = fxt("fly", "hover", "--connect", f"udpin:127.0.0.1:{port}", "--tlog", str(tlog), "-q", timeout=120)
    # Then it exits 1 (the flight could not be flown) in one line naming the URL and what to start,
    # and leaves no empty tlog behind
    assert r.returncode == 1 and "Traceback" not in r.stderr, (r.returncode, r.stderr[-800:])
    (line,) = stderr_lines(r.stderr)
    assert f"udpin:127.0.0.1:{port}" in line and "fxt sitl hover" in line and "--connect" in line, line
    assert not tlog.exists()


def test_a_connection_url_without_a_scheme_suggests_udpin():
    # When `fxt fly` is given HOST:PORT without udpin:/udpout:
    r = fxt("fly", "hover", "--connect", "127.0.0.1:14540", timeout=60)
    # Then one line says so and gives the URL to write
    _one_line(r, "no scheme", "udpin:127.0.0.1:14540")


@pytest.mark.slow
def test_a_connection_url_with_a_bad_port():
    _one_line(fxt("fly", "hover", "--connect", "udpin:127.0.0.1:http", timeout=60), "--connect", "not a number")


# ------------------------------------------------------------------------------------ tlogs not ours
def test_rerun_of_a_log_that_is_not_ours(theirs):
    # When `fxt replay --rerun` is given an ArduPilot log
    r = fxt("replay", str(theirs), "--rerun", timeout=60)
    # Then one line says it is not one of our flights and what --rerun needs
    _one_line(r, str(theirs), "not a flight of ours", "fxt fly")


def test_json_of_a_log_that_is_not_ours_writes_what_it_can(theirs, tmp_path):
    # When `fxt replay --json F --csv D` is given an ArduPilot log
    out = tmp_path / "m.json"
    r = fxt("replay", str(theirs), "--json", str(out), "--csv", str(tmp_path / "csv"), timeout=60)
    # Then the summary and the CSV tables are written, the JSON is not, and one line says why
    line = _one_line(r, "not a flight of ours", f"--json {out} was not written", "--csv")
    assert "Messages (by count)" in r.stdout
    assert not out.exists()
    assert (tmp_path / "csv" / "ATTITUDE.csv").is_file(), line


# ------------------------------------------------------------------------------------ missing inputs
MISSING = {
    "mission": (("simulate", "{tmp}/nowhere.toml"), ("nowhere.toml",)),
    "profile": (("simulate", "hover", "--profile", "{tmp}/nope.toml"), ("nope.toml",)),
    "signing key": (("run", "hover", "--signing-key", "{tmp}/key.bin"), ("key.bin",)),
    "tlog": (("replay", "{tmp}/gone.tlog"), ("gone.tlog",)),
    "controller file": (("simulate", "hover", "--controller", "{tmp}/mine.py:PD"), ("mine.py", "does not exist")),
    "controller name": (("simulate", "hover", "--controller", "pid"), ("pid", "afxtdobc")),
}


@pytest.mark.parametrize("case", [pytest.param(c, marks=() if c in ("mission", "controller name") else pytest.mark.slow)
                                  for c in MISSING])
def test_a_missing_input_is_one_line(tmp_path, case):
    args, needles = MISSING[case]
    r = fxt(*(a.format(tmp=tmp_path) for a in args), "-q", timeout=60)
    _one_line(r, *needles)


# ------------------------------------------------------------------------------------ outputs
def _outputs(tmp):
    blocker = tmp / "a_file"
    blocker.write_text("x")
    return {
        "simulate --json under a file": (("simulate", "hover", "--controller", "bc", "--json", f"{blocker}/m.json"),
                                         "--json"),
        "simulate --plot is a file": (("simulate", "hover", "--controller", "bc", "--plot", str(blocker)), "--plot"),
        "simulate --csv under a file": (("simulate", "hover", "--controller", "bc", "--csv", f"{blocker}/csv"),
                                        "--csv"),
        "compare --out is a file": (("compare", "hover", "--controller", "bc", "--out", str(blocker)), "--out"),
        "run --tlog under a file": (("run", "hover", "--tlog", f"{blocker}/t.tlog"), "--tlog"),
        "replay --plot is a file": (("replay", str(MISSIONS / "hover.toml"), "--plot", str(blocker)), "--plot"),
    }


OUTPUT_CASES = ["simulate --json under a file", "simulate --plot is a file", "simulate --csv under a file",
                "compare --out is a file", "run --tlog under a file", "replay --plot is a file"]


@pytest.mark.parametrize("case", [pytest.param(c, marks=() if c == "simulate --json under a file" else pytest.mark.slow)
                                  for c in OUTPUT_CASES])
def test_an_output_that_cannot_be_written_fails_before_any_work(tmp_path, case):
    # Given an output path whose folder is a regular file (or that is a file where a folder is needed)
    args, option = _outputs(tmp_path)[case]
    # When the command is run
    r = fxt(*args, "-q", timeout=60)
    # Then one line names the option and the path, before anything was flown
    _one_line(r, option, str(tmp_path / "a_file"))
    assert "RMSE" not in r.stdout


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("pyarrow") is not None, reason="pyarrow is installed")
def test_parquet_without_pyarrow_says_how_to_get_it(tmp_path):
    r = fxt("simulate", "hover", "--controller", "bc", "--parquet", str(tmp_path / "pq"), "-q", timeout=60)
    _one_line(r, "pyarrow", "pip install pyarrow")


@pytest.mark.slow
def test_a_bad_restream_speed(theirs):
    _one_line(fxt("replay", str(theirs), "--to", "udpout:127.0.0.1:9", "--speed", "fast", timeout=60), "--speed")
