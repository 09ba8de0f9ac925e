"""The batch API (fxt_offboard.analysis.batch): runs that differ in initial state, scenario and gains,
flown in parallel groups, each scoring exactly as the same run flown alone."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from fxt_offboard.analysis.batch import Run, fly_batch
from fxt_offboard.analysis.metrics import compute_metrics
from fxt_offboard.base.config import ConfigError
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mission import load_mission
from fxt_offboard.mission.disturbance_specs import StepSpec
from fxt_offboard.sim.flightlog import LOG_FIELDS
from fxt_offboard.sim.simulate import simulate


def _scored(metrics: dict) -> str:
    return json.dumps({k: v for k, v in metrics.items() if k != "timing"}, sort_keys=True)


@pytest.fixture(scope="module")
def runs():
    """Twelve 20 s runs of the paper mission's start (both disturbances on) that differ in everything a
    campaign samples, across the four controllers and both profiles."""
    paper = load_mission("paper_steps")
    short = dataclasses.replace(paper, duration=20.0, steps=paper.steps[:2],
                                metrics=dataclasses.replace(paper.metrics, window=(16.0, 20.0), step_times=(2.0,)))
    rec, pap = load_profile("recommended"), load_profile("paper")
    base = Run(short, "afxtdobc", rec)
    variations = [
        {"mission.initial.pos_enu": [0.5, -0.3, 0.2]},
        {"mission.scenario.mass_scale": 0.85, "mission.scenario.inertia_scale": [1.0, 1.3, 0.7]},
        {"mission.scenario.motor_lag": 0.015},
        {"mission.scenario.disturbances[1].scale": 1.8, "mission.scenario.disturbances[1].onset": 16.5},
        {"mission.scenario.disturbances[1].freq_scale": 0.3, "mission.scenario.disturbances[1].phase_y_rad": 1.0},
        {"mission.scenario.disturbances[0].scale": 0.5, "mission.scenario.disturbances[0].onset": 11.0},
        {"profile.afxtdobc.position.k1": [1.5, 1.5, 1.5]},
        {"mission.scenario.disturbances": ()},
    ]
    out = [base.varied(v, case=i) for i, v in enumerate(variations)]
    out += [Run(base.mission, c, p, tags={"case": c}) for c, p in (("esobc", pap), ("ftbc", rec), ("bc", pap))]
    out.append(Run(base.mission, "afxtdobc", pap, profile_name="P"))
    return out


@pytest.fixture(scope="module")
def batch(runs):
    return fly_batch(runs, logs=True, n_threads=2, group_size=2)


def test_every_run_scores_as_the_same_run_flown_alone(runs, batch):
    assert [r.index for r in batch] == list(range(len(runs)))
    for r in batch:
        single = simulate(r.run.mission, r.run.controller, r.run.profile, profile_name=r.run.profile_name)
        assert _scored(r.metrics) == _scored(compute_metrics(single, r.run.mission.metrics)), r.run.tags
        for name in LOG_FIELDS:
            np.testing.assert_array_equal(getattr(r.log, name), getattr(single, name), err_msg=name)
        assert not r.diverged and r.flown_s == pytest.approx(20.0) and r.invalid_ticks == 0
    assert batch[-1].metrics["profile"] == "P" and batch[0].run.tags == {"case": 0}


def test_the_variations_change_the_flights(batch):
    rmse = [r.metrics["rmse_window"]["x"] for r in batch]
    assert len(set(rmse)) == len(rmse)


def test_groups_and_threads_do_not_change_a_number(runs, batch):
    other = fly_batch(runs[::-1], n_threads=1, group_size=5)
    assert [_scored(r.metrics) for r in other][::-1] == [_scored(r.metrics) for r in batch]
    assert all(r.log is None for r in other)


def test_a_diverging_run_is_flagged_and_scored_on_what_it_flew():
    # Given a 10 kN upward push from 1 s (no rotor can hold it): the simulator stops the run past 10 km
    m = load_mission("step_z")
    push = dataclasses.replace(m, scenario=dataclasses.replace(m.scenario, disturbances=(
        StepSpec(target="force", value=(0.0, 0.0, 1e4), onset=1.0),)))
    [res] = fly_batch([Run(push, "afxtdobc", load_profile("recommended"))], logs=True).results
    assert res.diverged and 1.0 < res.flown_s < m.duration
    # (the last row is the tick whose plant step crossed 10 km)
    assert res.log.pos[-1, 2] > 9e3 and res.metrics["timing"]["sim_time_s"] < m.duration


_OWN = '''
from fxt_offboard.control.controllers import make_controller


class Twin:
    """BC under another name: a controller the registry builds from a file."""

    name = "twin"

    def __init__(self, airframe, profile):
        self.inner = make_controller("bc", airframe, profile)

    def reset(self):
        self.inner.reset()

    def step(self, t, state, ref, dt):
        return self.inner.step(t, state, ref, dt)

    @property
    def status(self):
        return self.inner.status
'''


def test_a_controller_of_ones_own_rides_in_a_batch_and_scores_as_alone(tmp_path):
    # Given a controller from a file next to the built-in one it wraps, in one batch
    (tmp_path / "twin.py").write_text(_OWN)
    m = load_mission("step_z")
    prof = load_profile("recommended")
    spec = f"{tmp_path / 'twin.py'}:Twin"
    res = fly_batch([Run(m, spec, prof), Run(m, "bc", prof)], logs=True)
    # Then it is flown (one by one) and scores exactly as the built-in it wraps, in input order
    own, bc = res.results
    assert own.index == 0 and own.metrics["controller"] == "twin" and not own.diverged
    assert _scored({**own.metrics, "controller": "bc"}) == _scored(bc.metrics)
    np.testing.assert_array_equal(own.log.pos, bc.log.pos)


def test_bad_variation_keys_are_refused_with_the_key():
    r = Run(load_mission("step_z"), "bc", load_profile("recommended"))
    with pytest.raises(ConfigError, match=r"mission\.scenario\.mass_scale|scenario\.mass_scale"):
        r.varied({"mission.scenario.mass_scale": 0.0})
    with pytest.raises(ConfigError, match=r"plant\.mass"):
        r.varied({"plant.mass": 1.0})
    with pytest.raises(ValueError, match="threads"):
        fly_batch([r], n_threads=99)
