"""Closed-loop reference figures (fxt_offboard.sim.simulate on the bundled missions, docs/design.md §12–§14).

Each 100 s paper-mission run costs ~4 s, so every (controller, profile) pair is flown once per session
and shared through module-scoped caches.
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import numpy as np
import pytest

from fxt_offboard.control.controllers import CONTROLLERS
from fxt_offboard.control.gains import load_profile
from fxt_offboard.control.observers import settling_bound
from fxt_offboard.mission import load_mission
from fxt_offboard.sim.simulate import simulate

pytestmark = pytest.mark.slow  # 100 s paper-mission simulations, seconds each (shared by module fixtures)

WINDOW = (20.0, 40.0)  # docs/design.md §12 disturbance window, half-open: the 40 s step must not enter it
AXES = ("x", "y", "z", "yaw")

# The reference figures of docs/results.md (1 kHz control; docs/design.md §14), profile R and profile P:
# RMSE 20-40 s, x/y/z [m] / yaw [rad], in one file that docs/regen.py prints too
_REF = tomllib.loads((Path(__file__).resolve().parents[3] / "docs" / "data" / "paper_reference.toml").read_text())
REF_R = {c: tuple(v) for c, v in _REF["window_rmse"]["recommended"].items()}
REF_P = {c: tuple(v) for c, v in _REF["window_rmse"]["paper"].items()}


def _window_rmse(log, window=WINDOW) -> np.ndarray:
    e = log.pos_error()
    w = (log.t >= window[0]) & (log.t < window[1])
    return np.sqrt(np.mean(e[w] ** 2, axis=0))


def _near(got: float, ref: float) -> bool:
    return abs(got - ref) <= max(0.3 * ref, 0.002)


@pytest.fixture(scope="module")
def paper_mission():
    return load_mission("paper_steps")


@pytest.fixture(scope="module")
def paper_mission_1khz(paper_mission):
    """The paper mission as flown for the reference figures of docs/results.md (controller at 1 kHz), up to the
    end of the disturbance window (the 40 s step and later do not enter the 20-40 s metrics)."""
    m = paper_mission
    return dataclasses.replace(m, control_rate_hz=1000.0, duration=WINDOW[1], steps=m.steps[:2],
                               metrics=dataclasses.replace(m.metrics, step_times=()))


@pytest.fixture(scope="module")
def flights(paper_mission, paper_mission_1khz):
    cache: dict = {}

    def fly(controller: str, profile: str):
        key = (controller, profile)
        if key not in cache:
            # profile R on the mission file as shipped (250 Hz, 100 s); profile P at the reference figures' 1 kHz
            mission = paper_mission if profile == "recommended" else paper_mission_1khz
            cache[key] = simulate(mission, controller, load_profile(profile))
        return cache[key]

    return fly


# ------------------------------------------------------------------------------------------ profile R
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_paper_mission_recommended_profile_is_stable(flights, controller):
    # Given the paper mission (docs/design.md §12, J = 1.3 J0, (4.1) disturbances) and profile R
    # When it is flown for 100 s
    log = flights(controller, "recommended")
    e = log.pos_error()
    # Then the run completes without divergence or rejected ticks, rotors within limits
    assert len(log) == 25000 and log.t[-1] == pytest.approx(100.0 - 0.004)
    assert np.all(np.isfinite(log.pos)) and np.all(np.isfinite(log.rotor_cmd))
    assert log.meta.extra["invalid_ticks"] == 0
    assert np.all((log.rotor_cmd >= log.meta.omega_min) & (log.rotor_cmd <= log.meta.omega_max))
    # And the attitude never leaves the tilt envelope, and every step is tracked: in the last 5 s before each
    # reference change (and at the end) errors are a few cm / a few hundredths of a rad
    assert np.abs(log.euler[:, :2]).max() < 0.7
    for t_end in (40.0, 80.0, 100.0):
        w = (log.t >= t_end - 5.0) & (log.t < t_end)
        assert np.abs(e[w, :3]).max() < 0.1, t_end
        assert np.abs(e[w, 3]).max() < 0.05, t_end


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_paper_mission_recommended_window_rmse_near_the_reference_figures(flights, controller):
    # Given the paper mission flown with profile R
    log = flights(controller, "recommended")
    # When the disturbance-window RMSE (20-40 s) is computed
    rmse = _window_rmse(log)
    # Then each axis lands within 30 % (or 2 mm / 2 mrad) of its reference figure (docs/results.md, profile R)
    for axis, got, ref in zip(AXES, rmse, REF_R[controller]):
        assert _near(got, ref), f"{controller} {axis}: RMSE {got:.4f} vs reference {ref}"


# ------------------------------------------------------------------------------------------ profile P
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_paper_mission_paper_profile_window_rmse_near_the_reference_figures(flights, controller):
    # Given the paper mission flown with profile P at the reference figures' 1 kHz controller rate
    log = flights(controller, "paper")
    assert log.meta.extra["invalid_ticks"] == 0 and len(log) == 40000
    # When the disturbance-window RMSE is computed
    rmse = _window_rmse(log)
    # Then each axis lands within 30 % (or 2 mm / 2 mrad) of its reference figure (docs/results.md, profile P)
    for axis, got, ref in zip(AXES, rmse, REF_P[controller]):
        assert _near(got, ref), f"{controller} {axis}: RMSE {got:.4f} vs reference {ref}"


@pytest.mark.parametrize("axis", [0, 1, 3], ids=["x", "y", "yaw"])
def test_paper_profile_reproduces_the_papers_ordering(flights, axis):
    # Given the paper mission flown by all four controllers with profile P
    rmse = {c: _window_rmse(flights(c, "paper"))[axis] for c in CONTROLLERS}
    # When their disturbance-window RMSEs are compared
    # Then AFxTDOBC < ESOBC < FTBC < BC (docs/design.md §14, the paper's claim, reproduced in x, y and yaw)
    assert rmse["afxtdobc"] < rmse["esobc"] < rmse["ftbc"] < rmse["bc"], rmse


# ------------------------------------------------------------------------------------------ observers
@pytest.fixture(scope="module")
def constant_flights():
    mission = load_mission("constant_disturbance")
    prof = load_profile("recommended")
    return {c: simulate(mission, c, prof) for c in ("afxtdobc", "esobc")}


@pytest.mark.parametrize("controller", ["afxtdobc", "esobc"])
def test_translational_observer_estimates_constant_force(constant_flights, controller):
    # Given step disturbances F = (1, 0.5, -1) N at 15 s, d_eta at 10 s, J = J0 (missions/constant_disturbance)
    log = constant_flights[controller]
    d_step = np.array([1.0, 0.5, -1.0]) / log.meta.mass
    # When the translational estimate is compared with the true lumped disturbance in the last 5 s
    w = log.t >= log.t[-1] - 5.0
    err = log.d_hat_trans[w] - log.d_true_trans[w]
    # Then the truth is the external force per unit mass, and the estimate matches it to < 0.1 %
    np.testing.assert_allclose(log.d_true_trans[w].mean(axis=0), d_step, rtol=1e-6)
    assert np.all(np.sqrt(np.mean(err**2, axis=0)) < 1e-3 * np.abs(d_step))
    # And the rotational estimate has converged too
    err_r = log.d_hat_rot[w] - log.d_true_rot[w]
    assert np.all(np.sqrt(np.mean(err_r**2, axis=0)) < 1e-3 * np.abs(log.d_true_rot[w]).mean(axis=0))


def test_afxtdo_closed_loop_convergence_within_fixed_time_bound(constant_flights):
    # Given the constant-disturbance flight of AFxTDOBC
    log = constant_flights["afxtdobc"]
    d_step = np.array([1.0, 0.5, -1.0]) / log.meta.mass
    on = 15.0
    w = log.t >= on
    err = np.abs(log.d_hat_trans[w] - log.d_true_trans[w])
    t = log.t[w] - on
    # When the last exit from the 10 % band after the force onset is measured, per axis
    exits = [t[err[:, i] > 0.1 * abs(d_step[i])].max() for i in range(3)]
    # Then it is inside the T_ob <= 5.83 s bound (docs/design.md §7.3), ~1.19 s as measured there
    bound = settling_bound(1.5, 1.2, 3, 5)
    assert log.meta.t_ob_bound == pytest.approx(bound)
    for ex in exits:
        assert 0.3 < ex < bound
        assert ex == pytest.approx(1.19, abs=0.2)


@pytest.mark.parametrize("controller", ["afxtdobc", "bc"])
def test_with_the_nominal_inertia_and_no_disturbance_the_lumped_disturbance_is_rounding(controller):
    # Given the paper mission with J = J0 and both (4.1) disturbances off (deviation D9)
    from fxt_offboard.analysis.batch import Run, fly_batch

    keys = {"mission.scenario.inertia_scale": 1.0, "mission.scenario.disturbances[0].scale": 0.0,
            "mission.scenario.disturbances[1].scale": 0.0}
    run = Run(load_mission("paper_steps"), controller, load_profile("recommended")).varied(keys)
    # When it is flown with its log
    log = fly_batch([run], logs=True)[0].log
    # Then the plant's derivative minus the controller's model is at rounding level throughout:
    # the normalized rotational model of §6 is exact (the paper's own model at W = I)
    assert np.nanmax(np.abs(log.d_true_rot)) < 1e-12
    assert np.nanmax(np.abs(log.d_true_trans)) < 1e-12
    # And it is not trivially zero: with J = 1.3 J0 the same flight has a lumped disturbance
    log13 = fly_batch([run.varied({"mission.scenario.inertia_scale": 1.3})], logs=True)[0].log
    assert np.nanmax(np.abs(log13.d_true_rot)) > 1e-3
