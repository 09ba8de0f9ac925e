"""``fxt replay FILE.ulg``: a PX4 flight log (here one the SITL wrote) summarized, plotted and exported;
a damaged or foreign file is one line on stderr and exit status 2."""

from __future__ import annotations

from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as M

from fxt_offboard.analysis.replay_ulog import UlogError, is_ulog, read_ulog, summarize_ulog
from fxt_offboard.cli.main import main
from sitl.autopilot.log_store import LogStore

from sitl_bench import Bench, Main

pytest.importorskip("pyulog")


@pytest.fixture(scope="module")
def ulg(tmp_path_factory) -> Path:
    """A short flight of the SITL's: OFFBOARD at 3 m, then NAV_LAND and the auto-disarm."""
    tmp = tmp_path_factory.mktemp("ulog")
    b = Bench(log_store=LogStore(tmp / "logs", lambda: 1_750_000_000.0))
    b.offboard_target = (1.0, 0.0, -3.0)
    b.tick(10, b.feed_offboard)
    b.set_mode(Main.OFFBOARD)
    b.arm()
    b.tick(1000, b.feed_offboard)
    b.ack(M.MAV_CMD_NAV_LAND)
    for _ in range(40):
        b.tick(250)
        if not b.ap.commander.armed:
            break
    (path,) = b.ap.logger.files
    return path


def test_the_summary_lists_topics_modes_and_messages(ulg, capsys, tmp_path):
    assert main(["replay", str(ulg), "--plot", str(tmp_path / "p"), "--csv", str(tmp_path / "c")]) == 0
    out = capsys.readouterr().out
    assert "ULog " in out and "sys_name=PX4" in out and "software v1.14.0" in out
    for topic in ("vehicle_local_position", "vehicle_attitude", "vehicle_rates_setpoint", "actuator_outputs",
                  "vehicle_status"):
        assert topic in out
    assert "OFFBOARD" in out and "AUTO.LAND" in out and "Disarmed (landed)" in out
    assert sorted(p.name for p in (tmp_path / "p").iterdir()) == ["actuators.png", "attitude_ned.png",
                                                                  "position_ned.png", "rates_frd.png"]
    lines = (tmp_path / "c" / "vehicle_local_position_0.csv").read_text().splitlines()
    head = lines[0].split(",")
    assert head[0] == "timestamp" and {"x", "y", "z", "vx", "heading"} <= set(head)
    z = [float(r.split(",")[head.index("z")]) for r in lines[1:]]
    assert min(z) == pytest.approx(-3.0, abs=0.1)


def test_the_summary_as_data_counts_samples_and_modes(ulg):
    s = summarize_ulog(read_ulog(ulg), ulg)
    topics = {t["name"]: t for t in s["topics"]}
    assert topics["vehicle_attitude"]["rate_hz"] == pytest.approx(20.0, rel=0.02)
    assert [m["mode"] for m in s["modes"]][:2] == ["OFFBOARD", "AUTO.LAND"]
    assert s["arming"][-1]["event"] == "disarm"


def _corrupt(ulg: Path, tmp_path: Path) -> dict[str, Path]:
    data = ulg.read_bytes()
    mid = bytearray(data)
    mid[len(mid) // 2:len(mid) // 2 + 64] = bytes(range(64))
    files = {"garbage inside": bytes(mid), "no header": b"hello, not a log\n" * 4, "empty": b"",
             "cut in its definitions": data[:2000]}
    out = {}
    for k, v in files.items():
        p = tmp_path / (k.replace(" ", "_") + ".ulg")
        p.write_bytes(v)
        out[k] = p
    return out


@pytest.mark.parametrize("kind", ["garbage inside", "no header", "empty", "cut in its definitions"])
def test_a_damaged_ulog_is_one_line_and_exit_status_2(ulg, tmp_path, capsys, kind):
    path = _corrupt(ulg, tmp_path)[kind]
    assert is_ulog(path)
    with pytest.raises(UlogError):
        read_ulog(path)
    assert main(["replay", str(path)]) == 2
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and "Traceback" not in cap.err
    assert cap.out == ""


def test_a_log_cut_at_its_end_reads_up_to_the_cut(ulg, tmp_path, capsys):
    cut = tmp_path / "cut.ulg"
    data = ulg.read_bytes()
    cut.write_bytes(data[:int(len(data) * 0.6) + 5])  # mid-message, as a killed process leaves it
    assert main(["replay", str(cut)]) == 0
    assert "vehicle_local_position" in capsys.readouterr().out


@pytest.mark.parametrize("opt", [["--json", "m.json"], ["--rerun"], ["--to", "udpout:127.0.0.1:14550"]])
def test_options_for_tlogs_are_refused_on_a_ulog_in_one_line(ulg, tmp_path, capsys, opt):
    if opt[0] == "--json":
        opt = ["--json", str(tmp_path / "m.json")]
    assert main(["replay", str(ulg), *opt]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and opt[0] in err[0] and "ULog" in err[0]
