"""A law that loses the vehicle over MAVLink: `fxt run` (SITL and offboard, real UDP on 127.0.0.1)
of a 20 m climb under the (4.1) disturbances, which flips AFxTDOBC with profile R. The offboard's
loss rule fires within PX4's trigger time of the tilt passing FD_FAIL_R, it asks for flight
termination, the SITL terminates (its ULog says so), and the run is reported lost_control, exit 6,
scored only up to the loss; the in-process simulator gives the same outcome at the same time."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.integration

CLIMB = """
[mission]
name = "climb20"
duration = 12.0
plant_rate_hz = 1000.0
control_rate_hz = 250.0
airframe = "paper_quad"

[initial]
pos_enu = [0.0, 0.0, 1.0]

[[reference.step]]
t = 0.0
pos_enu = [0.0, 0.0, 1.0]
yaw_deg = 0.0

[[reference.step]]
t = 2.0
pos_enu = [0.0, 0.0, 21.0]
yaw_deg = 0.0

[scenario]
inertia_scale = 1.3

[[scenario.disturbance]]
kind = "paper_moment"
onset = 1.0
moment_mode = "normalized"
time_base = "absolute"

[[scenario.disturbance]]
kind = "paper_force"
onset = 1.0
time_base = "absolute"

[metrics]
window = [5.0, 12.0]
"""


@pytest.fixture(scope="module")
def lost(tmp_path_factory):
    d = tmp_path_factory.mktemp("lost")
    (d / "climb20.toml").write_text(CLIMB)
    r = subprocess.run([sys.executable, "-m", "fxt_offboard.cli", "run", "climb20.toml", "--controller", "afxtdobc",
                        "--on-loss", "terminate", "--json", "out.json", "-q"], cwd=d, capture_output=True, text=True,
                       timeout=600, stdin=subprocess.DEVNULL)
    return d, r


def test_the_run_is_reported_lost_with_exit_6_and_scored_up_to_the_loss(lost):
    d, r = lost
    assert r.returncode == 6, (r.stdout[-2000:], r.stderr[-2000:])
    assert "Traceback" not in r.stderr and "lost control at" in r.stderr
    run = json.loads((d / "out.json").read_text())["controllers"]["afxtdobc"]["run"]
    assert run["completed"] is False and run["outcome"]["kind"] == "lost_control"
    assert run["outcome"]["reason"].startswith("roll") and "beyond 60 deg for 0.3 s" in run["outcome"]["reason"]
    assert 2.0 < run["outcome"]["t_s"] < 4.0 and run["t_end_s"] == pytest.approx(run["outcome"]["t_s"] + 0.004)
    assert "afxtdobc (lost_control)" in r.stdout


def test_the_sitl_terminated_within_the_trigger_time_of_the_tilt_passing_the_limit(lost):
    from pyulog import ULog

    d, _ = lost
    (ulg,) = sorted(d.glob("**/*.ulg"))
    u = ULog(str(ulg))
    status = u.get_dataset("vehicle_status").data
    t_term = status["timestamp"][status["nav_state"] == 13].min() * 1e-6  # NAVIGATION_STATE_TERMINATION
    att = u.get_dataset("vehicle_attitude").data
    q = np.stack([att[f"q[{i}]"] for i in range(4)], axis=1)
    roll = np.degrees(np.arctan2(2 * (q[:, 0] * q[:, 1] + q[:, 2] * q[:, 3]), 1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2)))
    pitch = np.degrees(np.arcsin(np.clip(2 * (q[:, 0] * q[:, 2] - q[:, 3] * q[:, 1]), -1, 1)))
    t_att = att["timestamp"] * 1e-6
    upto = t_att <= t_term
    beyond = ((np.abs(roll) > 60.0) | (np.abs(pitch) > 60.0))[upto]
    below = np.flatnonzero(~beyond)
    t_past = t_att[upto][below[-1] + 1]  # the start of the stretch beyond the limit that ended in termination
    dt_log = float(np.median(np.diff(t_att)))  # (the first logged sample beyond the limit is up to one late)
    assert 0.3 - dt_log - 1e-6 <= t_term - t_past <= 0.3 + 0.008 + 1e-6, (t_past, t_term, dt_log)
    assert any(m.message == "Flight termination commanded" for m in u.logged_messages)
    # the rotors stop, and the vehicle comes down
    pos = u.get_dataset("vehicle_local_position").data
    after = pos["timestamp"] * 1e-6 > t_term + 1.0
    assert after.any() and -pos["z"][after][-1] < 0.5  # (NED: on the ground at the end of the log)


def test_the_in_process_simulator_reports_the_same_loss(lost, tmp_path):
    from fxt_offboard.analysis.study import simulate

    d, _ = lost
    res = simulate(d / "climb20.toml", "afxtdobc")
    sim = res["afxtdobc"]["run"]["outcome"]
    mav = json.loads((d / "out.json").read_text())["controllers"]["afxtdobc"]["run"]["outcome"]
    assert sim["kind"] == mav["kind"] == "lost_control"
    assert math.isclose(sim["t_s"], mav["t_s"], abs_tol=0.05), (sim, mav)
    assert Path(res.mission.source).name == "climb20.toml"
