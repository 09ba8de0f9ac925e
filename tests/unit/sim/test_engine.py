"""The compiled closed loop (fxt_offboard.sim.engine) against the stepwise loop that steps the same
controller from Python: one implementation of each law, so the two must agree bit for bit (the
issue's bound is 1e-12) on every controller, both profiles and every bundled mission."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from fxt_offboard.base.config import replaced
from fxt_offboard.control.controllers import CONTROLLERS, make_controller
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mission import bundled_missions, load_mission
from fxt_offboard.mission.disturbance_specs import StepSpec
from fxt_offboard.sim.flightlog import LOG_FIELDS
from fxt_offboard.sim.simulate import simulate

PROFILES = ("recommended", "paper")


def _assert_same_log(a, b, tol=1e-12):
    assert len(a) == len(b) > 0
    for name in LOG_FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert np.array_equal(np.isnan(x), np.isnan(y)), name
        both = ~np.isnan(x)
        scale = np.maximum(1.0, np.abs(y[both]))
        assert np.all(np.abs(x[both] - y[both]) <= tol * scale), name
    assert a.meta.extra["invalid_ticks"] == b.meta.extra["invalid_ticks"]


def _pair(mission, controller, profile):
    prof = load_profile(profile)
    return simulate(mission, controller, prof), simulate(mission, controller, prof, engine="stepwise")


@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("mission", ["step_z", "hover"])
def test_compiled_equals_stepwise_on_the_short_missions(mission, controller, profile):
    a, b = _pair(load_mission(mission), controller, profile)
    _assert_same_log(a, b)


@pytest.mark.slow
@pytest.mark.parametrize("profile", PROFILES)
@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("mission", sorted(set(bundled_missions()) - {"step_z", "hover"}))
def test_compiled_equals_stepwise_on_every_bundled_mission(mission, controller, profile):
    # The hour-long px4_sitl hover is compared over its first two minutes: stepwise, the full hour
    # costs half a minute per case and exercises nothing the first minutes do not
    m = load_mission(mission)
    a, b = _pair(dataclasses.replace(m, duration=min(m.duration, 120.0)), controller, profile)
    _assert_same_log(a, b)


def test_motor_lag_mass_mismatch_and_a_diverging_run_agree_too():
    # Given step_z with motor lag and a heavier vehicle, and one pushed up by 10 kN from 1 s (beyond
    # any rotor: the simulator stops the run once it is 10 km away)
    base = load_mission("step_z")
    lagged = replaced(base, {"scenario.motor_lag": 0.02, "scenario.mass_scale": 1.15})
    push = dataclasses.replace(base, scenario=dataclasses.replace(base.scenario, disturbances=(
        StepSpec(target="force", value=(0.0, 0.0, 1e4), onset=1.0),)))
    # When flown compiled and stepwise
    for mission in (lagged, push):
        for controller in CONTROLLERS:
            a, b = _pair(mission, controller, "recommended")
            # Then both paths give the same log, and the pushed one stops at the same tick, early
            _assert_same_log(a, b)
    assert 1.0 / base.control_dt < len(a) < int(round(base.duration / base.control_dt))


class _Wrapped:
    """A controller that is not the built-in class: the simulator must step it from Python."""

    def __init__(self, inner):
        self._inner = inner
        self.name, self.t_ob_bound = "wrapped", inner.t_ob_bound

    def reset(self):
        self._inner.reset()

    def step(self, t, state, ref, dt):
        return self._inner.step(t, state, ref, dt)

    @property
    def status(self):
        return self._inner.status

    @property
    def invalid_ticks(self):
        return self._inner.invalid_ticks


def test_a_controller_of_ones_own_flies_stepwise_with_the_same_numbers():
    m = load_mission("step_z")
    prof = load_profile("recommended")
    own = simulate(m, _Wrapped(make_controller("esobc", m.airframe, prof)), prof)
    assert own.meta.controller == "wrapped"
    _assert_same_log(own, simulate(m, "esobc", prof), tol=0.0)
    with pytest.raises(ValueError, match="not built in"):
        simulate(m, _Wrapped(make_controller("bc", m.airframe, prof)), prof, engine="compiled")
    with pytest.raises(ValueError, match="unknown engine"):
        simulate(m, "bc", prof, engine="fast")


def test_progress_is_monotone_and_ends_at_one_and_does_not_change_the_flight():
    m = load_mission("step_z")
    prof = load_profile("recommended")
    seen: list[float] = []
    a = simulate(m, "afxtdobc", prof, progress=seen.append)
    assert seen[0] == 0.0 and seen[-1] == 1.0 and all(b >= a for a, b in itertools.pairwise(seen)) and len(seen) > 50
    _assert_same_log(a, simulate(m, "afxtdobc", prof), tol=0.0)


def test_a_reused_controller_object_flies_the_same_flight_twice():
    m = load_mission("step_z")
    prof = load_profile("paper")
    ctrl = make_controller("afxtdobc", m.airframe, prof)
    _assert_same_log(simulate(m, ctrl, prof), simulate(m, ctrl, prof), tol=0.0)
    assert dataclasses.is_dataclass(ctrl.status)
