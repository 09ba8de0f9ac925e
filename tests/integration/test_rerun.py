"""Re-running a controller on a recorded flight (fxt_offboard.analysis.rerun).

Real tlogs: missions/step_z.toml flown once per output mode (motors, rates) in lockstep against the
SITL (server in a daemon thread, offboard through fxt_offboard.offboard.flight.fly_mission), once per module.
"""

from __future__ import annotations

import logging
import struct
import sys
import threading
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fxt_offboard.analysis.rerun import FXT_SIGNALS, RerunReport, rerun
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mavlink.tlog import TlogContents, TlogWriter, read_tlog
from fxt_offboard.mavlink.transport import UdpEndpoint, free_udp_ports
from fxt_offboard.mission import load_mission, missions_dir
from fxt_offboard.offboard.flight import FlyOptions, fly_mission
from sitl.autopilot.server import SitlServer

pytestmark = pytest.mark.slow  # every test reads the two lockstep flights of a module fixture (seconds)

MISSION = missions_dir() / "step_z.toml"
OB = (1, 191)  # the offboard's (sysid, compid)
FXT_TICKS = 2500  # 10 s mission at 250 Hz: one FXT array per mission tick


def _fly(output: str, tlog: Path) -> None:
    mission = load_mission(MISSION)
    p1, p2 = free_udp_ports(2)
    srv = SitlServer(mission.vehicle, [("offboard", UdpEndpoint(("127.0.0.1", p1), ("127.0.0.1", p2)))], lockstep=True)
    stop = threading.Event()
    th = threading.Thread(target=srv.run, kwargs={"until": stop.is_set}, name=f"sitl-{output}", daemon=True)
    th.start()
    try:
        outcome = fly_mission(mission, "afxtdobc", load_profile("recommended"), FlyOptions(output=output),
                      f"udpin:127.0.0.1:{p2}", tlog)
    finally:
        stop.set()
        th.join(5.0)
        srv.close()
    assert outcome.completed, outcome.reason


@pytest.fixture(scope="module")
def flights(tmp_path_factory: pytest.TempPathFactory) -> dict[str, TlogContents]:
    d = tmp_path_factory.mktemp("rerun")
    old = sys.getswitchinterval()
    sys.setswitchinterval(2e-4)  # SITL and offboard share this process: hand the GIL over quickly
    try:
        out = {}
        for output in ("motors", "rates"):
            _fly(output, d / f"{output}.tlog")
            out[output] = read_tlog(d / f"{output}.tlog")
    finally:
        sys.setswitchinterval(old)
    return out


# ------------------------------------------------------------------------------------ helpers


def _setpoints(c: TlogContents, output: str) -> np.ndarray:
    name = "SET_ACTUATOR_CONTROL_TARGET" if output == "motors" else "SET_ATTITUDE_TARGET"
    return c.select(name, *OB)


def _fxt_count(c: TlogContents) -> int:
    da = c.arrays("DEBUG_FLOAT_ARRAY", *OB)
    return int(np.count_nonzero(da["name"] == b"FXT"))


def _rebuild(c: TlogContents, change: Callable[[int, bytes], bytes | list[bytes] | None]) -> TlogContents:
    """The same log with frame i replaced by ``change(i, frame)`` (None drops it, a list inserts)."""
    parts = []
    for i in range(len(c)):
        fr = change(i, c.frame(i))
        for f in [] if fr is None else fr if isinstance(fr, list) else [fr]:
            parts.append(struct.pack(">Q", int(c.time_us[i])) + f)
    return read_tlog(b"".join(parts))


def _offboard_mav(seq: int) -> mavlink2.MAVLink:
    mav = mavlink2.MAVLink(None, srcSystem=OB[0], srcComponent=OB[1])
    mav.seq = seq
    return mav


def _with_meta(c: TlogContents, key: str, value: str | None) -> TlogContents:
    """Replace (or, with None, drop) the metadata pair ``key``."""
    meta = {int(i) for i in c.select("STATUSTEXT", *OB)}

    def change(i: int, fr: bytes) -> bytes | None:
        if i not in meta:
            return fr
        msg = c.decode(i)
        if not msg.text.startswith(f"fxt meta {key}="):
            return fr
        if value is None:
            return None
        mav = _offboard_mav(msg.get_seq())
        return bytes(mav.statustext_encode(msg.severity, f"fxt meta {key}={value}".encode()).pack(mav))

    return _rebuild(c, change)


