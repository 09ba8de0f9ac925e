"""Campaigns on Dask (fxt_offboard.campaign): a small campaign on a two-worker LocalCluster, the same
table whatever the workers, a separately started scheduler and workers, a killed client resumed, a
killed worker survived, and malformed campaign files refused with one line."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from fxt_offboard.campaign.runner import RUNS, run_campaign
from fxt_offboard.campaign.spec import expand, load_campaign
from fxt_offboard.mavlink.transport import free_udp_ports

pytestmark = pytest.mark.slow

SMALL = """
[campaign]
name = "small"
mission = "step_z"
controllers = ["afxtdobc", "bc"]
profiles = ["recommended"]
seed = 5
samples = 3
batch_size = 4
noise_seed = "per_run"

[[campaign.grid]]
key = "mission.scenario.motor_lag"
values = [0.0, 0.015]

[[campaign.sample]]
key = "mission.scenario.mass_scale"
dist = "uniform"
low = 0.9
high = 1.1

[[campaign.sample]]
key = "mission.scenario.inertia_scale"
dist = "normal"
mean = 1.0
std = 0.1
size = 3

[[campaign.sample]]
key = "mission.scenario.sensors.pos_noise_m"
dist = "loguniform"
low = 0.0005
high = 0.005
"""


#: the 100 s paper mission, one run a batch: a campaign that takes long enough to act on mid-way
PAPER_ONE_A_BATCH = SMALL.replace("batch_size = 4", "batch_size = 1").replace('"step_z"', '"paper_steps"')


def _campaign_process(src: Path, out: Path, workers: int, stdout=subprocess.DEVNULL) -> subprocess.Popen:
    """``fxt campaign SRC --out OUT`` in a process group of its own (its workers with it, as in a
    terminal), stderr a text pipe."""
    return subprocess.Popen([sys.executable, "-m", "fxt_offboard.cli", "campaign", str(src), "--out", str(out),
                             "--workers", str(workers)], stdout=stdout, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _write(tmp_path: Path, text: str = SMALL, name: str = "small.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _rows(out: Path) -> list[dict]:
    return pq.read_table(out / RUNS).to_pylist()


def _lines_until(p: subprocess.Popen, found) -> list[str]:
    """The stderr lines of ``p`` up to the first that ``found`` accepts (a blocking read: the test's
    timeout is the hang guard)."""
    lines: list[str] = []
    while not lines or not found(lines[-1]):
        line = p.stderr.readline()
        assert line, f"it ended first: {''.join(lines)[-2000:]}"
        lines.append(line)
    return lines


def _fxt(*args, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "fxt_offboard.cli", *args], capture_output=True, text=True,
                          timeout=240, **kw)


def test_a_small_campaign_on_two_workers_gives_the_same_table_as_on_one(tmp_path):
    camp = load_campaign(_write(tmp_path))
    assert len(expand(camp)) == 12
    two = run_campaign(camp, tmp_path / "two", workers=2)
    one = run_campaign(camp, tmp_path / "one", workers=1)
    assert two.runs == one.runs == 12
    a, b = _rows(tmp_path / "two"), _rows(tmp_path / "one")
    assert a == b and [r["run"] for r in a] == list(range(12))
    # every controller flew every scenario, with the scenario's own draws and noise seed
    by = {}
    for r in a:
        by.setdefault(r["scenario"], set()).add((r["controller"], r["mission.scenario.mass_scale"],
                                                 r["mission.scenario.sensors.seed"]))
    assert all(len(v) == 2 and len({m for _, m, _ in v}) == 1 for v in by.values())
    assert all(r["outcome"] == "flown" for r in a) and all(0.0 <= r["rmse_window_z"] < 1.0 for r in a)
    # and it reads back with pandas and polars
    import pandas
    import polars

    assert len(pandas.read_parquet(tmp_path / "two" / RUNS)) == 12
    assert polars.read_parquet(tmp_path / "two" / RUNS).height == 12


def test_the_cli_writes_the_folder_and_a_rerun_reproduces_it(tmp_path):
    src = _write(tmp_path)
    env = {k: v for k, v in os.environ.items() if not k.startswith("DASK_")}
    r = _fxt("campaign", str(src), "--out", str(tmp_path / "c"), "--workers", "2", "-q", env=env)
    assert r.returncode == 0, r.stderr
    # Dask's own INFO lines stay out of a quiet campaign's output (they are -v's)
    assert "INFO" not in r.stderr and "distributed" not in r.stderr, r.stderr
    names = {p.name for p in (tmp_path / "c").iterdir()}
    assert {RUNS, "summary.md", "summary.json", "manifest.json", "rmse_window_box.png"} <= names
    summary = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert [g["controller"] for g in summary["groups"]] == ["afxtdobc", "bc"]
    assert all(g["runs"] == 6 and g["failure_rate"] == 0.0 for g in summary["groups"])
    assert "12 runs" in r.stdout and re.search(r"(?m)^afxtdobc +recommended +6 +0 +0 +0 ", r.stdout), r.stdout
    assert max(len(ln) for ln in r.stdout.splitlines()) <= 100
    # one page a browser opens from disk: the summary table, every figure embedded, the command
    page = (tmp_path / "c" / "index.html").read_text()
    pngs = sorted(p.name for p in (tmp_path / "c").glob("*.png"))
    assert page.count('src="data:image/png;base64,') == len(pngs) >= 2
    assert all(f'alt="{n}"' in page for n in pngs) and "<td>afxtdobc</td><td>recommended</td><td>6</td>" in page
    assert "fxt campaign" in (tmp_path / "c" / "command.txt").read_text() and "http" not in page.replace(
        "http-equiv", "")
    # a second time into the same folder: refused without --resume, kept with it
    again = _fxt("campaign", str(src), "--out", str(tmp_path / "c"), "-q")
    assert again.returncode == 2 and again.stderr.count("\n") == 1 and "--resume" in again.stderr
    res = _fxt("campaign", str(src), "--out", str(tmp_path / "c"), "--resume", "-q")
    assert res.returncode == 0 and "nothing to fly: all 12 runs were in the folder (3 batches kept)" in res.stdout
    assert "runs/min" not in res.stdout


def test_a_killed_client_resumes_and_the_table_is_the_same(tmp_path):
    # the 100 s paper mission, one run a batch: the client is killed after its first batch, long
    # before the twelfth (a step_z run takes a few ms once compiled: all twelve could land between polls)
    src = _write(tmp_path, PAPER_ONE_A_BATCH)
    ref = tmp_path / "ref"
    run_campaign(load_campaign(src), ref, workers=2)
    out = tmp_path / "killed"
    p = subprocess.Popen([sys.executable, "-m", "fxt_offboard.cli", "campaign", str(src), "--out", str(out),
                          "--workers", "1", "-q"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list((out / "batches").glob("*.parquet"))) < 1:
        time.sleep(0.01)
    os.killpg(p.pid, signal.SIGKILL)  # the client and its cluster, mid-campaign
    p.wait()
    kept = len(list((out / "batches").glob("*.parquet")))
    assert 1 <= kept < 12 and not (out / RUNS).exists()
    res = run_campaign(load_campaign(src), out, workers=2, resume=True)
    assert res.batches_reused == kept and res.batches_flown == 12 - kept
    assert _rows(out) == _rows(ref)


def test_ctrl_c_mid_campaign_is_one_line_naming_resume_and_the_resume_completes_it(tmp_path):
    # Given the client and its workers in one process group, as in a terminal, flying the 100 s
    # paper mission one run a batch
    src = _write(tmp_path, PAPER_ONE_A_BATCH)
    out = tmp_path / "interrupted"
    p = _campaign_process(src, out, 2, stdout=subprocess.PIPE)
    # (its first progress line comes once the first batch is written)
    seen = _lines_until(p, lambda ln: "runs/s" in ln)
    # When Ctrl-C reaches the whole group after its first batch
    os.killpg(p.pid, signal.SIGINT)
    _, rest = p.communicate(timeout=120)
    stderr = "".join(seen) + rest
    # Then it exits 130 with one line naming --resume: no traceback, no worker's own lines
    ours = [ln for ln in stderr.splitlines() if not ln.startswith("Dask dashboard") and "runs/s" not in ln]
    assert p.returncode == 130 and "Traceback" not in stderr, stderr
    assert len(ours) == 1 and "interrupted" in ours[0] and "--resume" in ours[0], stderr
    # and the resume it names flies what is missing, keeping what was finished
    kept = len(list((out / "batches").glob("*.parquet")))
    assert kept >= 1 and not (out / RUNS).exists()
    r = _fxt("campaign", str(src), "--out", str(out), "--resume", "-q")
    assert r.returncode == 0 and f"{kept} kept" in r.stdout and len(_rows(out)) == 12, r.stderr


# (the killed worker's semaphores: Python's resource tracker says it relaunches, which is the point)
@pytest.mark.filterwarnings("ignore:resource_tracker. process died unexpectedly:UserWarning")
def test_a_worker_killed_mid_campaign_does_not_lose_the_campaign(tmp_path):
    camp = load_campaign(_write(tmp_path, SMALL.replace("batch_size = 4", "batch_size = 1").replace(
        "samples = 3", "samples = 6")))
    ref = tmp_path / "ref"
    run_campaign(camp, ref, workers=2)
    killed: list[int] = []
    res = run_campaign(camp, tmp_path / "w", workers=2, progress=_killer(killed))
    assert killed and res.runs == 24
    assert _rows(tmp_path / "w") == _rows(ref)


def _killer(killed: list):
    """A progress callback that kills one worker process of the running cluster after the second
    batch (found as a child of this process running a Dask worker)."""

    def cb(done, total, secs):
        if done >= 2 and not killed:
            for pid in _children(os.getpid()):
                try:
                    cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
                except OSError:
                    continue
                if b"multiprocessing" in cmd or b"spawn" in cmd:
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
                    return

    return cb


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text().split()
            except OSError:
                continue
            if int(stat[3]) == pid:
                out.append(int(d.name))
    return out


def _wait_listening(port: int, timeout_s: float = 60.0) -> None:
    """Until something accepts TCP connections on 127.0.0.1:port (the scheduler is up)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1.0).close()
            return
        except OSError:
            assert time.monotonic() < deadline, f"nothing listens on port {port}"
            time.sleep(0.05)


