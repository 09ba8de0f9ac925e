"""The SITL is configured by a vehicle (fxt_offboard/plant/vehicle_config.py), not by a mission:
it ticks at the vehicle's own loop rate whatever the offboard's control rate, a mission names the
vehicle it flies, and a lockstep flight whose two rates differ is refused in one line."""

from __future__ import annotations

import dataclasses
import inspect
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as M

from fxt_offboard.base.clock import FakeClock
from fxt_offboard.cli.common import check_lockstep_rates
from fxt_offboard.cli.main import main
from fxt_offboard.mavlink.transport import MemoryPipe
from fxt_offboard.mission import load_mission
from fxt_offboard.plant.vehicle_config import DEFAULT_LOOP_RATE_HZ, Sensors, VehicleConfig
from fxt_offboard.sim.simulate import flight_arrays
from sitl.autopilot.server import SitlServer, build_vehicle, serve_udp

pytestmark = pytest.mark.timeout(120)


def test_the_sitl_takes_a_vehicle_config_and_no_mission():
    # Given the SITL's entry points, Then each is configured by a VehicleConfig
    for fn in (SitlServer.__init__, build_vehicle, serve_udp):
        first = list(inspect.signature(fn).parameters.values())[1 if fn is SitlServer.__init__ else 0]
        assert first.annotation in ("VehicleConfig", VehicleConfig), fn


def test_a_mission_names_the_vehicle_it_flies():
    # Given the paper mission
    m = load_mission("paper_steps")
    # When its vehicle is asked for
    v = m.vehicle
    # Then it carries the mission's airframe, scenario, sensors, initial state and rates
    assert v.airframe == m.airframe and v.initial == m.initial and v.sensors == m.scenario.sensors
    assert (v.inertia_scale, v.mass_scale, v.motor_lag) == (1.3, 1.0, 0.0)
    assert m.autopilot_rate_hz is None and v.plant_rate_hz == 1000.0 and v.loop_rate_hz == m.control_rate_hz == 250.0
    # and the in-process simulator flies the same plant from it
    plant = v.build_plant()
    fa = flight_arrays(m)
    assert (fa.pp == plant.params).all() and (fa.dist == plant.dist_table).all()
    assert list(fa.x0) == v.initial_state(plant)


def _served(vehicle: VehicleConfig, seconds: float) -> tuple[SitlServer, list[int]]:
    clock = FakeClock()
    srv_end, client_end = MemoryPipe(), MemoryPipe()
    srv_end.other, client_end.other = client_end, srv_end
    srv = SitlServer(vehicle, [("offboard", srv_end)], lockstep=False, clock=clock)
    srv.run(max_sim_time=seconds)
    parser = M.MAVLink(None)
    stamps = [m.time_usec for m in parser.parse_buffer(b"".join(client_end.recv_all())) or []
              if m.get_type() == "ODOMETRY"]
    return srv, stamps


@pytest.mark.parametrize("rate", [250.0, 500.0])
def test_the_sitl_ticks_at_the_vehicles_own_loop_rate(rate):
    # Given the hover mission's vehicle with the autopilot's loop at this rate (the mission's
    # control rate stays 250 Hz)
    m = load_mission("hover")
    vehicle = dataclasses.replace(m.vehicle, loop_rate_hz=rate, sensors=Sensors(delay_s=0.02))
    # When it serves 1 s of simulated time in real time on a fake clock
    srv, stamps = _served(vehicle, 1.0)
    # Then it ticked at its own rate, its estimator delays by whole loop periods
    assert srv.stats.ticks == round(rate) and srv.sim_time == pytest.approx(1.0)
    assert srv.vehicle.estimator.delay == round(0.02 * rate)
    # and the ODOMETRY it streams is stamped on that tick grid (PX4's rate for it, 30 Hz at least)
    assert len(stamps) >= 30 and all(s % round(1e6 / rate) == 0 for s in stamps)


def test_a_lockstep_flight_with_two_rates_is_refused_in_one_line(tmp_path, capsys):
    # Given a mission whose autopilot loop (500 Hz) differs from its control rate (250 Hz)
    src = Path(load_mission("hover").source)
    text = src.read_text().replace('airframe = "', 'autopilot_rate_hz = 500.0\nairframe = "', 1)
    path = tmp_path / "two_rates.toml"
    path.write_text(text)
    assert load_mission(path).autopilot_rate_hz == 500.0
    # When fxt fly and fxt run are asked to fly it in lockstep
    for cmd in ("fly", "run"):
        rc = main([cmd, str(path), "-q"])
        err = capsys.readouterr().err.strip().splitlines()
        # Then each refuses it in one line naming both rates and exits 2, before any flight
        assert rc == 2 and len(err) == 1, err
        assert "250 Hz" in err[0] and "500 Hz" in err[0] and "--realtime" in err[0]


def test_a_mission_without_an_autopilot_rate_ticks_the_sitl_at_its_control_rate(tmp_path):
    # Given a mission at 200 Hz plant and 100 Hz control that names no autopilot rate (the rates of
    # a mission written before the SITL had a loop rate of its own; 250 Hz divides neither)
    src = Path(load_mission("hover").source).read_text()
    text = src.replace("plant_rate_hz = 1000.0", "plant_rate_hz = 200.0").replace(
        "control_rate_hz = 250.0", "control_rate_hz = 100.0")
    assert "plant_rate_hz = 200.0" in text and "control_rate_hz = 100.0" in text
    path = tmp_path / "slow_rates.toml"
    path.write_text(text)
    # When it is loaded
    m = load_mission(path)
    # Then it loads, its vehicle's autopilot loop runs at the control rate (not the SITL's own
    # 250 Hz default), and a lockstep flight of it is accepted
    assert m.autopilot_rate_hz is None and m.vehicle.loop_rate_hz == 100.0 != DEFAULT_LOOP_RATE_HZ
    check_lockstep_rates(m, lockstep=True)
    # and the SITL serving it ticks at 100 Hz
    srv, _ = _served(m.vehicle, 1.0)
    assert srv.stats.ticks == 100


def test_an_autopilot_rate_that_does_not_divide_the_plant_rate_is_named(tmp_path):
    from fxt_offboard.base.config import ConfigError

    src = Path(load_mission("hover").source)
    path = tmp_path / "bad_rate.toml"
    path.write_text(src.read_text().replace('airframe = "', 'autopilot_rate_hz = 300.0\nairframe = "', 1))
    with pytest.raises(ConfigError) as info:
        load_mission(path)
    assert info.value.key == "mission.autopilot_rate_hz"
