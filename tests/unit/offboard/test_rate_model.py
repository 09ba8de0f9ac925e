"""The offboard's model of the autopilot's rate loop (docs/design.md §16, "Link-delay compensation"):
the same law as the SITL's PX4-style loop, with the gains read from the autopilot's parameters, and
the predictor that flies it over the link's dead time."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from fxt_offboard.base.airframe import load_airframe
from fxt_offboard.base.clock import FakeClock
from fxt_offboard.control.allocation import Allocator
from fxt_offboard.control.controllers import VehicleState, make_controller
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mavlink.transport import MemoryPipe
from fxt_offboard.mission import load_mission
from fxt_offboard.offboard.client import OffboardClient
from fxt_offboard.offboard.flight import FlyOptions, OffboardFlight
from fxt_offboard.offboard.predictor import DelayPredictor
from fxt_offboard.offboard.rate_model import PX4_RATE_DEFAULTS, RATE_PARAMS, RateLoopGains, RateLoopModel
from fxt_offboard.plant.dynamics import QuadrotorPlant
from sitl.autopilot.attitude_control import AttitudeController, AttitudeGains
from sitl.autopilot.parameters import ParamStore, rate_controller_for, rate_gains_from
from sitl.autopilot.position_control import PositionController, PositionGains
from sitl.autopilot.server import SitlServer
from sitl.autopilot.vehicle import RatesCommand, Vehicle


@pytest.fixture(params=["paper_quad", "px4_quad"])
def airframe(request):
    return load_airframe(request.param)


def _autopilot_params(af) -> dict[str, float]:
    ps = ParamStore()
    ps.adopt_airframe(af)
    return {n: ps[n] for n in RATE_PARAMS}


def test_gains_from_the_autopilots_parameters_are_the_autopilots_gains(airframe):
    ps = ParamStore()
    ps.adopt_airframe(airframe)
    g = RateLoopGains.from_params(_autopilot_params(airframe))
    ref = rate_gains_from(ps)
    assert (g.p, g.i, g.d, g.ff, g.int_lim, g.d_cutoff) == (ref.p, ref.i, ref.d, ref.ff, ref.int_lim, ref.d_cutoff)


def test_parameters_the_autopilot_did_not_answer_are_px4s_defaults():
    g = RateLoopGains.from_params({"MC_ROLLRATE_P": 0.3, "MC_ROLLRATE_K": 2.0, "MC_YAWRATE_I": math.nan})
    assert g.p == pytest.approx((0.6, PX4_RATE_DEFAULTS["MC_PITCHRATE_P"], PX4_RATE_DEFAULTS["MC_YAWRATE_P"]))
    assert g.i[2] == PX4_RATE_DEFAULTS["MC_YAWRATE_I"] and g.d_cutoff == 30.0


def test_the_model_commands_the_rotor_speeds_the_autopilots_loop_does(airframe):
    model = RateLoopModel(RateLoopGains.from_params(_autopilot_params(airframe)), airframe)
    loop = rate_controller_for(airframe)
    alloc = Allocator(airframe.arm_length, airframe.thrust_coeff, airframe.drag_coeff, airframe.omega_min,
                      airframe.omega_max)
    h = 0.001
    saturated = False
    hover = airframe.mass * airframe.gravity
    for k in range(400):  # rate steps, a wobbling measurement, a thrust that saturates the rotors at times
        sp = (0.8 * math.sin(0.02 * k), -0.5 if k > 200 else 0.3, 1.5 * math.cos(0.01 * k))
        omega = (0.3 * math.sin(0.05 * k), 0.2 * math.cos(0.03 * k), 0.1 * math.sin(0.07 * k))
        thrust = hover * (1.0 + 0.8 * math.sin(0.015 * k))
        tq = loop.step(sp, omega, h, saturated=saturated)
        rotor_ref, _, _, saturated = alloc.allocate(thrust, *tq)
        assert model.step(sp, thrust, omega, h) == pytest.approx(rotor_ref, rel=1e-12, abs=1e-9)


def test_the_predictor_flies_the_rate_setpoints_in_flight_as_the_vehicle_does(airframe):
    """On the nominal plant the prediction over the dead time is the vehicle's own trajectory."""
    plant = QuadrotorPlant(airframe)
    h, dt = 0.001, 0.004
    x0 = plant.initial_state((0.0, 0.0, 5.0), (0.4, -0.2, 0.1), (0.05, -0.03, 0.3), (0.2, -0.1, 0.05))
    att = AttitudeGains()
    veh = Vehicle(plant, x0, rate_controller_for(airframe),
                  PositionController(PositionGains(), att, airframe.mass, airframe.gravity, airframe.thrust_max),
                  AttitudeController(att), h)
    veh.release()
    model = RateLoopModel(RateLoopGains.from_params(_autopilot_params(airframe)), airframe)
    pred = DelayPredictor(airframe, h, rate_loop=model)
    state0 = VehicleState(veh.pos, veh.vel, veh.euler, veh.omega)
    hover = airframe.mass * airframe.gravity
    for k in range(12):  # 48 ms of commands, as in flight over a 20 ms link
        cmd = ((0.6, -0.4 * k / 12, 0.9), hover * (1.1 - 0.02 * k))
        pred.record(k * dt, cmd)
        veh.step(k * dt, RatesCommand(*cmd), dt)
    got = pred.predict(state0, 0.0, 12 * dt)
    assert got.pos == pytest.approx(veh.pos, abs=1e-9)
    assert got.vel == pytest.approx(veh.vel, abs=1e-8)
    assert got.euler == pytest.approx(veh.euler, abs=1e-8)
    assert got.omega == pytest.approx(veh.omega, abs=1e-7)
    # and it is not the state it started from: 48 ms of those rates roll the vehicle visibly
    assert abs(got.euler[0] - state0.euler[0]) > 0.01


