"""Malformed input files through the command line, as a user meets them.

Missions and gain profiles (``python -m fxt_offboard.cli simulate BAD.toml``): every malformed case
exits 2 with exactly one line on stderr that names the file and the offending key, never a traceback.

tlogs (``fxt replay T``): damaged logs (truncated mid-frame, random bytes inserted) still replay
(exit 0) with a damage warning on stderr; a file without a single MAVLink frame (empty, a PNG)
exits 3; never a traceback. The good log is a real lockstep flight (hover, 2 s) flown in process.
"""

from __future__ import annotations

import random
import threading
from pathlib import Path

import pytest

from fxt_offboard.analysis import replay
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mavlink.tlog import read_tlog
from fxt_offboard.mavlink.transport import UdpEndpoint, free_udp_ports
from fxt_offboard.mission import load_mission
from fxt_offboard.offboard.flight import FlyOptions, fly_mission
from sitl.autopilot.server import SitlServer

from fault_helpers import MISSIONS, REPO, fxt, stderr_lines

HOVER_SRC = (MISSIONS / "hover.toml").read_text()
PROFILE_SRC = (REPO / "fxt_offboard" / "control" / "profiles" / "recommended.toml").read_text()
_STEPS = ('\n[[reference.step]]\nt = 5.0\npos_enu = [0.0, 0.0, 2.0]\nyaw_deg = 0.0\n'
          '\n[[reference.step]]\nt = 3.0\npos_enu = [0.0, 0.0, 1.0]\nyaw_deg = 0.0\n')


def _edit(src: str, old: str, new: str) -> str:
    assert old in src, old
    return src.replace(old, new, 1)


# case -> (mission text, the dotted key the message must name)
BAD_MISSIONS = {
    "missing key": (_edit(HOVER_SRC, "control_rate_hz = 250.0", "# (no control rate)"), "mission.control_rate_hz"),
    "wrong type": (_edit(HOVER_SRC, "duration = 10.0", 'duration = "10 s"'), "mission.duration"),
    "wrong type (bool)": (_edit(HOVER_SRC, "duration = 10.0", "duration = true"), "mission.duration"),
    "wrong type (vector)": (_edit(HOVER_SRC, "pos_enu = [0.0, 0.0, 1.0]   # rotors", 'pos_enu = "up"   # rotors'),
                            "initial.pos_enu"),
    "unknown key": (_edit(HOVER_SRC, "duration = 10.0", "duration = 10.0\ndurration = 3.0"), "mission.durration"),
    "unknown table": (HOVER_SRC + "\n[wind]\nspeed = 3.0\n", "wind"),
    "non-monotonic step times": (HOVER_SRC + _STEPS, "reference.step[2].t"),
    "repeated step time": (HOVER_SRC + '\n[[reference.step]]\nt = 0.0\npos_enu = [0.0, 0.0, 2.0]\nyaw_deg = 0.0\n',
                           "reference.step[1].t"),
    "out of range (rate)": (_edit(HOVER_SRC, "plant_rate_hz = 1000.0", "plant_rate_hz = -5.0"),
                            "mission.plant_rate_hz"),
    "out of range (inertia)": (_edit(HOVER_SRC, "inertia_scale = 1.3", "inertia_scale = 0.0"),
                               "scenario.inertia_scale"),
    "out of range (window)": (_edit(HOVER_SRC, "window = [0.0, 10.0]", "window = [5.0, 2.0]"), "metrics.window"),
    "out of range (pitch)": (_edit(HOVER_SRC, "[initial]", "[initial]\neuler_deg = [0.0, 95.0, 0.0]"),
                             "initial.euler_deg"),
    "non-finite nan": (_edit(HOVER_SRC, "duration = 10.0", "duration = nan"), "mission.duration"),
    "non-finite inf": (_edit(HOVER_SRC, "pos_enu = [0.0, 0.0, 1.0]   # rotors", "pos_enu = [0.0, 0.0, inf]   # rotors"),
                       "initial.pos_enu[2]"),
    "non-finite -inf": (_edit(HOVER_SRC, "yaw_deg = 0.0", "yaw_deg = -inf"), "reference.step[0].yaw_deg"),
    "non-finite 1e400": (_edit(HOVER_SRC, "duration = 10.0", "duration = 1e400"), "mission.duration"),
    "non-finite in a vector": (_edit(HOVER_SRC, "inertia_scale = 1.3", "inertia_scale = [1.0, nan, 1.0]"),
                               "scenario.inertia_scale[1]"),
    "unknown disturbance kind": (_edit(HOVER_SRC, "inertia_scale = 1.3",
                                       'inertia_scale = 1.3\n[[scenario.disturbance]]\nkind = "gust"\n'),
                                 "scenario.disturbance[0].kind"),
}


