"""The four cascaded controllers (fxt_offboard.control.controllers, docs/design.md §3–§11): closed-loop hover and
step on the SITL plant, the NaN/inf policy, and rotor-limit properties for arbitrary finite inputs."""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fxt_offboard.base.airframe import load_airframe
from fxt_offboard.base.rotations import euler_zyx_from_quat
from fxt_offboard.control.controllers import CONTROLLERS, Command, Reference, VehicleState, make_controller
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mission import load_mission
from fxt_offboard.plant.disturbances import Composite, paper_force, paper_moment
from fxt_offboard.plant.dynamics import QuadrotorPlant
from fxt_offboard.sim.simulate import simulate

AF = load_airframe("paper_quad")
PROFILES = {name: load_profile(name) for name in ("paper", "recommended")}
CASES = [(c, p) for c in CONTROLLERS for p in PROFILES]
DT = 0.004
LO, HI = AF.omega_min, AF.omega_max


def _finite_within_limits(rotor) -> bool:
    return len(rotor) == 4 and all(math.isfinite(w) and LO <= w <= HI for w in rotor)


# ------------------------------------------------------------------------------------------ closed loop
@pytest.fixture(scope="module")
def hover_mission():
    return load_mission("hover")


@pytest.fixture(scope="module")
def step_mission():
    return load_mission("step_z")


@pytest.mark.parametrize("ctrl, profile", CASES)
def test_holds_hover(ctrl, profile, hover_mission):
    # Given a perfect hover start at (0, 0, 1) with J = 1.3 J0 and no disturbance (missions/hover.toml)
    # When the controller flies it for 10 s
    log = simulate(hover_mission, ctrl, PROFILES[profile])
    # Then the position error at the end is < 1 cm, it never drifts, and every tick was valid
    err = np.linalg.norm(log.pos - log.pos_ref, axis=1)
    assert len(log) == 2500
    assert err[-1] < 0.01
    assert err.max() < 0.01
    assert np.abs(log.euler[:, :2]).max() < 0.01
    assert log.meta.extra["invalid_ticks"] == 0
    assert np.all((log.rotor_cmd >= LO) & (log.rotor_cmd <= HI))


@pytest.mark.parametrize("ctrl, profile", CASES)
def test_tracks_altitude_step(ctrl, profile, step_mission):
    # Given a 1 m altitude step at t = 1 s from hover (missions/step_z.toml)
    # When the controller flies it for 10 s
    log = simulate(step_mission, ctrl, PROFILES[profile])
    z = log.pos[:, 2]
    # Then z ends within 2 cm of 2 m, overshoots by less than 5 % of the step, never sags below the start,
    # and the lateral channels stay quiet
    assert abs(z[-1] - 2.0) < 0.02
    assert z.max() < 2.0 + 0.05
    assert z.min() > 1.0 - 0.01
    assert np.abs(log.pos[:, :2]).max() < 0.01
    # And it actually got there within a few seconds (2 cm band from t = 6 s on)
    assert np.all(np.abs(z[log.t >= 6.0] - 2.0) < 0.02)
    assert log.meta.extra["invalid_ticks"] == 0


# ------------------------------------------------------------------------------------------ NaN / inf policy
def _state_of(x) -> VehicleState:
    return VehicleState(tuple(x[0:3]), tuple(x[3:6]), euler_zyx_from_quat(x[6:10]), tuple(x[10:13]))


def _warm(ctrl_name: str, profile: str, ticks: int = 250):
    """A controller that has flown 1 s of a disturbed step (non-trivial filter/observer states)."""
    ctrl = make_controller(ctrl_name, AF, PROFILES[profile])
    dist = Composite([paper_force(t_on=0.0), paper_moment(AF.inertia, t_on=0.0)])
    plant = QuadrotorPlant(AF, inertia_scale=1.3, disturbance=dist)
    x = plant.initial_state((0.0, 0.0, 1.0))
    ref = Reference((0.5, -0.3, 1.4), yaw=0.3)
    cmd = None
    for k in range(ticks):
        cmd = ctrl.step(k * DT, _state_of(x), ref, DT)
        assert cmd.valid
        x = plant.advance(k * DT, x, cmd.rotor, 1e-3, 4)
    return ctrl, plant, x, ref, cmd, ticks * DT