class _AnsweringSitl(MemoryPipe):
    """The offboard's end of an in-memory link to a SITL that answers whatever it is sent (no ticks)."""

    def __init__(self, mission):
        super().__init__()
        sitl_end = MemoryPipe()
        sitl_end.other, self.other = self, sitl_end
        self.srv = SitlServer(mission.vehicle, [("offboard", sitl_end)], lockstep=False, clock=FakeClock())
        self.srv.start()

    def recv_all(self, limit: int = 10000) -> list[bytes]:
        self.srv.poll()
        return super().recv_all(limit)


def test_in_real_time_the_rates_output_models_the_autopilots_own_rate_loop():
    mission = load_mission(Path(__file__).resolve().parents[3] / "missions" / "step_z.toml")
    link = _AnsweringSitl(mission)
    client = OffboardClient(link, clock=FakeClock())
    ctrl = make_controller("afxtdobc", mission.airframe, load_profile("recommended"))
    flight = OffboardFlight(mission, ctrl, client, FlyOptions(output="rates", lockstep=False))
    flight.connect()
    model = flight.predictor.rate_loop
    assert model is not None and flight.predictor.step_s == mission.plant_dt
    # the paper airframe's tuned loop as the SITL's parameters give it, not PX4's defaults
    want = RateLoopGains.from_params({n: link.srv.ap.params[n] for n in RATE_PARAMS})
    for term in ("p", "i", "d", "ff", "int_lim"):  # float32 on the wire
        assert getattr(model.gains, term) == pytest.approx(getattr(want, term), rel=1e-6), term
    assert model.gains.p[0] == pytest.approx(link.srv.ap.params["MC_ROLLRATE_P"]) != PX4_RATE_DEFAULTS["MC_ROLLRATE_P"]
    # lockstep or motors: no rate model (lockstep has no dead time; motors predict rotor speeds)
    for opts in ({"output": "rates"}, {"output": "motors", "lockstep": False}):
        client = OffboardClient(_AnsweringSitl(mission), clock=FakeClock())
        f = OffboardFlight(mission, ctrl, client, FlyOptions(**opts))
        f.connect()
        assert f.predictor is None or f.predictor.rate_loop is None
