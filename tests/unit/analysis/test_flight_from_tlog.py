"""Rebuilding a FlightLog from one of our tlogs: frames, joins, metadata, gaps, bulk conversion.

The per-tick internals are one DEBUG_FLOAT_ARRAY "FXT" (offboard, layout telemetry.FXT_LAYOUT) and
the simulator's ground truth one DEBUG_FLOAT_ARRAY "GT" (autopilot, flight_from_tlog.GT_SLICES).
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from fxt_offboard.analysis.flight_from_tlog import flight_from_tlog, meta_pairs, parse_meta_texts
from fxt_offboard.base.frames import frd_from_flu, ned_from_enu, q_ned_frd_from_enu_flu
from fxt_offboard.base.rotations import matrix_from_quat, quat_from_euler_zyx, wrap_pi
from fxt_offboard.mavlink.layouts import (
    AUTOPILOT_ID,
    FXT_ARRAY_ID,
    FXT_ARRAY_NAME,
    FXT_LAYOUT,
    FXT_OFFSETS,
    FXT_SIZE,
    GT_ARRAY_ID,
    GT_ARRAY_NAME,
    GT_LAYOUT,
    GT_SLICES,
    META_PREFIX,
    OFFBOARD_ID,
    meta_texts,
    pack_internals,
    unpack_internals,
)
from fxt_offboard.mavlink.tlog import TlogWriter, read_tlog
from fxt_offboard.mavlink.tlog import contents as tlog_contents
from fxt_offboard.mavlink.tlog import format as tlog_format
from fxt_offboard.sim.flightlog import LOG_FIELDS, FlightLog, FlightMeta

WALL0_US = 1_700_000_000_000_000
BOOT0_US = 5_000_000  # tick time of the first mission tick (us since boot)
DT = 0.004
NAN21 = [float("nan")] * 21
DFA_LEN = 58  # DEBUG_FLOAT_ARRAY.data
GT_KEYS = {"acc": "gt_acc", "eta_dd": "gt_edd", "force_ext": "gt_fext", "moment_ext": "gt_mext"}

META = FlightMeta(controller="AFxTDOBC", profile="paper", mission="reference_8", control_dt=DT, plant_dt=0.001,
                  mass=0.468, hover_omega=454.1999816894531, omega_min=0.0, omega_max=1000.0,
                  t_ob_bound=1.3, wall_time=12.0, extra={"onset_trans": 4.0, "onset_rot": 10.0})


# ------------------------------------------------------------------------ synthetic flight


def trajectory(n: int) -> dict[str, np.ndarray]:
    """Per-tick truth and controller internals in the paper's frames (ENU / FLU)."""
    t = np.arange(n) * DT
    z = np.zeros(n)
    tr = {
        "t": t,
        "pos": np.column_stack([1.0 + 0.5 * t, 2.0 - 0.2 * t, 3.0 + 0.1 * np.sin(t)]),
        "vel": np.column_stack([0.5 + 0 * t, -0.2 + 0.1 * t, 0.1 * np.cos(t)]),
        "euler": np.column_stack([0.1 * np.sin(3 * t), -0.05 + 0.2 * np.sin(t), math.radians(30) + 0.2 * t]),
        "omega": np.column_stack([0.3 * np.cos(3 * t), 0.02 + z, 0.2 + 0.1 * t]),
        "pos_ref": np.column_stack([1.0 + 0.5 * t, 2.0 + z, 3.0 + z]),
        "vel_ref": np.column_stack([0.5 + z, z, z]),
        "yaw_ref": math.radians(30) + 0.2 * t,
        "yaw_rate_ref": 0.2 + z,
        "euler_des": np.column_stack([0.01 + z, -0.02 + z, math.radians(30) + 0.2 * t]),
        "rate_sp": np.column_stack([0.1 + z, -0.2 + t, 0.3 + z]),
        "thrust": np.column_stack([4.6 + 0.1 * t, 4.5 + 0.1 * t, (np.arange(n) % 7 == 0).astype(float)]),
        "torque": np.column_stack([0.01 + z, -0.02 + z, 0.003 + z]),
        "d_hat_trans": np.column_stack([0.1 + z, 0.2 + z, -0.3 + z]),
        "d_hat_rot": np.column_stack([1.0 + z, -1.0 + z, 0.5 + z]),
        "model_t": np.column_stack([0.01 * t, 0.02 + z, -0.03 + z]),
        "model_r": np.column_stack([0.5 + z, 0.25 * t, -0.125 + z]),
        "gt_acc": np.column_stack([0.2 + z, 0.1 * t, -0.25 + z]),
        "gt_edd": np.column_stack([1.5 + z, -0.75 + z, 0.375 * t]),
        "gt_fext": np.column_stack([0.5 * (t > 0.2), z, z]),
        "gt_mext": np.column_stack([z, z, 0.05 * (t > 0.3)]),
        "rotor": np.column_stack([450 + 10 * t, 451 + z, 452 + z, 453 - 10 * t]),
        "rotor_cmd": np.column_stack([460 + 10 * t, 461 + z, 462 + z, 463 - 10 * t]),
    }
    return tr


