"""Sensor realism of the scenario (docs/design.md §2.4): seeded Gaussian noise on what the controller
measures, a measurement delay, measured rotor speeds for the observers; in process, in a batch and
in the SITL's streamed estimate alike. All off in the bundled missions."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from fxt_offboard.analysis.batch import Run, fly_batch
from fxt_offboard.analysis.metrics import compute_metrics
from fxt_offboard.base.config import ConfigError, replaced
from fxt_offboard.control.controllers import Reference, VehicleState, make_controller
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mission import Sensors, bundled_missions, load_mission
from fxt_offboard.mission.scenario import SensorNoise
from fxt_offboard.sim.flightlog import LOG_FIELDS
from fxt_offboard.sim.simulate import simulate
from sitl.autopilot.estimator import Estimator

REC = load_profile("recommended")
NOISY = {"scenario.sensors.pos_noise_m": 0.01, "scenario.sensors.vel_noise_m_s": 0.02,
         "scenario.sensors.att_noise_deg": 0.5, "scenario.sensors.rate_noise_rad_s": 0.01, "scenario.sensors.seed": 7}


def _same(a, b):
    for name in LOG_FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_bundled_missions_measure_perfectly():
    for name in bundled_missions():
        s = load_mission(name).scenario.sensors
        assert s == Sensors() and not s.noisy and s.delay_s == 0.0


def test_the_noise_stream_is_seeded_scaled_and_the_same_however_it_is_read():
    s = Sensors(pos_noise_m=0.01, att_noise_deg=2.0, seed=11)
    a = SensorNoise(s).rows(20000)
    b = SensorNoise(s)
    chunks = np.concatenate([b.rows(n) for n in (1, 500, 20000)][-1:])
    assert np.array_equal(a, chunks) and np.array_equal(a[1234], SensorNoise(s).row(1234))
    std = a.std(axis=0)
    np.testing.assert_allclose(std[:3], 0.01, rtol=0.03)
    np.testing.assert_allclose(std[6:9], math.radians(2.0), rtol=0.03)
    assert np.all(a[:, 3:6] == 0.0) and np.all(a[:, 9:] == 0.0)  # the noiseless quantities get none
    assert not np.array_equal(a, SensorNoise(dataclasses.replace(s, seed=12)).rows(20000))


def test_the_log_keeps_the_truth_and_the_controller_flies_on_the_noisy_measurement():
    m = load_mission("step_z")
    clean, noisy = simulate(m, "afxtdobc", REC), simulate(replaced(m, NOISY), "afxtdobc", REC)
    # the flight differs (the controller saw noise) but stays close, and the log is the true state
    assert not np.array_equal(clean.pos, noisy.pos)
    assert np.max(np.abs(noisy.pos - clean.pos)) < 0.05
    q_norm_ok = np.all(np.abs(noisy.euler) < 1.0)
    assert q_norm_ok
    # compiled and stepwise agree bit for bit with noise and delay too
    m2 = replaced(m, {**NOISY, "scenario.sensors.delay_s": 0.012})
    _same(simulate(m2, "esobc", REC), simulate(m2, "esobc", REC, engine="stepwise"))


class _Recorder:
    """BC that records what it measured (a controller of one's own: flown stepwise)."""

    def __init__(self, mission):
        self.inner = make_controller("bc", mission.airframe, REC)
        self.name, self.t_ob_bound, self.seen = "rec", None, []

    def reset(self):
        self.inner.reset()

    def step(self, t, state, ref, dt):
        self.seen.append(state)
        return self.inner.step(t, state, ref, dt)

    status = property(lambda self: self.inner.status)
    invalid_ticks = property(lambda self: self.inner.invalid_ticks)


def test_a_delay_of_three_ticks_shows_the_controller_the_state_of_three_ticks_ago():
    m = replaced(load_mission("step_z"), {"scenario.sensors.delay_s": 0.012})  # 3 x 4 ms
    rec = _Recorder(m)
    log = simulate(m, rec, REC)
    seen = np.array([s.pos for s in rec.seen])
    np.testing.assert_array_equal(seen[3:], log.pos[:-3])
    np.testing.assert_array_equal(seen[:3], np.repeat(log.pos[:1], 3, axis=0))
    # the rotor speeds measured at a tick are those the last period's command set (ideal rotors),
    # of the state three ticks ago: the command of four ticks ago, the hover speed before that
    rotors = np.array([s.rotor for s in rec.seen])
    np.testing.assert_array_equal(rotors[4:], log.rotor[:-4])
    assert np.all(rotors[:4] == m.airframe.hover_omega)


def test_noise_seeds_in_a_batch_score_as_alone_and_a_seed_is_a_run():
    m = load_mission("step_z")
    base = Run(replaced(m, NOISY), "afxtdobc", REC)
    runs = [base.varied({"mission.scenario.sensors.seed": s}) for s in (1, 2, 1)]
    res = fly_batch(runs, n_threads=2, group_size=1)
    scored = [{k: v for k, v in r.metrics.items() if k != "timing"} for r in res]
    assert scored[0] == scored[2] != scored[1]
    alone = compute_metrics(simulate(runs[1].mission, "afxtdobc", REC), runs[1].mission.metrics)
    assert {k: v for k, v in alone.items() if k != "timing"} == scored[1]


def test_measured_rotor_speeds_feed_the_observers_model():
    # Given AFxTDOBC with observer_rotors = "measured" and a state whose rotors turn at 700 rad/s
    m = load_mission("step_z")
    af = m.airframe
    prof = replaced(REC, {"common.observer_rotors": "measured"})
    ctrl = make_controller("afxtdobc", af, prof)
    state = VehicleState((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (700.0,) * 4)
    ctrl.step(0.0, state, Reference((0.0, 0.0, 1.0)), 0.004)
    # Then the translational model is the thrust of those speeds (2.3), level: 4 rho w^2 / m - g
    assert ctrl.status.trans_model[2] == pytest.approx(4 * af.thrust_coeff * 700.0 ** 2 / af.mass - af.gravity,
                                                       rel=1e-12)
    # and without a measurement (or with the default switch) it is the command's
    c2 = make_controller("afxtdobc", af, prof)
    c2.step(0.0, dataclasses.replace(state, rotor=None), Reference((0.0, 0.0, 1.0)), 0.004)
    c3 = make_controller("afxtdobc", af, REC)
    c3.step(0.0, state, Reference((0.0, 0.0, 1.0)), 0.004)
    assert c2.status.trans_model == c3.status.trans_model != ctrl.status.trans_model


def test_with_motor_lag_measured_rotors_leave_the_observer_only_the_external_force():
    # Given a constant force and 30 ms rotor lag
    m = replaced(load_mission("constant_disturbance"), {"scenario.motor_lag": 0.03})
    cmd = simulate(m, "afxtdobc", REC)
    meas = simulate(m, "afxtdobc", replaced(REC, {"common.observer_rotors": "measured"}))
    ext = cmd.force_ext / m.airframe.mass
    # Then with the measured speeds the lumped disturbance the observer must estimate is the external
    # force alone (the model is exact), while with the commanded ones it carries the lag's error too
    assert np.max(np.abs(meas.d_true_trans - ext)) < 1e-12
    assert np.max(np.abs(cmd.d_true_trans - ext)) > 1e-2


def test_the_sitl_streams_the_same_noisy_delayed_measurement_the_simulator_adds():
    s = Sensors(pos_noise_m=0.01, att_noise_deg=1.0, delay_s=0.008, seed=5)
    states = [[float(k), 0.0, 1.0, 0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2, 600.0, 600.0, 600.0, 600.0]
              for k in range(10)]
    est = Estimator(s, 0.004, states[0])
    rows = SensorNoise(s).rows(10)
    for k in range(1, 10):
        est.update(states[k])
        src = states[max(0, k - 2)]
        assert est.pos == pytest.approx((src[0] + rows[k, 0], src[1] + rows[k, 1], src[2] + rows[k, 2]), abs=1e-15)
        assert est.euler[2] == pytest.approx(rows[k, 8], abs=1e-12)
    # and without noise or delay the estimate is the plant state itself
    e0 = Estimator(Sensors(), 0.004, states[0])
    e0.update(states[3])
    assert e0.pos == tuple(states[3][:3]) and e0.q == tuple(states[3][6:10])


@pytest.mark.parametrize("table, key", [("bogus = 1.0", "scenario.sensors.bogus"),
                                        ("pos_noise_m = -0.1", "scenario.sensors.pos_noise_m"),
                                        ("delay_s = 2.0", "scenario.sensors.delay_s"),
                                        ('seed = "x"', "scenario.sensors.seed")])
def test_bad_sensor_tables_name_the_key(tmp_path, table, key):
    src = (load_mission("step_z").source)
    text = Path(src).read_text()
    text = text.replace("[scenario]", f"[scenario.sensors]\n{table}\n\n[scenario]", 1) if "[scenario]" in text \
        else text + f"\n[scenario.sensors]\n{table}\n"
    p = tmp_path / "m.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_mission(p)
