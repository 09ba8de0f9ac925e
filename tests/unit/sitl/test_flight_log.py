"""The SITL's flight logs (docs/mavlink.md, "Flight logs"): ULog files written as the flight goes and
read back with pyulog (the reader PX4's own tools use), one per armed flight, in PX4's folder layout,
served over MAVLink's log protocol; a write error ends the log, never the flight."""

from __future__ import annotations

import errno
import io
import math

import pytest
from pymavlink.dialects.v20 import common as M

from sitl.autopilot.log_handler import BURST, DATA_LEN
from sitl.autopilot.log_store import LogStore
from sitl.autopilot.log_topics import INTERVALS_S, NAV_STATE, TOPICS
from sitl.autopilot.ulog import Topic, UlogWriter

from sitl_bench import Bench, Main, of_type, whole_texts

pyulog = pytest.importorskip("pyulog")
ULog = pyulog.ULog

UTC0 = 1_750_000_000.0  # 2025-06-15 15:06:40 UTC


def _store(tmp_path, name=None, clock=None):
    t = clock if clock is not None else [UTC0]
    return LogStore(tmp_path / "logs", lambda: t[0], name)


def _fly(b: Bench, seconds: float = 6.0, target=(5.0, 0.0, -5.0)) -> None:
    """Offboard to ``target`` (NED), then NAV_LAND and the auto-disarm."""
    b.offboard_target = target
    b.tick(10, b.feed_offboard)
    assert b.set_mode(Main.OFFBOARD) == M.MAV_RESULT_ACCEPTED
    assert b.arm() == M.MAV_RESULT_ACCEPTED
    b.tick(int(seconds / b.dt), b.feed_offboard)
    assert b.ack(M.MAV_CMD_NAV_LAND).result == M.MAV_RESULT_ACCEPTED
    for _ in range(40):
        b.tick(250)
        if not b.ap.commander.armed:
            break
    assert not b.ap.commander.armed


# ------------------------------------------------------------------------------ the file format
def test_the_writer_makes_files_pyulog_reads_and_rewrites_identically():
    t = Topic("vehicle_attitude", [("uint64_t", "timestamp"), ("float", "q[4]"), ("uint8_t", "quat_reset_counter"),
                                   ("bool", "ok"), ("double", "lat")])
    f = io.BytesIO()
    w = UlogWriter(f, 1000, [t], [("char[]", "sys_name", "PX4"), ("uint32_t", "ver_sw_release", 0x010E00FF)],
                   {"MC_ROLLRATE_P": 0.15, "NAV_RCL_ACT": 2})
    for i in range(5):
        w.write("vehicle_attitude", 1000 + 100 * i, 1.0, 0.0, 0.0, 0.25 * i, i, i % 2 == 0, 47.5 + i)
    w.log(6, 1150, "Takeoff detected")
    w.param("MC_ROLLRATE_P", 0.2)
    w.sync()
    w.flush()
    f.seek(0)
    u = ULog(f)
    assert not u.file_corruption
    assert u.msg_info_dict["sys_name"] == "PX4" and u.get_version_info_str() == "v1.14.0"
    assert u.initial_parameters["NAV_RCL_ACT"] == 2 and u.initial_parameters["MC_ROLLRATE_P"] == pytest.approx(0.15)
    assert [(ts, n) for ts, n, _ in u.changed_parameters] == [(1400, "MC_ROLLRATE_P")]
    assert [(m.log_level_str(), m.timestamp, m.message) for m in u.logged_messages] == [
        ("INFO", 1150, "Takeoff detected")]
    d = u.get_dataset("vehicle_attitude").data
    assert d["timestamp"].tolist() == [1000, 1100, 1200, 1300, 1400]
    assert d["q[3]"].tolist() == [0.0, 0.25, 0.5, 0.75, 1.0] and d["quat_reset_counter"].tolist() == [0, 1, 2, 3, 4]
    assert d["ok"].tolist() == [1, 0, 1, 0, 1] and d["lat"][-1] == 51.5
    # pyulog's own writer, fed what it read, writes a log that reads back the same (it writes no sync markers)
    again = io.BytesIO()
    u.write_ulog(again)
    again.seek(0)
    v = ULog(again)
    for prop in ("data_list", "message_formats", "msg_info_dict", "initial_parameters", "changed_parameters",
                 "logged_messages", "start_timestamp", "last_timestamp"):
        assert getattr(v, prop) == getattr(u, prop), prop


def test_a_topic_must_start_with_its_timestamp_and_use_known_types():
    with pytest.raises(ValueError, match="timestamp"):
        Topic("x", [("float", "y")])
    with pytest.raises(ValueError, match="type"):
        Topic("x", [("uint64_t", "timestamp"), ("float128", "y")])