def fxt_values(tr: dict[str, np.ndarray], k: int) -> dict[str, object]:
    """The offboard's internals for tick k, keyed as OffboardFlight._internals keys them."""
    return {
        "ref_pos": tr["pos_ref"][k], "ref_vel": tr["vel_ref"][k], "ref_yaw": float(tr["yaw_ref"][k]),
        "ref_yaw_rate": float(tr["yaw_rate_ref"][k]), "euler_des": tr["euler_des"][k],
        "rate_sp": tr["rate_sp"][k], "thrust_sp": float(tr["thrust"][k, 0]),
        "thrust_app": float(tr["thrust"][k, 1]), "saturated": float(tr["thrust"][k, 2]),
        "torque": tr["torque"][k], "d_hat_trans": tr["d_hat_trans"][k], "d_hat_rot": tr["d_hat_rot"][k],
        "trans_model": tr["model_t"][k], "rot_model": tr["model_r"][k], "rotor_cmd": tr["rotor_cmd"][k],
        "valid": 1.0,
    }


def gt_data(tr: dict[str, np.ndarray], k: int) -> list[float]:
    """The SITL's "GT" array for tick k: GT_SLICES filled, the rest zero (as sitl.autopilot.autopilot pads it)."""
    data = [0.0] * DFA_LEN
    for name, (a, b) in GT_SLICES.items():
        data[a:b] = [float(x) for x in tr[GT_KEYS[name]][k]]
    return data


def autopilot_values(tr: dict[str, np.ndarray], k: int) -> dict[str, tuple]:
    """What the SITL puts in ODOMETRY for tick k (NED / FRD, q FRD->NED, velocity in body FRD)."""
    q = q_ned_frd_from_enu_flu(quat_from_euler_zyx(*tr["euler"][k]))
    v_ned = ned_from_enu(tr["vel"][k])
    r = matrix_from_quat(q)  # FRD -> NED rows
    v_frd = tuple(sum(r[i][j] * v_ned[i] for i in range(3)) for j in range(3))  # R^T v
    return {"pos": ned_from_enu(tr["pos"][k]), "q": q, "v_frd": v_frd, "w_frd": frd_from_flu(tr["omega"][k])}


def write_flight(path: Path, tr: dict[str, np.ndarray], *, meta: FlightMeta = META, output: str = "motors",
                 pre: int = 6, post: int = 4, drop: set[tuple[str, int]] = frozenset(),
                 blank: set[tuple[str, int]] = frozenset(), gt: bool = True, t0_us: int | None = None,
                 odometry_override: dict | None = None) -> None:
    """Write one of our flights with pymavlink, in the order the link would record it.

    ``pre``/``post``: autopilot-only ticks before/after the mission; ``drop``: (what, tick) pairs
    not to write (``what`` is ``"FXT"``, ``"GT"``, ``"ACTUATOR"`` or ``"SETPOINT"``); ``blank``:
    (FXT_LAYOUT name, tick) pairs left out of that tick's "FXT" array (NaN there, as pack_internals
    fills a signal a controller lacks).
    """
    n = len(tr["t"])
    ap = mavlink2.MAVLink(None, srcSystem=AUTOPILOT_ID[0], srcComponent=AUTOPILOT_ID[1])
    ob = mavlink2.MAVLink(None, srcSystem=OFFBOARD_ID[0], srcComponent=OFFBOARD_ID[1])
    dt_us = int(round(DT * 1e6))
    with TlogWriter(path, background=False) as w:
        wall = WALL0_US

        def put(msg: object, mav: mavlink2.MAVLink) -> None:
            nonlocal wall
            w.write(msg.pack(mav), wall)  # type: ignore[attr-defined]  # msg: any generated message
            wall += 7

        put(mavlink2.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3), ap)
        for text in meta_texts(meta_pairs(meta, output, t0_us=t0_us)):
            put(mavlink2.MAVLink_statustext_message(6, text.encode()), ob)
        put(mavlink2.MAVLink_statustext_message(6, b"some other text"), ob)
        for k in range(-pre, n + post):
            kk = min(max(k, 0), n - 1)
            tick = BOOT0_US + k * dt_us
            v = autopilot_values(tr, kk)
            if odometry_override is not None:
                v = odometry_override
            put(mavlink2.MAVLink_odometry_message(tick, 1, 12, *v["pos"], list(v["q"]), *v["v_frd"], *v["w_frd"],
                                                  NAN21, NAN21, 0, 0, 0), ap)
            if ("ACTUATOR", k) not in drop:
                put(mavlink2.MAVLink_actuator_output_status_message(tick, 4, list(tr["rotor"][kk]) + [0.0] * 28), ap)
            if gt and ("GT", k) not in drop:
                put(mavlink2.MAVLink_debug_float_array_message(tick, GT_ARRAY_NAME.encode(), GT_ARRAY_ID,
                                                               gt_data(tr, kk)), ap)
            if not 0 <= k < n:
                continue
            if ("SETPOINT", k) not in drop:
                if output == "motors":
                    ctl = list(tr["rotor_cmd"][k] / meta.omega_max) + [0.0] * 4
                    put(mavlink2.MAVLink_set_actuator_control_target_message(tick, 0, 1, 1, ctl), ob)
                else:
                    rates = frd_from_flu(tr["rate_sp"][k])
                    put(mavlink2.MAVLink_set_attitude_target_message(tick // 1000, 1, 1, 128, [1, 0, 0, 0], *rates,
                                                                     0.5), ob)
            if ("FXT", k) not in drop:
                vals = {name: v for name, v in fxt_values(tr, k).items() if (name, k) not in blank}
                put(mavlink2.MAVLink_debug_float_array_message(tick, FXT_ARRAY_NAME.encode(), FXT_ARRAY_ID,
                                                               pack_internals(vals)), ob)