def _row(rep: RerunReport, name: str) -> str:
    """The signal's row, with its "first difference" line when it has one."""
    lines = rep.format().splitlines()
    i = next(i for i, line in enumerate(lines) if line.strip().startswith(name + " "))
    detail = i + 1 < len(lines) and lines[i + 1].startswith(" " * 21) and not lines[i + 1].strip().startswith("-")
    more = lines[i + 1] if detail else ""
    return f"{lines[i]} {more.strip()}"


# ------------------------------------------------------------------------------------ same controller


@pytest.mark.parametrize("output", ["motors", "rates"])
def test_the_controller_that_flew_reproduces_its_log_exactly(flights: dict[str, TlogContents], output: str) -> None:
    # Given a lockstep flight of AFxTDOBC/recommended
    c = flights[output]
    # When the tlog is rerun with its own metadata (controller, profile, airframe)
    rep = rerun(c)
    # Then every setpoint and every logged internal signal is reproduced at every tick
    assert rep.identical, rep.format()
    assert rep.same_controller and rep.controller == "afxtdobc" and rep.profile == "recommended"
    assert rep.output == output and rep.warnings == []
    want = {"setpoint.rotor"} if output == "motors" else {"setpoint.rates", "setpoint.thrust"}
    names = {s.name for s in rep.signals}
    assert want | set(FXT_SIGNALS) <= names
    for s in rep.signals:
        assert s.identical and s.max_abs == 0.0 and s.rms == 0.0 and s.first_diff_t is None, s
    # fed: every tick the offboard answered, from t = 0 (before arming) through landing
    n_sp = len(_setpoints(c, output)) - rep.resent_setpoints  # lockstep resends are the same frame again
    assert rep.steps == n_sp == rep.odometry_ticks
    assert rep.skipped_ticks == rep.repeated_ticks == 0
    assert rep.t_first == 0.0 and rep.t_last > 10.0  # the mission is 10 s, then the landing
    assert _fxt_count(c) == FXT_TICKS
    for s in rep.signals:
        assert s.ticks == (n_sp if s.source == "setpoint" else FXT_TICKS), s
    text = rep.format()
    assert "RESULT: IDENTICAL" in text and "the controller that flew" in text
    assert "identical" in _row(rep, "rate_sp") and "identical" in _row(rep, want.pop())


def test_logged_float32_references_suffice_for_step_z(flights: dict[str, TlogContents]) -> None:
    # Given step_z (references exact in float32), When the references are read from the log only
    rep = rerun(flights["motors"], mission=False)
    # Then the rerun is still exact, and says where the references came from
    assert rep.identical, rep.format()
    assert rep.references.startswith("logged FXT arrays") and "held" in rep.references
    # and with the bundled mission (default) they come from it, and agree with the log
    auto = rerun(flights["motors"])
    assert "mission 'step_z'" in auto.references
    assert all(auto.signal(n).identical for n in ("ref_pos", "ref_vel", "ref_yaw", "ref_yaw_rate"))


# ------------------------------------------------------------------------------------ other controllers


def test_another_controller_reports_where_and_how_much_it_differs(flights: dict[str, TlogContents]) -> None:
    # Given the motors flight of AFxTDOBC, When BC is rerun on the same recorded states
    rep = rerun(flights["motors"], controller="bc")
    # Then the report is not identical and says it is a different controller
    assert not rep.identical and not rep.same_controller
    assert rep.controller == "bc" and rep.logged_controller == "afxtdobc"
    rotor = rep.signal("setpoint.rotor")
    assert not rotor.identical
    assert rotor.max_abs > 10.0  # rad/s: BC commands the climb differently
    assert 0.0 < rotor.rms < rotor.max_abs
    assert rotor.first_diff_t is not None and rotor.first_diff_t < 1.5
    assert rotor.differing_ticks > rotor.ticks // 2
    assert abs(rotor.first_diff_rerun - rotor.first_diff_logged) > 1e-6 * abs(rotor.first_diff_logged)
    # BC has no observer: its estimates are NaN where AFxTDOBC logged numbers
    for name in ("d_hat_trans", "d_hat_rot"):
        s = rep.signal(name)
        assert s.nan_mismatch == s.ticks == FXT_TICKS and not s.identical
    assert rep.signal("thrust_sp").max_abs > 0.1
    text = rep.format()
    assert "controller bc instead of afxtdobc" in text and "RESULT: DIFFERENT" in text
    assert "DIFFERENT" in _row(rep, "setpoint.rotor") and f"t={rotor.first_diff_t:.3f}s" in _row(rep, "setpoint.rotor")
    assert "2500 ticks NaN vs a number" in _row(rep, "d_hat_trans")


