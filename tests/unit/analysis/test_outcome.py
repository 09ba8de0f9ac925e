"""Run outcomes (docs/design.md §13.6) on synthetic records with known answers, and the offboard's
one-state-at-a-time watch held to the same answer as the whole-record detector."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fxt_offboard.analysis.outcome import DIVERGED, FLOWN, LOST, detect_outcome, scored_part
from fxt_offboard.mission.loss import LossLimits, LossWatch
from fxt_offboard.sim.flightlog import LOG_FIELDS, FlightLog, FlightMeta

DT = 0.004
LIM = LossLimits()


def _log(n: int = 1000, **fields: np.ndarray) -> FlightLog:
    meta = FlightMeta("test", "p", "m", DT, 0.001, 0.468, 620.0, 0.0, 1000.0)
    rows = {name: np.zeros(n) if cols == 0 else np.zeros((n, cols)) for name, (cols, _) in LOG_FIELDS.items()}
    rows["t"] = np.arange(n) * DT
    rows["pos"][:, 2] = 1.0
    rows["pos_ref"][:, 2] = 1.0
    rows.update(fields)
    return FlightLog(meta=meta, **rows)


def _watch(flog: FlightLog) -> tuple[float, str] | None:
    w = LossWatch(LIM)
    for k in range(len(flog)):
        why = w.update(float(flog.t[k]), flog.pos[k], flog.vel[k], flog.euler[k], flog.pos_ref[k])
        if why is not None:
            return float(flog.t[k]), why
    return None


def _tilted(start_s: float, hold_s: float, deg: float, axis: int = 0) -> FlightLog:
    eul = np.zeros((1000, 3))
    t = np.arange(1000) * DT
    eul[(t >= start_s) & (t < start_s + hold_s), axis] = math.radians(deg)
    return _log(euler=eul)


def _agree(flog: FlightLog):
    o = detect_outcome(flog, LIM)
    w = _watch(flog)
    if o.kind == LOST:
        assert w is not None and w[0] == pytest.approx(o.t_s) and w[1] == o.reason
    else:
        assert w is None
    return o


def test_a_level_hover_is_flown():
    o = _agree(_log())
    assert o.kind == FLOWN and o.t_s is None and o.reason is None


@pytest.mark.parametrize("axis, name", [(0, "roll"), (1, "pitch")])
def test_a_tilt_past_60_deg_held_for_the_trigger_time_is_lost_at_the_trigger(axis, name):
    o = _agree(_tilted(1.0, 0.5, -75.0, axis))
    assert o.kind == LOST and o.t_s == pytest.approx(1.3) and o.reason == f"{name} 75 deg beyond 60 deg for 0.3 s"


def test_a_tilt_past_60_deg_shorter_than_the_trigger_time_is_not():
    assert _agree(_tilted(1.0, 0.28, 89.0)).kind == FLOWN
    assert _agree(_tilted(1.0, 0.5, 59.0)).kind == FLOWN


def test_a_step_is_not_an_error_but_flying_off_its_path_is():
    n = 1000
    t = np.arange(n) * DT
    ref = np.zeros((n, 3))
    ref[:, 2] = 1.0
    ref[t >= 0.4, 2] = 21.0  # a 20 m climb: its bound is 5 + 0.5 * 20 = 15 m
    pos = np.zeros((n, 3))
    pos[:, 2] = 1.0
    assert _agree(_log(pos=pos, pos_ref=ref)).kind == FLOWN  # (still at the start: on the path)
    pos[t >= 1.0, 0] = 16.0  # 16 m sideways from 1 s on
    o = _agree(_log(pos=pos, pos_ref=ref))
    assert o.kind == LOST and o.t_s == pytest.approx(2.0) and o.reason.startswith("16 m from the reference path")
    pos[t >= 1.0, 0] = 14.0  # inside the bound
    assert _agree(_log(pos=pos, pos_ref=ref)).kind == FLOWN


def test_ground_contact_at_speed_is_lost_at_once_and_a_gentle_touch_is_not():
    n = 1000
    pos, vel = np.zeros((n, 3)), np.zeros((n, 3))
    pos[:, 2], pos[500:, 2] = 1.0, 0.0
    vel[500:, 2] = -0.5
    assert _agree(_log(pos=pos, vel=vel)).kind == FLOWN
    vel[500:, 2] = -3.0
    o = _agree(_log(pos=pos, vel=vel))
    assert o.kind == LOST and o.t_s == pytest.approx(2.0) and o.reason == "hit the ground at 3.0 m/s"


def test_a_run_the_simulator_stopped_is_diverged_unless_a_rule_fired_first():
    o = detect_outcome(_log(500), LIM, stopped=True)
    assert o.kind == DIVERGED and o.t_s == pytest.approx(499 * DT)
    assert detect_outcome(_tilted(0.5, 3.0, 120.0), LIM, stopped=True).kind == LOST


def test_the_scored_part_ends_at_the_event():
    flog = _tilted(1.0, 0.5, 80.0)
    o = detect_outcome(flog, LIM)
    part = scored_part(flog, o)
    assert part.t[-1] == pytest.approx(o.t_s) and len(part) == int(round(o.t_s / DT)) + 1
    whole = _log()
    assert len(scored_part(whole, detect_outcome(whole, LIM))) == len(whole)  # (a flown run: all of it)
