"""What the commands print and keep, as a user runs them: the table fits 100 columns (``--wide`` the
full row), ``fxt run`` keeps its tlog where it says, ``fxt replay`` names every file it wrote and the
internals' columns, the SITL prints one line per event and ``fxt fly`` its metrics, Ctrl-C keeps
what was done (simulate: the finished controllers; run: the flight, scored as incomplete)."""

from __future__ import annotations

import csv
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fxt_offboard.analysis.report import metrics_table
from fxt_offboard.mavlink.transport import free_udp_ports

REPO = Path(__file__).resolve().parents[2]
FXT = [sys.executable, "-m", "fxt_offboard.cli"]
HOVER = (REPO / "missions" / "hover.toml").read_text()
HANG_S = 120.0

pytestmark = pytest.mark.slow


def _fxt(*args: str, cwd: Path = REPO, timeout: float = 300.0) -> subprocess.CompletedProcess:
    return subprocess.run([*FXT, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


def _ok(r: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    assert r.returncode == 0, (r.returncode, r.stdout[-2000:], r.stderr[-2000:])
    assert "Traceback" not in r.stderr
    return r


def _hover(tmp: Path, duration: float) -> Path:
    p = tmp / f"hover{duration:g}.toml"
    p.write_text(HOVER.replace("duration = 10.0", f"duration = {duration}")
                 .replace("window = [0.0, 10.0]", f"window = [0.0, {duration}]"))
    return p


def _fxt_time_s(tlog: Path) -> float:
    from fxt_offboard.mavlink.tlog import read_tlog

    if not tlog.exists() or tlog.stat().st_size == 0:
        return 0.0
    a = read_tlog(tlog).arrays("DEBUG_FLOAT_ARRAY", sysid=1, compid=191)
    t = a["time_usec"][a["name"] == b"FXT"]
    return float(t.max()) * 1e-6 if len(t) else 0.0


# ------------------------------------------------------------------------------------ tables
def test_simulate_paper_steps_fits_100_columns_and_explains_its_marks():
    # When the quick start's command runs (the paper's mission, all four controllers)
    r = _ok(_fxt("simulate", "missions/paper_steps.toml", "-q"))
    lines = r.stdout.splitlines()
    # Then every line of its output fits 100 columns
    assert max(len(ln) for ln in lines) <= 100, max(lines, key=len)
    # and every controller has a row in each section, and the marks that need it are explained
    for name in ("afxtdobc", "esobc", "ftbc", "bc"):
        assert sum(ln.startswith(name + " ") for ln in lines) == 3, name
    notes = [ln for ln in lines if ln.startswith("note:")]
    assert any(n.startswith("note: *") and "afxtdobc" in n and "docs/results.md" in n for n in notes), notes
    assert any(n.startswith("note: never") and "2 Hz force" in n for n in notes), notes


def test_simulate_wide_prints_the_full_row(tmp_path):
    # When step_z is simulated by its bundled name from a folder of the user's, with --wide (and --json,
    # to compare with)
    r = _ok(_fxt("simulate", "step_z", "--controller", "afxtdobc,bc", "--wide", "--json", "m.json", "-q",
                 cwd=tmp_path))
    # Then the table is the one full row per controller of metrics_table, from the same numbers
    doc = json.loads((tmp_path / "m.json").read_text())
    wide = metrics_table(doc["controllers"], step_stat="mean")
    assert wide in r.stdout
    assert max(len(ln) for ln in wide.splitlines()) > 100


# ------------------------------------------------------------------------------------ fxt run, replay
@pytest.fixture(scope="module")
def run2(tmp_path_factory):
    """``fxt run`` of a 2 s hover with --json and no --tlog: the tlog goes next to the JSON."""
    d = tmp_path_factory.mktemp("run2")
    mission = _hover(d, 2.0)
    r = _fxt("run", str(mission), "--json", str(d / "flight.json"), "-q")
    return r, d


def test_run_keeps_its_tlog_next_to_the_json_and_says_where(run2):
    r, d = run2
    _ok(r)
    printed = [ln.split("tlog: ", 1)[1] for ln in r.stdout.splitlines() if ln.startswith("tlog: ")]
    assert printed == [str(d / "flight.tlog")] and Path(printed[0]).stat().st_size > 10_000
    doc = json.loads((d / "flight.json").read_text())
    assert doc["controllers"]["afxtdobc"]["run"]["completed"] is True


def test_run_without_json_keeps_its_tlog_in_runs(tmp_path):
    # When `fxt run` flies with neither --tlog nor --json, from a folder of the user's
    r = _ok(_fxt("run", str(_hover(tmp_path, 1.0)), "--controller", "bc", "-q", cwd=tmp_path))
    # Then it prints a path under runs/ that exists after it exited
    (line,) = [ln for ln in r.stdout.splitlines() if ln.startswith("tlog: ")]
    path = tmp_path / line.split("tlog: ", 1)[1]
    assert path.parent == tmp_path / "runs" and path.name.startswith("hover-bc-") and path.stat().st_size > 0


def test_replay_names_every_file_it_wrote(run2, tmp_path):
    # Given the tlog of our flight
    _, d = run2
    tlog = d / "flight.tlog"
    # When replay writes plots, CSV and JSON
    r = _ok(_fxt("replay", str(tlog), "--plot", str(tmp_path / "p"), "--csv", str(tmp_path / "c"),
                 "--json", str(tmp_path / "m.json")))
    # Then the plot line lists exactly the files in the folder, frames in the names of the frame-dependent ones
    # (a line over 100 columns continues on lines indented four more)
    (line,) = [ln for ln in r.stdout.replace("\n    ", " ").splitlines() if "plots written to" in ln]
    n, names = re.match(r"(\d+) plots written to .*?: (.*)$", line).groups()
    listed = names.split(", ")
    assert int(n) == len(listed) and sorted(listed) == sorted(p.name for p in (tmp_path / "p").iterdir())
    assert {"position_ned.png", "attitude_ned.png", "positions_enu.png", "attitude_enu.png"} <= set(listed)
    # and the internals have named, unit-suffixed columns
    with (tmp_path / "c" / "DEBUG_FLOAT_ARRAY_FXT.csv").open(newline="") as fh:
        head = next(csv.reader(fh))
    assert head[:6] == ["timestamp", "sysid", "compid", "time_usec", "ref_pos_enu_x_m", "ref_pos_enu_y_m"]
    assert {"rate_sp_flu_p_rad_s", "d_hat_trans_enu_x_m_s2", "rotor_cmd_4_rad_s", "valid"} <= set(head)
    with (tmp_path / "c" / "DEBUG_FLOAT_ARRAY_GT.csv").open(newline="") as fh:
        assert "moment_ext_flu_z_n_m" in next(csv.reader(fh))
    assert json.loads((tmp_path / "m.json").read_text())["controllers"]["afxtdobc"]["rmse"]["z"] < 0.01


def test_an_interrupted_run_is_scored_as_incomplete(tmp_path):
    # Given `fxt run` flying a 60 s hover (its own session: a Ctrl-C at its terminal reaches it and fxt fly)
    mission = _hover(tmp_path, 60.0)
    out = tmp_path / "run.json"
    p = subprocess.Popen([*FXT, "run", str(mission), "--json", str(out), "-q"], cwd=REPO, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        end = time.monotonic() + HANG_S
        while _fxt_time_s(tmp_path / "run.tlog") < 2.0:
            assert p.poll() is None and time.monotonic() < end, "the flight did not get going"
            time.sleep(0.05)
        # When Ctrl-C comes
        os.killpg(p.pid, signal.SIGINT)
        stdout, stderr = p.communicate(timeout=HANG_S)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    # Then it exits 130, prints the flight's metrics marked incomplete, and the JSON says so too
    assert p.returncode == 130, (stdout[-1000:], stderr[-1000:])
    assert "Traceback" not in stderr
    assert "afxtdobc (incomplete)" in stdout and "note: incomplete: afxtdobc flew" in stdout
    doc = json.loads(out.read_text())
    run = doc["controllers"]["afxtdobc"]["run"]
    assert run["completed"] is False and run["reason"] == "interrupted" and run["t_end_s"] < 60.0
    assert doc["extra"]["interrupted"] == "afxtdobc"
    assert (tmp_path / "run.tlog").stat().st_size > 0


def test_simulate_interrupted_keeps_the_controllers_that_finished():
    # Given `fxt simulate` of the paper's mission with two controllers (progress lines on stderr)
    p = subprocess.Popen([*FXT, "simulate", "paper_steps", "--controller", "bc,afxtdobc"], cwd=REPO,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    try:
        seen = ""
        end = time.monotonic() + HANG_S
        while "afxtdobc on paper_steps" not in seen:  # bc is done, afxtdobc is flying
            line = p.stderr.readline()
            assert line and time.monotonic() < end, seen
            seen += line
        # When Ctrl-C comes
        p.send_signal(signal.SIGINT)
        stdout, stderr = p.communicate(timeout=HANG_S)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    # Then it exits 130 after printing bc's metrics, and says afxtdobc was interrupted
    assert p.returncode == 130, (stdout[-1000:], stderr[-1000:])
    assert "Traceback" not in stderr
    assert sum(ln.startswith("bc ") for ln in stdout.splitlines()) == 3
    assert "afxtdobc " not in stdout
    assert "interrupted while flying afxtdobc; finished: bc" in stderr


# ------------------------------------------------------------------------------------ sitl + fly
def test_the_sitl_says_what_happens_and_fly_prints_its_metrics(tmp_path):
    # Given `fxt sitl` (lockstep) and `fxt fly` in two processes, as in two terminals
    mission = _hover(tmp_path, 2.0)
    p_sitl, p_off = free_udp_ports(2)
    sitl = subprocess.Popen([*FXT, "sitl", str(mission), "--port", str(p_sitl), "--remote-port", str(p_off),
                             "--no-gcs", "--log-dir", str(tmp_path / "logs")], cwd=REPO, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    try:
        fly = _fxt("fly", str(mission), "--connect", f"udpin:127.0.0.1:{p_off}", "--tlog", str(tmp_path / "f.tlog"),
                   "-q", timeout=HANG_S)
        # When the flight is over (and the SITL has said so: it then waits for the lockstep timeout)
        end = time.monotonic() + HANG_S
        lines: list[str] = []
        while not any("flight over" in ln for ln in lines):
            line = sitl.stdout.readline()
            assert line and time.monotonic() < end, lines
            lines.append(line.rstrip())
        sitl.send_signal(signal.SIGINT)
        rest, err = sitl.communicate(timeout=HANG_S)
    finally:
        if sitl.poll() is None:
            sitl.kill()
            sitl.wait()
    lines += rest.splitlines()
    text = "\n".join(lines)
    # Then the SITL printed one line per event, in order, and how to stop it
    events = ["offboard client connected", "mode OFFBOARD", "armed", "mode AUTO.LAND", "disarmed", "flight over"]
    pos = [next(i for i, ln in enumerate(lines) if e in ln) for e in events]
    assert pos == sorted(pos), text
    assert "Ctrl-C to stop" in next(ln for ln in lines if "flight over" in ln)
    assert sitl.returncode == 130 and "Traceback" not in err  # (stopped by Ctrl-C: 130, as every command)
    # and it named the flight log it wrote (PX4's layout under --log-dir) when it stopped
    (ulg,) = (tmp_path / "logs").rglob("*.ulg")
    assert str(ulg) in text and ulg.stat().st_size > 1000
    # and fxt fly printed the flight's metrics and where its tlog is
    _ok(fly)
    assert "RMSE t>=0s" in fly.stdout and f"tlog: {tmp_path / 'f.tlog'}" in fly.stdout