def test_another_controller_on_the_rates_flight(flights: dict[str, TlogContents]) -> None:
    rep = rerun(flights["rates"], "bc")
    assert not rep.identical
    thr = rep.signal("setpoint.thrust")
    assert not thr.identical and thr.max_abs > 0.01 and thr.ticks == rep.odometry_ticks
    text = rep.format()
    assert "setpoint.thrust" in text[text.index("RESULT: DIFFERENT"):]


def test_another_profile_is_flagged(flights: dict[str, TlogContents]) -> None:
    rep = rerun(flights["motors"], profile="paper")
    assert not rep.identical and rep.controller == "afxtdobc" and rep.profile == "paper"
    assert "profile paper instead of recommended" in rep.format()
    assert rep.signal("setpoint.rotor").max_abs > 1.0


def test_unknown_controller_is_refused(flights: dict[str, TlogContents]) -> None:
    with pytest.raises(ValueError, match="unknown controller"):
        rerun(flights["motors"], "pid")


# ------------------------------------------------------------------------------------ detection


def test_a_tampered_setpoint_is_located_and_float32_rounding_is_not(flights: dict[str, TlogContents]) -> None:
    # Given the motors log with the rotor 2 command of a tick near 4 s moved by 1e-4 (0.1 rad/s), and the
    # rotor 1 command of one near 8 s by one float32 ulp
    c = flights["motors"]
    sp = c.arrays("SET_ACTUATOR_CONTROL_TARGET", *OB)
    ticks, first, count = np.unique(sp["time_usec"], return_index=True, return_counts=True)
    # two ticks answered once (not resent), so the tampered frame has no unchanged twin
    k1, k2 = (int(np.flatnonzero(count[k:] == 1)[0]) + k for k in (1000, 2000))
    i1, i2 = (int(sp["_index"][first[k]]) for k in (k1, k2))
    moved: dict[int, float] = {}

    def change(i: int, fr: bytes) -> bytes:
        if i not in (i1, i2):
            return fr
        msg = c.decode(i)
        ctl = [float(x) for x in msg.controls]
        if i == i1:
            ctl[1] = float(np.float32(ctl[1] - 1e-4))
        else:
            ctl[0] = float(np.nextafter(np.float32(ctl[0]), np.float32(0.0)))
        moved[i] = msg.time_usec * 1e-6
        mav = _offboard_mav(msg.get_seq())
        return bytes(mav.set_actuator_control_target_encode(msg.time_usec, msg.group_mlx, msg.target_system,
                                                            msg.target_component, ctl).pack(mav))

    tampered = _rebuild(c, change)
    # When it is rerun
    rep = rerun(tampered)
    # Then exactly that tick of that signal differs, with its size, and the one-ulp change passes
    assert not rep.identical and [s.name for s in rep.differing] == ["setpoint.rotor"]
    s = rep.signal("setpoint.rotor")
    assert s.differing_ticks == 1 and s.first_diff_index == k1 and s.first_diff_component == 1
    assert s.first_diff_t == pytest.approx(moved[i1]) and s.first_diff_t == pytest.approx(ticks[k1] * 1e-6)
    assert moved[i2] == pytest.approx(ticks[k2] * 1e-6)
    assert s.max_abs == pytest.approx(0.1, rel=1e-2)  # 1e-4 * omega_max
    assert s.first_diff_rerun - s.first_diff_logged == pytest.approx(0.1, rel=1e-2)