def test_a_separately_started_scheduler_and_two_workers_give_the_same_table(tmp_path):
    src = _write(tmp_path)
    run_campaign(load_campaign(src), tmp_path / "local", workers=2)
    (port,) = free_udp_ports(1)  # a free port number (TCP and UDP spaces coincide on loopback here)
    addr = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--dashboard-address", ":0", "--no-show"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)]
    try:
        _wait_listening(port)
        for _ in range(2):
            procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", addr, "--nthreads",
                                           "1", "--nworkers", "1", "--no-dashboard"],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env))
        r = _fxt("campaign", str(src), "--out", str(tmp_path / "remote"), "--scheduler", addr, "-q")
        assert r.returncode == 0, r.stderr
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
    assert pq.read_table(tmp_path / "remote" / RUNS).equals(pq.read_table(tmp_path / "local" / RUNS))


def test_a_batch_file_that_is_not_its_batch_is_flown_again_on_resume(tmp_path, caplog):
    # Given a finished campaign whose batch 2 was overwritten by a copy of batch 0
    src = _write(tmp_path)
    out = tmp_path / "c"
    run_campaign(load_campaign(src), out, workers=1)
    ref = _rows(out)
    batch = sorted((out / "batches").glob("*.parquet"))
    batch[2].write_bytes(batch[0].read_bytes())
    # When it is resumed, Then the copy is named and flown again, and the table is the campaign's
    res = run_campaign(load_campaign(src), out, workers=1, resume=True)
    assert res.batches_flown == 1 and res.batches_reused == 2
    assert any("not its batch's" in r.getMessage() for r in caplog.records)
    assert _rows(out) == ref and sorted(r["run"] for r in _rows(out)) == list(range(12))