# ------------------------------------------------------------------------------ one log per armed flight
def test_an_armed_flight_leaves_one_log_with_px4s_topics_at_their_rates(tmp_path):
    b = Bench(log_store=_store(tmp_path))
    _fly(b)
    (path,) = b.ap.logger.files
    # PX4's layout: the UTC date and time of the arming
    assert path.relative_to(tmp_path / "logs").as_posix() == "2025-06-15/15_06_40.ulg"
    u = ULog(str(path))
    assert not u.file_corruption
    names = {d.name for d in u.data_list}
    assert names == {t.name for t in TOPICS}
    arm_t = u.start_timestamp * 1e-6
    assert arm_t == pytest.approx(11 * b.dt, abs=b.dt)  # opened at the arming
    for name in ("vehicle_local_position", "vehicle_attitude", "vehicle_rates_setpoint", "actuator_outputs"):
        ts = u.get_dataset(name).data["timestamp"]
        rate = (len(ts) - 1) / ((ts[-1] - ts[0]) * 1e-6)
        assert rate == pytest.approx(1.0 / INTERVALS_S[name], rel=0.02), name
    # the last local position is where the vehicle ended, in NED
    lp = u.get_dataset("vehicle_local_position").data
    v = b.vehicle
    assert (lp["x"][-1], lp["y"][-1], lp["z"][-1]) == pytest.approx((v.pos[1], v.pos[0], -v.pos[2]), abs=1e-5)
    assert min(lp["z"]) < -4.5 and max(lp["x"]) > 4.5  # it flew to (5, 0, -5) NED
    # flight modes and arming as PX4 logs them
    st = u.get_dataset("vehicle_status").data
    navs = [int(n) for n in st["nav_state"]]
    assert navs[0] == NAV_STATE["OFFBOARD"] and NAV_STATE["AUTO.LAND"] in navs
    assert int(st["arming_state"][0]) == 2 and int(st["arming_state"][-1]) == 1
    assert "Disarmed (landed)" in [m.message for m in u.logged_messages]
    # the parameters at arming, with their types
    assert u.initial_parameters["MPC_XY_VEL_MAX"] == pytest.approx(b.ap.params["MPC_XY_VEL_MAX"])
    assert isinstance(u.initial_parameters["NAV_RCL_ACT"], int)
    # attitude quaternion and angular velocity in PX4's frames (FRD body in NED)
    att = u.get_dataset("vehicle_attitude").data
    q = [att[f"q[{i}]"][-1] for i in range(4)]
    assert math.hypot(*q) == pytest.approx(1.0, abs=1e-6)


def test_a_parameter_set_in_flight_is_logged_and_each_flight_gets_its_own_file(tmp_path):
    clock = [UTC0]
    b = Bench(log_store=_store(tmp_path, clock=clock))
    b.offboard_target = (0.0, 0.0, -3.0)
    b.tick(10, b.feed_offboard)
    b.set_mode(Main.OFFBOARD)
    b.arm()
    b.tick(250, b.feed_offboard)
    b.send(b.gcs.enc.param_set_encode(1, 1, b"MPC_XY_VEL_MAX", 7.5, M.MAV_PARAM_TYPE_REAL32))
    b.tick(250, b.feed_offboard)
    b.ack(M.MAV_CMD_NAV_LAND)
    for _ in range(40):
        b.tick(250)
        if not b.ap.commander.armed:
            break
    first = b.ap.logger.files[-1]
    u = ULog(str(first))
    assert [(n, v) for _, n, v in u.changed_parameters] == [("MPC_XY_VEL_MAX", 7.5)]
    # a second flight in the same second: a file of its own, the first untouched
    size = first.stat().st_size
    b.tick(10, b.feed_offboard)
    b.set_mode(Main.OFFBOARD)
    b.arm()
    b.tick(100, b.feed_offboard)
    b.ap.close()  # the SITL stops while armed: the log is finished all the same
    assert [p.name for p in b.ap.logger.files] == ["15_06_40.ulg", "15_06_40-2.ulg"]
    assert first.stat().st_size == size
    assert not ULog(str(b.ap.logger.files[1])).file_corruption


def test_a_named_store_keeps_logs_next_to_a_tlog(tmp_path):
    store = _store(tmp_path, name="run")
    assert store.new_path().name == "run.ulg"
    store.new_path().write_bytes(b"x")
    assert store.new_path().name == "run-2.ulg"


def test_a_killed_sitl_keeps_the_log_up_to_the_last_flush(tmp_path):
    b = Bench(log_store=_store(tmp_path))
    b.tick(10, b.feed_offboard)
    b.set_mode(Main.OFFBOARD)
    b.arm()
    b.tick(int(2.2 / b.dt), b.feed_offboard)  # then the process dies: no close
    path = b.ap.logger.path
    u = ULog(str(path))
    assert not u.file_corruption
    last = u.get_dataset("vehicle_local_position").data["timestamp"][-1] * 1e-6
    assert b.now - last < 0.5 + 0.1 + 1e-6  # FLUSH_S of simulated time, plus one position interval


class _FullDisk(io.BytesIO):
    """A file that takes ``room`` bytes and then fails as a full disk does."""

    def __init__(self, room: int):
        super().__init__()
        self.room = room

    def write(self, data) -> int:
        if self.tell() + len(data) > self.room:
            raise OSError(errno.ENOSPC, "No space left on device")
        return super().write(data)

    def close(self) -> None:
        self.kept = self.getvalue()  # what reached the disk
        super().close()