def _fast_few(cases, fast: set[str]) -> list:
    """Every case, the ones not in ``fast`` marked slow: each is a CLI process (~0.5 s), and the loader
    itself is checked case by case in process (tests/unit/mission/test_mission.py); the fast subset
    keeps one case per kind of error path."""
    assert fast <= set(cases)
    return [pytest.param(c, marks=() if c in fast else pytest.mark.slow) for c in cases]


def _assert_one_line_error(r, path: Path, key: str) -> None:
    assert r.returncode == 2, (r.returncode, r.stderr[-800:])
    assert "Traceback" not in r.stderr
    lines = stderr_lines(r.stderr)
    assert len(lines) == 1, r.stderr
    assert str(path) in lines[0] and f"'{key}'" in lines[0], lines[0]


@pytest.mark.parametrize("case", _fast_few(BAD_MISSIONS, {"missing key", "unknown table", "non-finite nan"}))
def test_malformed_mission_gives_one_line_naming_file_and_key(tmp_path, case):
    # Given a mission file with one defect
    text, key = BAD_MISSIONS[case]
    path = tmp_path / f"bad-{case.replace(' ', '_')}.toml"
    path.write_text(text)
    # When `fxt simulate` is given it
    r = fxt("simulate", str(path), "--controller", "bc", "-q", timeout=60)
    # Then it exits 2 with one stderr line naming the file and the key, and no traceback
    _assert_one_line_error(r, path, key)


def test_mission_with_a_huge_integer_gives_one_line(tmp_path):
    # Given a duration written as an integer with 400 digits (tomllib accepts it)
    path = tmp_path / "huge.toml"
    path.write_text(_edit(HOVER_SRC, "duration = 10.0", "duration = 1" + "0" * 400))
    # When `fxt simulate` is given it
    r = fxt("simulate", str(path), "--controller", "bc", "-q", timeout=60)
    # Then it exits 2 with one line naming the file and the key
    _assert_one_line_error(r, path, "mission.duration")


BAD_PROFILES = {
    "unknown key": (_edit(PROFILE_SRC, "tilt_max = 0.6", "tilt_max = 0.6\ntilt_maxx = 1.0"), "common.tilt_maxx"),
    "wrong type": (_edit(PROFILE_SRC, "tilt_max = 0.6", 'tilt_max = "steep"'), "common.tilt_max"),
    "non-finite": (_edit(PROFILE_SRC, "kappa1 = 1.5", "kappa1 = nan"), "afxtdobc.observer_trans.kappa1"),
    "missing key": (_edit(PROFILE_SRC, "kappa1 = 1.5\n", ""), "afxtdobc.observer_trans.kappa1"),
    "wrong length": (_edit(PROFILE_SRC, "k1 = [0.75, 0.75, 0.75]", "k1 = [0.75, 0.75]"), "afxtdobc.position.k1"),
    "out of range": (_edit(PROFILE_SRC, "k1 = [0.75, 0.75, 0.75]", "k1 = [-0.75, 0.75, 0.75]"),
                     "afxtdobc.position.k1[0]"),
}


@pytest.mark.parametrize("case", _fast_few(BAD_PROFILES, {"unknown key"}))
def test_malformed_profile_gives_one_line_naming_file_and_key(tmp_path, case):
    # Given a valid mission and a gain profile file with one defect
    text, key = BAD_PROFILES[case]
    path = tmp_path / f"profile-{case.replace(' ', '_')}.toml"
    path.write_text(text)
    # When `fxt simulate --profile` is given it
    r = fxt("simulate", str(MISSIONS / "hover.toml"), "--profile", str(path), "--controller", "bc", "-q",
            timeout=60)
    # Then it exits 2 with one stderr line naming the profile file and the key, and no traceback
    _assert_one_line_error(r, path, key)


# ------------------------------------------------------------------------------------- tlogs
@pytest.fixture(scope="module")
def good_tlog(tmp_path_factory) -> Path:
    """The tlog of a real lockstep flight: hover shortened to 2 s, afxtdobc, SITL in a thread."""
    d = tmp_path_factory.mktemp("tlogs")
    mpath = d / "hover2.toml"
    mpath.write_text(_edit(_edit(HOVER_SRC, "duration = 10.0", "duration = 2.0"),
                           "window = [0.0, 10.0]", "window = [0.0, 2.0]"))
    mission = load_mission(mpath)
    p_sitl, p_off = free_udp_ports(2)
    srv = SitlServer(mission.vehicle, [("offboard", UdpEndpoint(("127.0.0.1", p_sitl), ("127.0.0.1", p_off)))],
                     lockstep=True)
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()
    tlog = d / "good.tlog"
    try:
        out = fly_mission(mission, "afxtdobc", load_profile("recommended"), FlyOptions(), f"udpin:127.0.0.1:{p_off}",
                          tlog)
    finally:
        srv.stop()
        th.join(timeout=5)
        srv.close()
    assert out.completed and read_tlog(tlog).stats.clean
    return tlog