@pytest.fixture(scope="module")
def traj() -> dict[str, np.ndarray]:
    return trajectory(120)


@pytest.fixture(scope="module")
def motors_log(tmp_path_factory: pytest.TempPathFactory, traj: dict[str, np.ndarray]) -> FlightLog:
    p = tmp_path_factory.mktemp("tlog") / "motors.tlog"
    write_flight(p, traj)
    return flight_from_tlog(p)


F32 = {"rtol": 2e-6, "atol": 2e-6}  # DEBUG_FLOAT_ARRAY / ODOMETRY carry float32


# ---------------------------------------------------------------------------- frame checks


def test_hand_built_tick_frames(tmp_path: Path) -> None:
    """Hand-written NED/FRD numbers (no frames.py on the writer side) come back in ENU/FLU."""
    # Given: ODOMETRY at NED (2, 1, -3), heading 60 deg from north, 1 m/s forward, FRD rates (0.1, 0.2, 0.3)
    yaw_ned = math.radians(60)  # ENU yaw 30 deg = heading 60 deg from north
    q_yaw = (math.cos(yaw_ned / 2), 0.0, 0.0, math.sin(yaw_ned / 2))
    tr = trajectory(3)
    override = {"pos": (2.0, 1.0, -3.0), "q": q_yaw, "v_frd": (1.0, 0.0, 0.0), "w_frd": (0.1, 0.2, 0.3)}
    p = tmp_path / "hand.tlog"
    write_flight(p, tr, pre=0, post=0, odometry_override=override)
    # When: the flight is rebuilt
    fl = flight_from_tlog(p)
    # Then: ENU position, ENU yaw 30 deg, velocity 30 deg north of east, FLU rates
    np.testing.assert_allclose(fl.pos, [[1.0, 2.0, 3.0]] * 3, **F32)
    np.testing.assert_allclose(fl.euler, [[0.0, 0.0, math.radians(30)]] * 3, **F32)
    np.testing.assert_allclose(fl.vel, [[math.cos(math.radians(30)), math.sin(math.radians(30)), 0.0]] * 3, **F32)
    np.testing.assert_allclose(fl.omega, [[0.1, -0.2, -0.3]] * 3, **F32)

    # Given: a NED/FRD attitude roll 0.2, pitch -0.1 (nose down in FRD), heading 60 deg
    q_att = quat_from_euler_zyx(0.2, -0.1, yaw_ned)
    p2 = tmp_path / "hand2.tlog"
    write_flight(p2, tr, pre=0, post=0, odometry_override=dict(override, q=q_att))
    # When: rebuilt
    fl2 = flight_from_tlog(p2)
    # Then: FLU roll keeps its sign, pitch flips (FLU y = -FRD y), ENU yaw = 90 deg - heading
    np.testing.assert_allclose(fl2.euler, [[0.2, 0.1, math.radians(30)]] * 3, **F32)