@pytest.fixture(scope="module")
def warmed():
    cache = {}

    def get(ctrl_name, profile="recommended"):
        key = (ctrl_name, profile)
        if key not in cache:
            cache[key] = _warm(ctrl_name, profile)
        ctrl, plant, x, ref, cmd, t = cache[key]
        return copy.deepcopy(ctrl), plant, list(x), ref, cmd, t

    return get


STATE_FIELDS = [(f, i) for f in ("pos", "vel", "euler", "omega") for i in range(3)]
REF_FIELDS = [("pos", 0), ("pos", 1), ("pos", 2), ("vel", 0), ("vel", 1), ("vel", 2), ("yaw", None), ("yaw_rate", None)]
BAD = [math.nan, math.inf, -math.inf]


def _poison_state(s: VehicleState, field: str, i: int, bad: float) -> VehicleState:
    v = list(getattr(s, field))
    v[i] = bad
    return dataclasses.replace(s, **{field: tuple(v)})


def _poison_ref(r: Reference, field: str, i, bad: float) -> Reference:
    if i is None:
        return dataclasses.replace(r, **{field: bad})
    v = list(getattr(r, field))
    v[i] = bad
    return dataclasses.replace(r, **{field: tuple(v)})


def _assert_status_equal(a, b):
    for f in dataclasses.fields(a):
        np.testing.assert_array_equal(np.asarray(getattr(a, f.name), float), np.asarray(getattr(b, f.name), float))


def _check_bad_tick_is_transparent(warmed, ctrl_name, make_bad):
    # Given a warmed-up controller and an untouched twin of it
    ctrl, plant, x, ref, last, t = warmed(ctrl_name)
    twin = copy.deepcopy(ctrl)
    good = _state_of(x)
    n0 = ctrl.invalid_ticks
    bad_state, bad_ref = make_bad(good, ref)
    # When one tick carries a non-finite value
    cmd = ctrl.step(t, bad_state, bad_ref, DT)
    # Then it never reaches the rotors: invalid, finite, the last valid command repeated, counted
    assert isinstance(cmd, Command)
    assert cmd.valid is False
    assert cmd.rotor == last.rotor
    assert _finite_within_limits(cmd.rotor)
    assert (cmd.thrust, cmd.torque) == (last.thrust, last.torque)
    assert ctrl.invalid_ticks == n0 + 1
    # And no internal state was touched: the next valid ticks equal the twin's, which never saw the bad tick
    _assert_status_equal(ctrl.status, twin.status)
    for k in range(3):
        a = ctrl.step(t + (k + 1) * DT, good, ref, DT)
        b = twin.step(t + (k + 1) * DT, good, ref, DT)
        assert a.valid and b.valid
        assert a == b
        x = plant.advance(t + k * DT, x, a.rotor, 1e-3, 4)
        good = _state_of(x)
    assert ctrl.invalid_ticks == twin.invalid_ticks + 1