def _damaged(d: bytes, kind: str) -> bytes:
    """``d`` (a tlog's bytes) damaged one way, or a file that was never a tlog."""
    rng = random.Random(5)
    if kind == "truncated mid-frame":
        c = read_tlog(d)
        k = len(c) * 2 // 3
        return d[:int(c.offset[k]) + 7]  # the timestamp and 7 bytes of a frame
    if kind == "random bytes inserted":
        b = bytearray(d)
        for _ in range(20):
            p = rng.randrange(len(b))
            b[p:p] = rng.randbytes(rng.randint(1, 50))
        return bytes(b)
    if kind == "random bytes overwritten":
        b = bytearray(d)
        for _ in range(20):
            p = rng.randrange(len(b) - 64)
            b[p:p + 32] = rng.randbytes(32)
        return bytes(b)
    if kind == "zero-length":
        return b""
    if kind == "png":
        return b"\x89PNG\r\n\x1a\n" + b"\x00\x00\x00\rIHDR" + rng.randbytes(3000)
    if kind == "random bytes only":
        return rng.randbytes(20_000)
    raise AssertionError(kind)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["truncated mid-frame", "random bytes inserted", "random bytes overwritten"])
def test_damaged_tlog_replays_with_a_warning(good_tlog, tmp_path, kind):
    # Given a real flight's tlog, damaged
    path = tmp_path / f"{kind.replace(' ', '_')}.tlog"
    path.write_bytes(_damaged(good_tlog.read_bytes(), kind))
    # When `fxt replay` reads it
    r = fxt("replay", str(path), timeout=60)
    # Then it exits 0 with the summary, and stderr says the log is damaged (naming it); no traceback
    assert r.returncode == 0, r.stderr[-800:]
    assert "Traceback" not in r.stderr
    assert f"tlog {path}" in r.stdout and "DAMAGED" in r.stdout
    ours = [ln for ln in stderr_lines(r.stderr) if ln.startswith("fxt replay:")]
    assert len(ours) == 1 and str(path) in ours[0] and "damaged log" in ours[0], r.stderr


@pytest.mark.parametrize("kind", ["zero-length", "png", "random bytes only"])
def test_tlog_without_any_frame_exits_3(tmp_path, kind):
    # Given a "tlog" without a single MAVLink frame
    path = tmp_path / f"{kind.replace(' ', '_')}.tlog"
    path.write_bytes(_damaged(b"", kind))
    # When `fxt replay` reads it
    r = fxt("replay", str(path), timeout=60)
    # Then it exits 3 (README, "Exit status") in one line saying no MAVLink frame is in that file,
    # and prints no summary of an empty log; no traceback
    assert r.returncode == 3, (r.returncode, r.stderr[-800:])
    assert r.stderr.count("\n") == 1 and r.stdout == "", (r.stdout, r.stderr)
    assert str(path) in r.stderr and "not a tlog: no MAVLink frame" in r.stderr, r.stderr


@pytest.mark.parametrize("kind", ["missing", "directory"])
def test_replay_of_a_missing_file_or_a_directory_exits_2(tmp_path, kind):
    # Given a path that is not a file
    path = tmp_path / "nothing.tlog" if kind == "missing" else tmp_path
    # When `fxt replay` is given it
    r = fxt("replay", str(path), timeout=60)
    # Then it exits 2 with one line naming it
    assert r.returncode == 2, (r.returncode, r.stderr[-800:])
    lines = stderr_lines(r.stderr)
    assert len(lines) == 1 and str(path) in lines[0] and "Traceback" not in r.stderr


@pytest.mark.slow
@pytest.mark.parametrize("garbage", [b"\x7f" * 8, bytes(range(1, 21))], ids=["8 bytes 0x7f", "20 bytes 1..20"])
def test_garbage_before_a_frame_does_not_give_it_a_bogus_timestamp(good_tlog, garbage):
    # Given a real flight's tlog with garbage bytes inserted between one entry's timestamp and its frame
    d = good_tlog.read_bytes()
    c = read_tlog(d)
    good = replay.summarize(c)["duration_s"]
    f = int(c.offset[len(c) // 2])  # where that frame starts
    damaged = read_tlog(d[:f] + garbage + d[f:])
    # When it is read and summarized
    s = replay.summarize(damaged)
    # Then the damage is reported, and the log still spans the flight (not a thousand centuries)
    assert damaged.stats.bytes_skipped >= len(garbage)
    assert s["duration_s"] <= good + 1.0, s["duration_s"]