def test_a_batch_file_of_another_schema_is_one_line_on_resume(tmp_path):
    import pyarrow as pa

    # Given a finished campaign whose batch 1 was rewritten with a metric column as text
    src = _write(tmp_path)
    out = tmp_path / "c"
    run_campaign(load_campaign(src), out, workers=1)
    path = sorted((out / "batches").glob("*.parquet"))[1]
    table = pq.read_table(path)
    col = next(n for n in table.column_names if n.startswith("rmse"))
    table = table.set_column(table.column_names.index(col), col, pa.array([str(v) for v in table[col].to_pylist()]))
    pq.write_table(table, path)
    (out / RUNS).unlink()
    # When it is resumed, Then one line names the batch folder, exit 2, no traceback
    r = _fxt("campaign", str(src), "--out", str(out), "--resume", "-q")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-2000:]
    (line,) = r.stderr.strip().splitlines()
    assert "batches" in line and "one schema" in line, line


def test_a_second_campaign_on_a_folder_being_flown_is_one_line(tmp_path):
    # Given a campaign being flown into a folder (the 100 s paper mission, one run a batch)
    src = _write(tmp_path, PAPER_ONE_A_BATCH)
    out = tmp_path / "c"
    p = _campaign_process(src, out, 1)
    try:
        # (the dashboard's line comes once the folder is locked and its manifest written)
        _lines_until(p, lambda ln: ln.startswith("Dask dashboard"))
        # (and held there, lock and all, however long the second one takes to start on a busy machine)
        os.kill(p.pid, signal.SIGSTOP)
        # When a second one is started on the same folder with --resume
        r = _fxt("campaign", str(src), "--out", str(out), "--resume", "-q")
        # Then it is refused in one line naming the process flying it, exit 2
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-2000:]
        (line,) = r.stderr.strip().splitlines()
        assert f"pid {p.pid}" in line, line
    finally:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()
    # and once that process is gone, the folder resumes
    r = _fxt("campaign", str(src), "--out", str(out), "--resume", "-q")
    assert r.returncode == 0 and len(_rows(out)) == 12, r.stderr[-2000:]