def test_trajectory_round_trip(motors_log: FlightLog, traj: dict[str, np.ndarray]) -> None:
    # Given: a motors-mode flight written with pymavlink (NED/FRD on the wire, FXT/GT arrays per tick)
    # When: rebuilt (module fixture)
    fl = motors_log
    # Then: every field comes back in the paper's frames, at float32 precision
    assert len(fl) == len(traj["t"])
    np.testing.assert_allclose(fl.t, traj["t"], atol=1e-9)
    for f in ("pos", "vel", "euler", "omega", "pos_ref", "vel_ref", "yaw_ref", "euler_des", "rate_sp",
              "d_hat_trans", "d_hat_rot", "rotor", "rotor_cmd"):
        np.testing.assert_allclose(getattr(fl, f), traj[f], **F32, err_msg=f)
    np.testing.assert_allclose(fl.torque_cmd, traj["torque"], **F32)
    np.testing.assert_allclose(fl.thrust_cmd, traj["thrust"][:, 0], **F32)
    np.testing.assert_array_equal(fl.saturated, traj["thrust"][:, 2])
    np.testing.assert_allclose(fl.d_true_trans, traj["gt_acc"] - traj["model_t"], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(fl.d_true_rot, traj["gt_edd"] - traj["model_r"], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(fl.force_ext, traj["gt_fext"], **F32)
    np.testing.assert_allclose(fl.moment_ext, traj["gt_mext"], **F32)
    for name, (cols, _) in LOG_FIELDS.items():
        a = getattr(fl, name)
        assert a.dtype == np.float64 and a.shape == ((len(fl),) if cols == 0 else (len(fl), cols))
        assert np.isfinite(a).all(), name


def test_pre_and_post_mission_ticks_dropped(motors_log: FlightLog) -> None:
    # Given: 6 autopilot-only ticks before and 4 after the 120 mission ticks (no FXT there)
    # When: rebuilt (module fixture)
    rep = motors_log.meta.extra["tlog"]
    # Then: only the ticks with an FXT array are rows; the others are counted as dropped
    assert rep["odometry_ticks"] == 120 + 6 + 4
    assert rep["rows"] == 120 and rep["dropped_ticks"] == 10
    assert rep["missing"] == {}
    assert rep["stats"]["bytes_skipped"] == 0
    # and without a t0_us pair, mission time 0 is the first row
    assert motors_log.meta.extra["t0_us"] == BOOT0_US


def test_tick_without_fxt_is_not_a_row(tmp_path: Path, traj: dict[str, np.ndarray]) -> None:
    # Given: a flight whose offboard lost the FXT array of mission tick 50 (ODOMETRY still there)
    p = tmp_path / "nofxt.tlog"
    write_flight(p, traj, drop={("FXT", 50)})
    # When: rebuilt
    fl = flight_from_tlog(p)
    # Then: that tick is dropped like a pre/post-mission tick; its neighbours stay
    assert len(fl) == 119 and fl.meta.extra["tlog"]["dropped_ticks"] == 11
    np.testing.assert_allclose(fl.t, np.delete(traj["t"], 50), atol=1e-9)
    np.testing.assert_allclose(fl.pos, np.delete(traj["pos"], 50, axis=0), **F32)


# ---------------------------------------------------------------------------------- metadata


def test_metadata_round_trip(motors_log: FlightLog) -> None:
    # Given: META announced as "fxt meta" STATUSTEXTs (plus an unrelated text)
    # When: rebuilt (module fixture)
    m = motors_log.meta
    # Then: every FlightMeta field, the output mode and the onsets come back exactly
    for f in ("controller", "profile", "mission", "control_dt", "plant_dt", "mass", "hover_omega", "omega_min",
              "omega_max", "t_ob_bound"):
        assert getattr(m, f) == getattr(META, f), f
    assert m.wall_time is None
    assert m.extra["output"] == "motors"
    assert m.extra["onset_trans"] == 4.0 and m.extra["onset_rot"] == 10.0
    assert m.extra["source"] == "tlog"


def test_meta_texts_parse_and_limits() -> None:
    # Given: a meta without onsets and with t_ob_bound None, written the way the offboard writes it
    meta = FlightMeta(controller="BC", profile="p", mission="m", control_dt=0.002, plant_dt=0.0005, mass=1.0,
                      hover_omega=400.0, omega_min=10.0, omega_max=900.0, t_ob_bound=None)
    # When: turned into texts and parsed back among an unrelated text
    texts = meta_texts(meta_pairs(meta, "rates", t0_us=0))
    parsed, _pairs = parse_meta_texts(["unrelated", *texts])
    # Then: each text fits a STATUSTEXT and the values round trip
    assert all(t.startswith(META_PREFIX) and len(t.encode()) <= 50 for t in texts)
    assert parsed.t_ob_bound is None and parsed.control_dt == 0.002 and parsed.controller == "BC"
    assert parsed.extra == {"output": "rates", "t0_us": 0}
    assert "onset_trans" not in parsed.extra  # absent onsets stay absent (metrics test for None)
    # and a missing key, an unknown output mode or a too long pair raise
    with pytest.raises(ValueError, match="mass"):
        parse_meta_texts([t for t in texts if "mass=" not in t])
    with pytest.raises(ValueError, match="output"):
        meta_texts(meta_pairs(meta, "thrust"))
    long = FlightMeta(**{**meta.__dict__, "mission": "x" * 60})
    with pytest.raises(ValueError, match="too long"):
        meta_texts(meta_pairs(long, "motors"))


def test_no_metadata_or_no_ticks_raise(tmp_path: Path) -> None:
    # Given: a tlog with only a heartbeat
    p = tmp_path / "none.tlog"
    mav = mavlink2.MAVLink(None, 1, 1)
    with TlogWriter(p, background=False) as w:
        w.write(mavlink2.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3).pack(mav), WALL0_US)
    # When / Then: rebuilding it complains about the metadata
    with pytest.raises(ValueError, match="metadata"):
        flight_from_tlog(p)
    # Given: metadata and an FXT array but no ODOMETRY at its tick
    p2 = tmp_path / "noticks.tlog"
    ob = mavlink2.MAVLink(None, *OFFBOARD_ID)
    with TlogWriter(p2, background=False) as w:
        for text in meta_texts(meta_pairs(META, "motors")):
            w.write(mavlink2.MAVLink_statustext_message(6, text.encode()).pack(ob), WALL0_US)
        w.write(mavlink2.MAVLink_debug_float_array_message(BOOT0_US, FXT_ARRAY_NAME.encode(), FXT_ARRAY_ID,
                                                           pack_internals({})).pack(ob), WALL0_US + 1)
    # When / Then: there is no flight tick
    with pytest.raises(ValueError, match="no flight ticks"):
        flight_from_tlog(p2)


# --------------------------------------------------------------------------- modes and gaps


def test_rates_mode(tmp_path: Path, traj: dict[str, np.ndarray]) -> None:
    # Given: a rates-mode flight whose metadata says t0_us=0 (as OffboardFlight._write_meta does)
    p = tmp_path / "rates.tlog"
    write_flight(p, traj, output="rates", t0_us=0)
    # When: rebuilt
    fl = flight_from_tlog(p)
    # Then: rotor_cmd is the actual rotor speeds, rate_sp comes from FXT, and t is time since boot
    assert fl.meta.extra["output"] == "rates"
    np.testing.assert_allclose(fl.rotor_cmd, traj["rotor"], **F32)
    np.testing.assert_allclose(fl.rate_sp, traj["rate_sp"], **F32)
    np.testing.assert_allclose(fl.t, BOOT0_US * 1e-6 + traj["t"], atol=1e-9)
    assert fl.meta.extra["t0_us"] == 0


def test_rates_mode_rate_sp_falls_back_to_setpoint(tmp_path: Path, traj: dict[str, np.ndarray]) -> None:
    # Given: a rates-mode flight whose FXT rate_sp is NaN every 5th tick (SET_ATTITUDE_TARGET still sent)
    p = tmp_path / "rates_fb.tlog"
    write_flight(p, traj, output="rates", blank={("rate_sp", k) for k in range(0, 120, 5)})
    # When: rebuilt
    fl = flight_from_tlog(p)
    # Then: those rows take the streamed setpoint (FRD -> FLU) and are reported
    np.testing.assert_allclose(fl.rate_sp, traj["rate_sp"], **F32)
    assert fl.meta.extra["tlog"]["missing"]["RATE_SP"] == 24


def test_gaps_become_nan_or_hold(tmp_path: Path, traj: dict[str, np.ndarray]) -> None:
    # Given: a motors-mode flight missing GT at tick 7, rotor speeds at 9, 20 and 21, the setpoint at 11,
    # and with no d_hat_trans in the FXT array of tick 13
    drop = {("GT", 7), ("ACTUATOR", 9), ("SETPOINT", 11), ("ACTUATOR", 20), ("ACTUATOR", 21)}
    p = tmp_path / "gaps.tlog"
    write_flight(p, traj, drop=drop, blank={("d_hat_trans", 13)})
    # When: rebuilt
    fl = flight_from_tlog(p)
    # Then: every tick is still a row
    assert len(fl) == 120
    # ground truth is exact-tick only
    assert np.isnan(fl.d_true_trans[7]).all() and np.isnan(fl.force_ext[7]).all()
    assert np.isfinite(fl.d_true_trans[8]).all()
    # rotor speeds hold up to one control period, then are unknown
    np.testing.assert_allclose(fl.rotor[9], traj["rotor"][8], **F32)
    np.testing.assert_allclose(fl.rotor[20], traj["rotor"][19], **F32)
    assert np.isnan(fl.rotor[21]).all()
    # the rotor command is exact-tick only; an absent FXT signal is NaN and nothing else of that row is
    assert np.isnan(fl.rotor_cmd[11]).all()
    assert np.isnan(fl.d_hat_trans[13]).all() and np.isfinite(fl.d_hat_rot[13]).all()
    miss = fl.meta.extra["tlog"]["missing"]
    assert miss == {"GT": 1, "ACTUATOR_OUTPUT_STATUS": 1, "SET_ACTUATOR_CONTROL_TARGET": 1}


def test_without_ground_truth(tmp_path: Path, traj: dict[str, np.ndarray]) -> None:
    # Given: a flight with no "GT" array (a real autopilot) and t0_us one second before the first tick
    p = tmp_path / "nogt.tlog"
    write_flight(p, traj, gt=False, t0_us=BOOT0_US - 1_000_000)
    # When: rebuilt
    fl = flight_from_tlog(p)
    # Then: the ground-truth fields are NaN, reported missing, and t counts from the metadata's t0_us
    for f in ("d_true_trans", "d_true_rot", "force_ext", "moment_ext"):
        assert np.isnan(getattr(fl, f)).all(), f
    assert fl.meta.extra["tlog"]["missing"] == {"GT": 120}
    np.testing.assert_allclose(fl.d_hat_trans, traj["d_hat_trans"], **F32)
    np.testing.assert_allclose(fl.t, traj["t"] + 1.0, atol=1e-9)


def test_contents_and_path_give_the_same_log(tmp_path: Path, traj: dict[str, np.ndarray]) -> None:
    # Given: one tlog file
    p = tmp_path / "same.tlog"
    write_flight(p, traj)
    # When: rebuilt from its path and from its read_tlog contents
    a = flight_from_tlog(p)
    b = flight_from_tlog(read_tlog(p))
    # Then: the logs are identical
    for name in LOG_FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_fxt_layout_fits_debug_float_array_and_round_trips() -> None:
    # Given: the FXT layout and values for every signal (float32-exact) but one
    assert FXT_SIZE <= DFA_LEN
    assert len(FXT_ARRAY_NAME.encode()) <= 10 and len(GT_ARRAY_NAME.encode()) <= 10
    assert max(b for _, b in GT_SLICES.values()) <= DFA_LEN and len(GT_SLICES) == len(GT_LAYOUT)
    o = 0
    for name, n in FXT_LAYOUT:  # contiguous, in layout order
        assert FXT_OFFSETS[name] == (o, n)
        o += n
    assert o == FXT_SIZE
    values: dict[str, object] = {}
    x = 0.25
    for name, n in FXT_LAYOUT:
        values[name] = x if n == 1 else tuple(x + 0.5 * i for i in range(n))
        x += 4.0
    del values["torque"]
    # When: packed, sent as a DEBUG_FLOAT_ARRAY, decoded by pymavlink and unpacked
    data = pack_internals(values)
    ob = mavlink2.MAVLink(None, *OFFBOARD_ID)
    buf = mavlink2.MAVLink_debug_float_array_message(BOOT0_US, FXT_ARRAY_NAME.encode(), FXT_ARRAY_ID,
                                                     data).pack(ob)
    msg = mavlink2.MAVLink(None).decode(bytearray(buf))
    back = unpack_internals(msg.data)
    # Then: 58 floats, NaN past the layout and for the missing signal, every other value exact
    assert len(data) == DFA_LEN and all(math.isnan(v) for v in data[FXT_SIZE:])
    assert msg.name == FXT_ARRAY_NAME and msg.array_id == FXT_ARRAY_ID
    assert set(back) == {name for name, _ in FXT_LAYOUT}
    assert all(math.isnan(v) for v in back["torque"])  # type: ignore[union-attr]  # torque: a vector signal
    for name, v in values.items():
        assert back[name] == v, name
    assert all(math.isnan(v) for v in pack_internals({}))  # a controller with no signals: all NaN


# -------------------------------------------------------------------------- bulk conversion


def _pack_many(cls: type, values: dict[str, np.ndarray], sysid: int, compid: int) -> np.ndarray:
    """Vectorized MAVLink 2 packing (untruncated payloads) of many messages: (M, frame_len) uint8."""
    dt = tlog_contents._wire_dtype(cls)
    m = len(next(iter(values.values())))
    rec = np.zeros(m, dtype=dt)
    for k, v in values.items():
        rec[k] = v
    size = dt.itemsize
    frames = np.zeros((m, 10 + size + 2), dtype=np.uint8)
    frames[:, 0] = 0xFD
    frames[:, 1] = size
    frames[:, 4] = np.arange(m) % 256
    frames[:, 5] = sysid
    frames[:, 6] = compid
    frames[:, 7:10] = np.frombuffer(struct.pack("<I", cls.id)[:3], dtype=np.uint8)
    frames[:, 10:10 + size] = rec.view(np.uint8).reshape(m, size)
    crc = np.full(m, 0xFFFF, dtype=np.uint16)
    for j in range(1, 10 + size):
        crc = (crc >> 8) ^ tlog_format._CRC_T[(crc ^ frames[:, j]) & 0xFF]
    crc = (crc >> 8) ^ tlog_format._CRC_T[(crc ^ cls.crc_extra) & 0xFF]
    frames[:, -2] = crc & 0xFF
    frames[:, -1] = crc >> 8
    return frames


def fxt_matrix(tr: dict[str, np.ndarray]) -> np.ndarray:
    """The "FXT" data of every tick at once: (n, 58), NaN outside the layout (as pack_internals)."""
    n = len(tr["t"])
    out = np.full((n, DFA_LEN), np.nan)
    cols = {"ref_pos": tr["pos_ref"], "ref_vel": tr["vel_ref"], "ref_yaw": tr["yaw_ref"],
            "ref_yaw_rate": tr["yaw_rate_ref"], "euler_des": tr["euler_des"], "rate_sp": tr["rate_sp"],
            "thrust_sp": tr["thrust"][:, 0], "thrust_app": tr["thrust"][:, 1], "saturated": tr["thrust"][:, 2],
            "torque": tr["torque"], "d_hat_trans": tr["d_hat_trans"], "d_hat_rot": tr["d_hat_rot"],
            "trans_model": tr["model_t"], "rot_model": tr["model_r"], "rotor_cmd": tr["rotor_cmd"],
            "valid": np.ones(n)}
    for name, (o, k) in FXT_OFFSETS.items():
        out[:, o:o + k] = np.asarray(cols[name]).reshape(n, k)
    return out


def gt_matrix(tr: dict[str, np.ndarray]) -> np.ndarray:
    """The "GT" data of every tick at once: (n, 58), zero past GT_SLICES (as the SITL pads it)."""
    out = np.zeros((len(tr["t"]), DFA_LEN))
    for name, (a, b) in GT_SLICES.items():
        out[:, a:b] = tr[GT_KEYS[name]]
    return out


def fast_flight_bytes(tr: dict[str, np.ndarray], output: str = "motors") -> bytes:
    """A long flight tlog built with numpy (pymavlink would need seconds for 25 k ticks)."""
    n = len(tr["t"])
    tick = (BOOT0_US + np.arange(n) * int(DT * 1e6)).astype(np.uint64)
    q = np.array([q_ned_frd_from_enu_flu(quat_from_euler_zyx(*e)) for e in tr["euler"].tolist()])
    pos_ned = np.column_stack([tr["pos"][:, 1], tr["pos"][:, 0], -tr["pos"][:, 2]])
    cols: list[np.ndarray] = []
    cols.append(_pack_many(mavlink2.MAVLink_odometry_message, {
        "time_usec": tick, "frame_id": np.full(n, 1), "child_frame_id": np.full(n, 12),
        "x": pos_ned[:, 0], "y": pos_ned[:, 1], "z": pos_ned[:, 2], "q": q,
        "vx": np.zeros(n), "vy": np.zeros(n), "vz": np.zeros(n),
        "rollspeed": np.zeros(n), "pitchspeed": np.zeros(n), "yawspeed": np.zeros(n)}, *AUTOPILOT_ID))
    act = np.zeros((n, 32))
    act[:, :4] = tr["rotor"]
    cols.append(_pack_many(mavlink2.MAVLink_actuator_output_status_message,
                           {"time_usec": tick, "active": np.full(n, 4), "actuator": act}, *AUTOPILOT_ID))
    cols.append(_pack_many(mavlink2.MAVLink_debug_float_array_message, {
        "time_usec": tick, "array_id": np.full(n, GT_ARRAY_ID), "name": np.full(n, GT_ARRAY_NAME.encode()),
        "data": gt_matrix(tr)}, *AUTOPILOT_ID))
    ctl = np.zeros((n, 8))
    ctl[:, :4] = tr["rotor_cmd"] / META.omega_max
    cols.append(_pack_many(mavlink2.MAVLink_set_actuator_control_target_message, {
        "time_usec": tick, "controls": ctl, "group_mlx": np.zeros(n), "target_system": np.ones(n),
        "target_component": np.ones(n)}, *OFFBOARD_ID))
    cols.append(_pack_many(mavlink2.MAVLink_debug_float_array_message, {
        "time_usec": tick, "array_id": np.full(n, FXT_ARRAY_ID), "name": np.full(n, FXT_ARRAY_NAME.encode()),
        "data": fxt_matrix(tr)}, *OFFBOARD_ID))
    wall = (WALL0_US + np.arange(n * len(cols)) * 10).astype(">u8").view(np.uint8).reshape(n, len(cols), 8)
    body = np.concatenate([np.concatenate([wall[:, i], c], axis=1) for i, c in enumerate(cols)], axis=1)
    ob = mavlink2.MAVLink(None, *OFFBOARD_ID)
    texts = meta_texts(meta_pairs(META, output))
    head = b"".join(struct.pack(">Q", WALL0_US - 1000 + i) + bytes(
        mavlink2.MAVLink_statustext_message(6, t.encode()).pack(ob)) for i, t in enumerate(texts))
    return head + body.tobytes()


def test_fast_packer_is_real_mavlink() -> None:
    # Given: a 5-tick flight built by the numpy packer
    tr = trajectory(5)
    # When: indexed and decoded by pymavlink
    c = read_tlog(fast_flight_bytes(tr))
    odo = list(c.iter_messages("ODOMETRY"))
    dfa = list(c.iter_messages("DEBUG_FLOAT_ARRAY"))
    # Then: every frame checks out and decodes to what was packed
    assert c.stats.clean and c.stats.frames_ok == len(c)
    assert len(odo) == 5 and odo[0].child_frame_id == 12
    fxt = [m for m in dfa if m.name == FXT_ARRAY_NAME]
    gt = [m for m in dfa if m.name == GT_ARRAY_NAME]
    assert len(fxt) == 5 and len(gt) == 5
    assert (fxt[0].get_srcSystem(), fxt[0].get_srcComponent()) == OFFBOARD_ID
    assert (gt[0].get_srcSystem(), gt[0].get_srcComponent()) == AUTOPILOT_ID
    back = unpack_internals(fxt[2].data)
    np.testing.assert_allclose(back["ref_pos"], tr["pos_ref"][2], **F32)
    np.testing.assert_allclose(back["rotor_cmd"], tr["rotor_cmd"][2], **F32)
    a, b = GT_SLICES["eta_dd"]
    np.testing.assert_allclose(gt[2].data[a:b], tr["gt_edd"][2], **F32)


def test_long_flight_converts(tmp_path: Path) -> None:
    """25,000 ticks (speed is left to the benchmarks: no wall-clock assertion here)."""
    # Given: a 100 s flight at 250 Hz on disk
    n = 25_000
    tr = trajectory(n)
    p = tmp_path / "long.tlog"
    p.write_bytes(fast_flight_bytes(tr))
    # When: rebuilt
    fl = flight_from_tlog(p)
    # Then: every tick is a row with the right values
    assert len(fl) == n and fl.meta.extra["tlog"]["missing"] == {}
    np.testing.assert_allclose(fl.t, tr["t"], atol=1e-9)
    np.testing.assert_allclose(fl.pos, tr["pos"], **F32)
    np.testing.assert_allclose(fl.euler[:, :2], tr["euler"][:, :2], rtol=1e-5, atol=2e-6)
    np.testing.assert_allclose(wrap_pi(fl.euler[:, 2] - tr["euler"][:, 2]), 0.0, atol=2e-6)  # yaw wraps
    np.testing.assert_allclose(fl.rotor_cmd, tr["rotor_cmd"], rtol=1e-6)
    np.testing.assert_allclose(fl.d_hat_rot, tr["d_hat_rot"], **F32)
    np.testing.assert_allclose(fl.d_true_rot, tr["gt_edd"] - tr["model_r"], rtol=1e-5, atol=1e-6)