def test_a_full_disk_ends_the_log_with_one_warning_and_the_flight_goes_on(tmp_path, caplog):
    disk: list[_FullDisk] = []

    class FullStore(LogStore):
        def open(self, path):
            disk.append(_FullDisk(60_000))
            return disk[-1]

    b = Bench(log_store=FullStore(tmp_path / "logs", lambda: UTC0))
    b.offboard_target = (0.0, 0.0, -4.0)
    b.tick(10, b.feed_offboard)
    b.set_mode(Main.OFFBOARD)
    b.arm()
    sent = b.tick(int(4.0 / b.dt), b.feed_offboard)
    assert b.ap.commander.armed and b.vehicle.pos[2] == pytest.approx(4.0, abs=0.1)  # flying on
    assert not b.ap.logger.active
    warnings = [r for r in caplog.records if "flight log" in r.getMessage()]
    assert len(warnings) == 1 and "No space left on device" in warnings[0].getMessage()
    assert any("[logger]" in t and "No space left" in t for t in whole_texts(of_type(sent, "STATUSTEXT")))
    # what reached the disk reads back as a ULog
    u = ULog(io.BytesIO(disk[0].kept))
    assert not u.file_corruption and u.get_dataset("vehicle_local_position").data["timestamp"].size > 0


# ------------------------------------------------------------------------------ the log protocol
def _entries(b: Bench) -> list:
    b.send(b.gcs.enc.log_request_list_encode(1, 1, 0, 0xFFFF))
    return of_type(b.gcs.recv(), "LOG_ENTRY")


def _download(b: Bench, log_id: int, ofs: int, count: int, ticks: int = 0) -> bytes:
    b.send(b.gcs.enc.log_request_data_encode(1, 1, log_id, ofs, count))
    msgs = of_type(b.gcs.recv() + b.tick(ticks), "LOG_DATA")
    out = bytearray()
    for m in msgs:
        assert m.id == log_id and m.ofs == ofs + len(out)
        out += bytes(m.data[:m.count])
    return bytes(out)


def test_logs_are_listed_and_downloaded_byte_for_byte(tmp_path):
    clock = [UTC0]
    store = _store(tmp_path, clock=clock)
    b = Bench(log_store=store)
    assert [e.num_logs for e in _entries(b)] == [0]  # none yet
    _fly(b, seconds=2.0, target=(0.0, 0.0, -3.0))
    clock[0] += 60.0
    _fly(b, seconds=2.0, target=(0.0, 0.0, -3.0))
    files = b.ap.logger.files
    entries = _entries(b)
    # PX4's numbering: ids 0 .. n-1, oldest first, with each file's size and arming time
    assert [(e.id, e.num_logs, e.last_log_num) for e in entries] == [(0, 2, 1), (1, 2, 1)]
    assert [e.size for e in entries] == [p.stat().st_size for p in files]
    assert [e.time_utc for e in entries] == [int(UTC0), int(UTC0) + 60]
    # a MAVSDK-sized chunk comes at once, a whole-file request (QGroundControl's) in bursts per tick
    data = files[1].read_bytes()
    assert _download(b, 1, 0, BURST * DATA_LEN) == data[:BURST * DATA_LEN]
    n_bursts = -(-len(data) // (BURST * DATA_LEN))
    assert _download(b, 1, 0, 0xFFFFFFFF, ticks=n_bursts) == data
    # past the end: one empty LOG_DATA; an unknown id: nothing
    b.send(b.gcs.enc.log_request_data_encode(1, 1, 0, files[0].stat().st_size, 90))
    (end,) = of_type(b.gcs.recv(), "LOG_DATA")
    assert end.count == 0
    b.send(b.gcs.enc.log_request_data_encode(1, 1, 7, 0, 90))
    assert of_type(b.gcs.recv(), "LOG_DATA") == []


def test_a_transfer_stops_on_request_end_and_erase_empties_the_list(tmp_path):
    b = Bench(log_store=_store(tmp_path))
    _fly(b, seconds=2.0, target=(0.0, 0.0, -3.0))
    b.send(b.gcs.enc.log_request_data_encode(1, 1, 0, 0, 0xFFFFFFFF))
    assert len(of_type(b.gcs.recv(), "LOG_DATA")) == BURST
    b.send(b.gcs.enc.log_request_end_encode(1, 1))
    assert of_type(b.tick(5), "LOG_DATA") == []
    b.send(b.gcs.enc.log_erase_encode(1, 1))
    assert [e.num_logs for e in _entries(b)] == [0]
    assert list((tmp_path / "logs").rglob("*.ulg")) == []


def test_the_log_being_written_is_not_listed(tmp_path):
    b = Bench(log_store=_store(tmp_path))
    b.tick(10, b.feed_offboard)
    b.set_mode(Main.OFFBOARD)
    b.arm()
    b.tick(50, b.feed_offboard)
    assert b.ap.logger.active
    assert [e.num_logs for e in _entries(b)] == [0]
