"""A flight too large for the machine's memory is refused in one line, exit 2, before its arrays are
allocated (fxt_offboard/base/memory.py, fxt_offboard/sim/simulate.py check_flight_memory)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

import fxt_offboard.sim.simulate as sim
from fxt_offboard.base.config import ConfigError
from fxt_offboard.base.memory import available_bytes
from fxt_offboard.cli.main import main
from fxt_offboard.mission import load_mission

pytestmark = pytest.mark.timeout(120)


def test_the_available_memory_is_linuxs_own_estimate(tmp_path):
    info = tmp_path / "meminfo"
    info.write_text("MemTotal:       32768000 kB\nMemFree:         1000000 kB\nMemAvailable:   20000000 kB\n")
    assert available_bytes(info) == 20000000 * 1024
    assert available_bytes(tmp_path / "absent") is None
    info.write_text("MemTotal: 1 kB\n")
    assert available_bytes(info) is None


def test_a_flight_needs_its_log_twice_and_its_noise():
    m = load_mission("paper_steps")  # 100 s at 250 Hz, no sensor noise
    ticks = round(m.duration * m.control_rate_hz)
    assert sim.flight_bytes(m) == 8 * ticks * 2 * sim.E.LOG_WIDTH
    noisy = dataclasses.replace(m, scenario=dataclasses.replace(
        m.scenario, sensors=dataclasses.replace(m.scenario.sensors, pos_noise_m=0.01)))
    assert sim.flight_bytes(noisy) == 8 * ticks * (2 * sim.E.LOG_WIDTH + 12)


@pytest.mark.parametrize("command", ["simulate", "compare"])
def test_flights_beyond_the_memory_available_are_one_line_before_any_flight(tmp_path, capsys, monkeypatch,
                                                                           command):
    # Given a machine with 1 GiB available and a 2,000 s mission (4 controllers: 1.8 GB of logs)
    monkeypatch.setattr(sim, "available_bytes", lambda: 2**30)
    src = load_mission("hover").source
    path = tmp_path / "long.toml"
    path.write_text(Path(src).read_text().replace("duration = 10.0", "duration = 2000.0", 1))
    assert load_mission(path).duration == 2000.0
    # When it is flown in process, Then one line names the duration, the need and the memory
    rc = main([command, str(path), "-q", *(["--out", str(tmp_path / "r")] if command == "compare" else [])])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert "mission.duration" in err[0] and "4 flights" in err[0] and "1.0 GiB" in err[0], err
    # and a single flight of it still fits (0.45 GB)
    sim.check_flight_memory(load_mission(path))
    with pytest.raises(ConfigError):
        sim.check_flight_memory(load_mission(path), flights=3)