@pytest.mark.parametrize("bad", BAD, ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("field, i", STATE_FIELDS, ids=[f"{f}{i}" for f, i in STATE_FIELDS])
@pytest.mark.parametrize("ctrl_name", CONTROLLERS)
def test_non_finite_state_never_reaches_rotors(warmed, ctrl_name, field, i, bad):
    _check_bad_tick_is_transparent(warmed, ctrl_name, lambda s, r: (_poison_state(s, field, i, bad), r))


@pytest.mark.parametrize("bad", BAD, ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("field, i", REF_FIELDS, ids=[f"{f}{'' if i is None else i}" for f, i in REF_FIELDS])
@pytest.mark.parametrize("ctrl_name", CONTROLLERS)
def test_non_finite_reference_never_reaches_rotors(warmed, ctrl_name, field, i, bad):
    _check_bad_tick_is_transparent(warmed, ctrl_name, lambda s, r: (s, _poison_ref(r, field, i, bad)))


@pytest.mark.parametrize("ctrl_name", CONTROLLERS)
def test_mixed_infinities_never_reach_rotors(warmed, ctrl_name):
    # (+inf and -inf in one tick: their sum is NaN, not inf)
    _check_bad_tick_is_transparent(
        warmed, ctrl_name,
        lambda s, r: (_poison_state(_poison_state(s, "pos", 0, math.inf), "vel", 1, -math.inf), r))


@pytest.mark.parametrize("ctrl_name", CONTROLLERS)
def test_euler_singularity_tick_is_rejected(warmed, ctrl_name):
    # (|theta| >= 1.5 rad is beyond the ZYX singularity guard)
    _check_bad_tick_is_transparent(warmed, ctrl_name, lambda s, r: (_poison_state(s, "euler", 1, 1.55), r))


@pytest.mark.parametrize("ctrl_name", CONTROLLERS)
@pytest.mark.parametrize("dt", [math.nan, 0.0, -DT, math.inf])
def test_bad_period_is_rejected(ctrl_name, dt):
    # Given a fresh controller / When the first tick has a non-positive or non-finite dt
    ctrl = make_controller(ctrl_name, AF, PROFILES["recommended"])
    cmd = ctrl.step(0.0, VehicleState((0, 0, 1), (0, 0, 0), (0, 0, 0), (0, 0, 0)), Reference((0, 0, 1)), dt)
    # Then it is rejected with the hover command
    assert not cmd.valid and ctrl.invalid_ticks == 1
    np.testing.assert_allclose(cmd.rotor, AF.hover_omega, rtol=1e-14)


@pytest.mark.parametrize("ctrl_name", CONTROLLERS)
def test_first_tick_invalid_gives_hover_then_initializes_normally(ctrl_name):
    # Given a fresh controller and its twin
    ctrl = make_controller(ctrl_name, AF, PROFILES["recommended"])
    twin = make_controller(ctrl_name, AF, PROFILES["recommended"])
    good = VehicleState((0.1, 0.2, 1.0), (0.0, 0.1, 0.0), (0.01, -0.02, 0.1), (0.0, 0.0, 0.1))
    ref = Reference((0.0, 0.0, 1.0))
    # When the very first tick is NaN
    cmd = ctrl.step(0.0, _poison_state(good, "omega", 2, math.nan), ref, DT)
    # Then the hover command is sent, flagged invalid
    assert cmd == dataclasses.replace(ctrl.hover_command(), valid=False)
    np.testing.assert_allclose(cmd.rotor, AF.hover_omega, rtol=1e-14)
    # And the first valid tick initializes exactly like a controller that never saw the bad one
    assert ctrl.step(DT, good, ref, DT) == twin.step(DT, good, ref, DT)


@pytest.mark.parametrize("ctrl, profile", CASES)
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_huge_finite_errors_give_bounded_rotors(ctrl, profile, sign):
    # Given a position error of 1e6 m on every axis (and fast motion), on a warm controller
    c = make_controller(ctrl, AF, PROFILES[profile])
    st_ok = VehicleState((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    for k in range(5):
        c.step(k * DT, st_ok, Reference((0.0, 0.0, 1.0)), DT)
    far = VehicleState((sign * 1e6, -sign * 1e6, sign * 1e6), (sign * 50.0, 0.0, -sign * 50.0),
                       (0.3, -0.2, 2.0), (1.0, -1.0, 0.5))
    # When it runs a second of ticks
    for k in range(250):
        cmd = c.step((k + 5) * DT, far, Reference((0.0, 0.0, 1.0), yaw=-2.0), DT)
        # Then every rotor command is finite and within [omega_min, omega_max]
        assert _finite_within_limits(cmd.rotor)
        assert math.isfinite(cmd.thrust) and all(math.isfinite(v) for v in cmd.torque)
    # And the thrust asked for respects the tilt/f_z limits (it is finite and positive)
    assert cmd.valid and cmd.thrust_sp > 0.0 and math.isfinite(cmd.thrust_sp)


@pytest.mark.parametrize("ctrl_name", CONTROLLERS)
def test_overflowing_finite_input_is_rejected_and_filters_restart(warmed, ctrl_name):
    # Given a warmed controller and a reference velocity of 1e200 m/s (the command filter's sig^(5/3) overflows)
    ctrl, _plant, x, ref, last, t = warmed(ctrl_name)
    good = _state_of(x)
    # When that tick arrives
    cmd = ctrl.step(t, good, _poison_ref(ref, "vel", 0, 1e200), DT)
    # Then it is handled like NaN: invalid, last valid command repeated, counted
    assert not cmd.valid and cmd.rotor == last.rotor and ctrl.invalid_ticks == 1
    # And the filters/observers restart from the next valid tick, exactly like a fresh controller
    fresh = make_controller(ctrl_name, AF, PROFILES["recommended"])
    assert ctrl.step(t + DT, good, ref, DT) == fresh.step(t + DT, good, ref, DT)


def _floats(scale: float):
    return st.one_of(
        st.floats(min_value=-1e-6, max_value=1e-6),  # tiny (incl. subnormals and 0)
        st.floats(min_value=-scale, max_value=scale),  # ordinary
        st.floats(min_value=-1e6, max_value=1e6),  # huge
        st.floats(min_value=-1e300, max_value=1e300),  # absurd: fractional powers overflow
    )


def _v3(scale):
    return st.tuples(_floats(scale), _floats(scale), _floats(scale))


states = st.builds(VehicleState, _v3(5.0), _v3(3.0),
                   st.tuples(_floats(1.0), st.floats(min_value=-1.6, max_value=1.6), _floats(3.5)), _v3(5.0))
refs = st.builds(Reference, _v3(5.0), _v3(1.0), _floats(3.5), _floats(1.0))


@pytest.mark.slow
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(CASES), st.lists(st.tuples(states, refs), min_size=1, max_size=4))
def test_rotor_speeds_always_finite_and_within_limits(case, ticks):
    # Given any controller/profile and any sequence of finite states and references
    ctrl_name, profile = case
    c = make_controller(ctrl_name, AF, PROFILES[profile])
    for k, (s, r) in enumerate(ticks):
        # When it ticks
        cmd = c.step(k * DT, s, r, DT)
        # Then the rotor speeds are finite and within [omega_min, omega_max]; so is what it reports as applied
        assert _finite_within_limits(cmd.rotor)
        assert math.isfinite(cmd.thrust) and all(math.isfinite(v) for v in cmd.torque)
        assert cmd.valid or c.invalid_ticks > 0


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(CASES), st.tuples(*[st.floats(min_value=-1.0, max_value=1.0)] * 3),
       st.floats(min_value=-3.0, max_value=3.0))
def test_small_errors_give_valid_commands_near_hover(case, dpos, dyaw):
    # Given a level vehicle at rest with tiny-to-moderate (<= 1 m) position offsets and any yaw reference
    ctrl_name, profile = case
    c = make_controller(ctrl_name, AF, PROFILES[profile])
    s = VehicleState(dpos, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    r = Reference((0.0, 0.0, 0.0), yaw=dyaw)
    # When it ticks / Then the command is valid and within limits (no spurious rejection)
    for k in range(3):
        cmd = c.step(k * DT, s, r, DT)
        assert cmd.valid and _finite_within_limits(cmd.rotor)
    assert c.invalid_ticks == 0


def test_reset_forgets_everything():
    # Given a warmed controller and a fresh one
    ctrl, _plant, x, ref, _, t = _warm("afxtdobc", "recommended", ticks=50)
    fresh = make_controller("afxtdobc", AF, PROFILES["recommended"])
    s = _state_of(x)
    # When the warmed one is reset / Then it behaves exactly like a fresh one
    ctrl.reset()
    assert ctrl.step(t, s, ref, DT) == fresh.step(t, s, ref, DT)


def test_unknown_controller_rejected():
    # Given an unknown name / When building / Then ValueError
    with pytest.raises(ValueError):
        make_controller("pid", AF, PROFILES["recommended"])