def test_resent_answers_are_not_steps_and_unseen_states_are_not_fed(flights: dict[str, TlogContents]) -> None:
    # Given the motors log plus (a) a lockstep resend: tick 500's state and answer repeated byte for
    # byte, and (b) a state 2 ms after tick 1500 that no setpoint answers (the offboard never saw it)
    c = flights["motors"]
    base = rerun(c)
    od = c.arrays("ODOMETRY", 1, 1)
    sp = c.arrays("SET_ACTUATOR_CONTROL_TARGET", *OB)
    t500, t1500 = int(sp["time_usec"][500]), int(sp["time_usec"][1500])
    i_sp = int(sp["_index"][500])
    i_od = int(od["_index"][np.flatnonzero(od["time_usec"] == t500)[0]])
    i_od2 = int(od["_index"][np.flatnonzero(od["time_usec"] == t1500)[-1]])
    ap = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)

    def change(i: int, fr: bytes) -> bytes | list[bytes]:
        if i == i_sp:
            return [fr, c.frame(i_od), fr]  # answer, the state again, the same answer again
        if i == i_od2:
            msg = c.decode(i)
            msg.time_usec += 2000
            return [fr, bytes(msg.pack(ap))]
        return fr

    edited = _rebuild(c, change)
    # When rerun
    rep = rerun(edited)
    # Then the resend is recognised (no extra step) and the unanswered state is skipped
    assert rep.identical, rep.format()
    assert rep.resent_setpoints == base.resent_setpoints + 1
    assert rep.skipped_ticks == 1 and rep.odometry_ticks == base.odometry_ticks + 1
    assert rep.steps == base.steps
    assert any("never answered" in w for w in rep.warnings)


# ------------------------------------------------------------------------------------ metadata


def test_a_log_without_our_metadata_is_a_clear_value_error(flights: dict[str, TlogContents], tmp_path: Path) -> None:
    # Given the flight with its "fxt meta" STATUSTEXTs stripped
    meta = {int(i) for i in flights["motors"].select("STATUSTEXT", *OB)}
    bare = _rebuild(flights["motors"], lambda i, fr: None if i in meta else fr)
    assert len(bare) == len(flights["motors"]) - len(meta) > 0
    # When / Then
    with pytest.raises(ValueError, match=r"not a tlog of one of our flights.*fxt meta"):
        rerun(bare)
    # And a foreign log (a ground station's heartbeats) likewise
    mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    path = tmp_path / "gcs.tlog"
    with TlogWriter(path, background=False) as w:
        for k in range(5):
            w.write(bytes(mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav)), 1_700_000_000_000_000 + k * 1_000_000)
    with pytest.raises(ValueError, match=f"{path.name} is not a tlog of one of our flights"):
        rerun(path)
    # And incomplete metadata names what is missing
    with pytest.raises(ValueError, match=r"incomplete flight metadata.*control_dt"):
        rerun(_with_meta(flights["motors"], "control_dt", None))


def test_airframe_parameters_that_disagree_are_warned_about(flights: dict[str, TlogContents],
                                                            caplog: pytest.LogCaptureFixture) -> None:
    # Given metadata claiming a heavier vehicle than the bundled paper_quad
    c = _with_meta(flights["motors"], "mass", "0.5")
    # When rerun
    with caplog.at_level(logging.WARNING, logger="fxt_offboard.analysis.rerun"):
        rep = rerun(c)
    # Then it warns (report and log) and still reruns with paper_quad (which is what flew)
    assert any("mass" in w and "0.5" in w and "paper_quad" in w for w in rep.warnings)
    assert any("mass" in r.getMessage() for r in caplog.records)
    assert "! airframe paper_quad: mass" in rep.format()
    assert rep.identical


def test_a_profile_that_is_not_bundled_must_be_given(flights: dict[str, TlogContents]) -> None:
    c = _with_meta(flights["motors"], "profile", "my_gains")
    with pytest.raises(ValueError, match=r"'my_gains'.*pass profile="):
        rerun(c)
    rep = rerun(c, profile=load_profile("recommended"))
    assert rep.identical and not rep.same_controller  # same gains, another name
