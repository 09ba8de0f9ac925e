"""Mission files (fxt_offboard.mission): bundled missions, reference lookup, disturbances, strict errors."""

from __future__ import annotations

import dataclasses
import math
from importlib import resources
from pathlib import Path

import pytest

from fxt_offboard.base.airframe import load_airframe
from fxt_offboard.base.config import ConfigError
from fxt_offboard.mission import (
    DISTURBANCE_KINDS,
    ConstantSpec,
    Mission,
    SinusoidSpec,
    bundled_missions,
    load_mission,
    missions_dir,
)
from fxt_offboard.plant.disturbances import Composite, paper_force, paper_moment

MISSIONS = missions_dir()  # the bundled missions (a checkout's missions/ links here)
J0 = load_airframe("paper_quad").inertia

# A small valid mission, one block per top-level table; malformed cases edit it by text replacement.
BLOCKS = {
    "mission": """\
[mission]
name = "t"
duration = 10.0
plant_rate_hz = 1000.0
control_rate_hz = 250.0
airframe = "paper_quad"
""",
    "initial": """\
[initial]
pos_enu = [0.0, 0.0, 1.0]
""",
    "reference": """\
[[reference.step]]
t = 0.0
pos_enu = [0.0, 0.0, 1.0]
yaw_deg = 0.0

[[reference.step]]
t = 2.0
pos_enu = [1.0, 1.0, 2.0]
yaw_deg = 0.0

[[reference.step]]
t = 5.0
pos_enu = [0.0, 0.0, 1.0]
yaw_deg = 45.0
""",
    "scenario": """\
[scenario]
inertia_scale = 1.3
motor_lag = 0.0

[[scenario.disturbance]]
kind = "paper_moment"
onset = 3.0

[[scenario.disturbance]]
kind = "step"
target = "force"
value = [1.0, 0.0, 0.0]
onset = 4.0
""",
    "metrics": """\
[metrics]
t_from = 1.0
window = [6.0, 10.0]
""",
}


def write_mission(tmp_path: Path, replace: tuple[tuple[str, str], ...] = (), drop: tuple[str, ...] = (),
                  extra: str = "", name: str = "case.toml") -> Path:
    """The base mission with each ``old`` text replaced (it must occur exactly once), blocks dropped, text appended."""
    text = "\n".join(b for k, b in BLOCKS.items() if k not in drop)
    for old, new in replace:
        assert text.count(old) == 1, f"test bug: {old!r} occurs {text.count(old)} times"
        text = text.replace(old, new)
    path = tmp_path / name
    path.write_text(text + extra, encoding="utf-8")
    return path


def expect_error(path: Path, key: str) -> ConfigError:
    """Loading ``path`` raises one ConfigError whose message names the file and ``key``."""
    with pytest.raises(ConfigError) as info:
        load_mission(path)
    msg = str(info.value)
    assert path.name in msg, msg
    assert key in msg, msg
    assert info.value.key == key, msg
    return info.value


# ------------------------------------------------------------------------------------------ bundled missions
@pytest.mark.parametrize("name", ["paper_steps", "hover", "step_z", "constant_disturbance"])
def test_every_bundled_mission_loads(name: str) -> None:
    # Given a mission file shipped in missions/
    path = MISSIONS / f"{name}.toml"
    # When it is loaded by path and by bare name
    by_path = load_mission(path)
    by_name = load_mission(name)
    # Then both describe the same valid flight
    assert by_path == by_name
    assert by_path.name == name
    assert by_path.source == str(path)
    assert by_path.airframe.name == "paper_quad"
    assert by_path.plant_rate_hz == 1000.0 and by_path.control_rate_hz == 250.0
    assert by_path.steps[0].t == 0.0
    assert by_path.metrics.window[1] <= by_path.duration


def test_bundled_missions_lists_the_shipped_files() -> None:
    # Given the missions folder / When listing / Then every *.toml is there and the folder is the repo's
    assert missions_dir() == MISSIONS
    assert set(bundled_missions()) >= {"paper_steps", "hover", "step_z", "constant_disturbance"}


@pytest.mark.parametrize(
    "t, pos, yaw",
    [
        (0.0, (0.0, 0.0, 1.0), 0.0),
        (1.99, (0.0, 0.0, 1.0), 0.0),
        (2.0, (1.0, 1.0, 2.0), 0.0),
        (39.99, (1.0, 1.0, 2.0), 0.0),
        (40.0, (2.0, 0.0, 3.0), math.pi / 4),
        (80.0, (1.0, 1.0, 2.0), 0.0),
        (99.9, (1.0, 1.0, 2.0), 0.0),
    ],
)
def test_paper_steps_reference_matches_the_design_table(t: float, pos: tuple, yaw: float) -> None:
    # Given the mission of docs/design.md §12
    m = load_mission(MISSIONS / "paper_steps.toml")
    # When the reference is sampled at t
    p, v, psi, psi_dot = m.reference(t)
    # Then it is a row of the docs/design.md §12 table, with zero velocity and yaw rate (yaw in rad)
    assert p == pos
    assert v == (0.0, 0.0, 0.0)
    assert psi == pytest.approx(yaw, abs=1e-15)
    assert psi_dot == 0.0


def test_paper_steps_header_scenario_and_metrics() -> None:
    # Given the mission of docs/design.md §12 / When loaded
    m = load_mission(MISSIONS / "paper_steps.toml")
    # Then the run, the scenario (docs/design.md §2.1/§2.3) and the metric windows (§12) are as documented
    assert m.duration == 100.0
    assert [s.t for s in m.steps] == [0.0, 2.0, 40.0, 80.0]
    assert m.initial.pos_enu == (0.0, 0.0, 1.0) and m.initial.rotor_omega is None
    assert m.scenario.inertia_scale == 1.3 and m.scenario.inertia_scale_xyz == (1.3, 1.3, 1.3)
    assert m.scenario.motor_lag == 0.0
    assert [d.kind for d in m.scenario.disturbances] == ["paper_moment", "paper_force"]
    assert m.metrics.t_from == 2.0 and m.metrics.window == (20.0, 40.0)
    assert m.metrics.step_times == (40.0, 80.0)
    assert m.metrics.settle_band == 0.02 and m.metrics.smooth_s == 0.5
    assert m.control_dt == pytest.approx(0.004) and m.plant_dt == pytest.approx(0.001)
    assert m.plant_steps_per_tick == 4


def test_paper_steps_disturbance_is_the_sum_of_paper_force_and_moment() -> None:
    # Given the paper scenario and the two (4.1) models built directly
    m = load_mission(MISSIONS / "paper_steps.toml")
    d = m.build_disturbance()
    f, mom = paper_force(15.0), paper_moment(J0, 10.0, "normalized")
    # When evaluated at a few times / Then the mission's model is their sum
    for t in (0.0, 9.99, 10.0, 12.3, 15.0, 20.1, 55.55, 99.9):
        want = [a + b for a, b in zip(f.value(t), mom.value(t))]
        assert d.value(t) == pytest.approx(want, abs=1e-15)
    # and the checkpoints of docs/design.md §2.3 hold: nothing before 10 s, d_eta(10) ~ (-0.26, -0.15, -0.43) times J0
    assert d.value(9.99) == (0.0,) * 6
    at10 = d.value(10.0)
    assert at10[:3] == (0.0, 0.0, 0.0)
    assert [at10[3 + i] / J0[i] for i in range(3)] == pytest.approx([-0.2598, -0.15, -0.4330], abs=1e-3)
    # F_x = 1 N at 15 s (the sinusoid jumps on at onset), F_y == F_z == 0 there
    assert d.value(15.0)[:3] == pytest.approx((1.0, 0.0, 0.0), abs=1e-12)
    # the moment uses the NOMINAL inertia J0, not the scaled plant inertia
    assert d.value(10.0)[5] == pytest.approx(J0[2] * 0.5 * math.sin(math.pi * 10 / 3 + math.pi / 3))


def test_constant_disturbance_mission_matches_the_observer_check() -> None:
    # Given the closed-loop observer check of docs/design.md §7.3
    m = load_mission(MISSIONS / "constant_disturbance.toml")
    d = m.build_disturbance()
    # Then J = J0, the reference holds (1, 1, 2) from t = 2 s, and there are no step metrics
    assert m.scenario.inertia_scale == 1.0 and m.duration == 30.0
    assert m.reference(2.0)[0] == (1.0, 1.0, 2.0) and m.reference(29.9)[0] == (1.0, 1.0, 2.0)
    assert m.metrics.window == (20.0, 30.0) and m.metrics.step_times == ()
    # When evaluated / Then the moment (rad/s^2 times J0) is on from 10 s and the force (N) from 15 s
    assert d.value(9.99) == (0.0,) * 6
    assert d.value(12.0) == pytest.approx((0, 0, 0, 0.3 * J0[0], -0.3 * J0[1], 0.5 * J0[2]))
    assert d.value(15.0) == pytest.approx((1.0, 0.5, -1.0, 0.3 * J0[0], -0.3 * J0[1], 0.5 * J0[2]))


def test_hover_and_step_z_missions() -> None:
    # Given the two small missions / When loaded
    hover = load_mission(MISSIONS / "hover.toml")
    step_z = load_mission(MISSIONS / "step_z.toml")
    # Then hover holds (0, 0, 1) with no disturbance, and step_z steps z to 2 m at t = 1 s
    assert hover.duration == 10.0 and len(hover.steps) == 1 and hover.scenario.inertia_scale == 1.3
    assert hover.reference(9.99)[0] == (0.0, 0.0, 1.0)
    d = hover.build_disturbance()
    assert isinstance(d, Composite) and d.parts == () and d.value(5.0) == (0.0,) * 6
    assert step_z.reference(0.999)[0] == (0.0, 0.0, 1.0) and step_z.reference(1.0)[0] == (0.0, 0.0, 2.0)
    assert step_z.metrics.t_from == 0.5 and step_z.metrics.window == (6.0, 10.0)
    assert step_z.metrics.step_times == (1.0,) and step_z.scenario.disturbances == ()


# ------------------------------------------------------------------------------------------ behaviour
def test_reference_before_zero_and_between_steps(tmp_path: Path) -> None:
    # Given the base test mission (steps at 0, 2, 5 s; the last with 45 deg yaw)
    m = load_mission(write_mission(tmp_path))
    # When sampled before the start, just before and at each step / Then the active step is returned
    assert m.reference(-1.0)[0] == (0.0, 0.0, 1.0)
    assert m.reference(1.999999)[0] == (0.0, 0.0, 1.0)
    assert m.reference(2.0)[0] == (1.0, 1.0, 2.0)
    assert m.reference(5.0)[2] == pytest.approx(math.pi / 4)
    assert m.reference(1e9)[0] == (0.0, 0.0, 1.0)


def test_optional_fields_and_default_step_times(tmp_path: Path) -> None:
    # Given a mission without metrics.step_times, with velocity / yaw-rate feed-forward on a step,
    # a per-axis inertia scale, explicit rotor speeds and an initial attitude
    path = write_mission(tmp_path, replace=(
        ("inertia_scale = 1.3", "inertia_scale = [1.3, 1.3, 0.7]"),
        ("[initial]\n", "[initial]\neuler_deg = [5.0, -5.0, 90.0]\nrotor_omega = [600.0, 610.0, 620.0, 630.0]\n"),
        ("t = 2.0\n", "t = 2.0\nvel_enu = [0.5, 0.0, 0.0]\nyaw_rate_deg_s = 10.0\n"),
    ))
    # When loaded
    m = load_mission(path)
    # Then defaults are filled in and degrees become radians where the API says rad
    assert m.scenario.inertia_scale == (1.3, 1.3, 0.7)
    assert m.scenario.inertia_scale_xyz == (1.3, 1.3, 0.7)
    assert m.initial.rotor_omega == (600.0, 610.0, 620.0, 630.0)
    assert m.initial.vel_enu == (0.0, 0.0, 0.0) and m.initial.omega_flu == (0.0, 0.0, 0.0)
    assert m.initial.euler_rad == pytest.approx((math.radians(5), math.radians(-5), math.pi / 2))
    assert m.reference(3.0)[1] == (0.5, 0.0, 0.0)
    assert m.reference(3.0)[3] == pytest.approx(math.radians(10.0))
    # step_times defaults to every reference step after t_from (= 1 s): 2 and 5 s
    assert m.metrics.step_times == (2.0, 5.0)
    assert m.metrics.settle_band == 0.02 and m.metrics.smooth_s == 0.5


def test_defaults_without_scenario_and_metrics(tmp_path: Path) -> None:
    # Given a 50 s mission with neither [scenario] nor [metrics]
    path = write_mission(tmp_path, replace=(("duration = 10.0", "duration = 50.0"),),
                         drop=("scenario", "metrics"))
    # When loaded / Then the scenario is nominal and the metric windows default to those of docs/design.md §12
    m = load_mission(path)
    assert m.scenario.inertia_scale == 1.0 and m.scenario.motor_lag == 0.0 and m.scenario.disturbances == ()
    assert m.metrics.t_from == 2.0 and m.metrics.window == (20.0, 40.0)
    assert m.metrics.step_times == (5.0,)  # the step at 2 s is not *after* t_from = 2 s


def test_airframe_path_relative_to_mission_file(tmp_path: Path) -> None:
    # Given a copy of the airframe next to the mission file, with a different mass
    src = (resources.files("fxt_offboard.base") / "airframes" / "paper_quad.toml").read_text(encoding="utf-8")
    (tmp_path / "frames").mkdir()
    (tmp_path / "frames" / "heavy.toml").write_text(src.replace("mass = 0.468", "mass = 0.6"))
    path = write_mission(tmp_path, replace=(('airframe = "paper_quad"', 'airframe = "frames/heavy.toml"'),))
    # When loaded / Then that airframe is used
    assert load_mission(path).airframe.mass == 0.6


def test_disturbance_specs_build_with_units() -> None:
    # Given constant and sinusoid specs in normalized and SI units
    af = load_airframe("paper_quad")
    norm = ConstantSpec(target="moment", value=(1.0, 2.0, 3.0), units="normalized").build(af)
    si = ConstantSpec(target="moment", value=(1.0, 2.0, 3.0)).build(af)
    sin = SinusoidSpec(target="moment", amplitude=(1.0, 0.0, 0.0), freq_hz=(1.0, 1.0, 1.0),
                       offset=(0.0, 0.0, 2.0), onset=1.0, time_base="onset", units="normalized").build(af)
    force = SinusoidSpec(target="force", amplitude=(1.0, 1.0, 1.0), freq_hz=(0.5, 0.5, 0.5)).build(af)
    # When evaluated / Then normalized moments are multiplied by J0 and SI ones are not
    assert norm.value(0.0)[3:] == pytest.approx([J0[0], 2 * J0[1], 3 * J0[2]])
    assert si.value(0.0)[3:] == (1.0, 2.0, 3.0)
    assert sin.value(0.5) == (0.0,) * 6
    assert sin.value(1.25)[3:] == pytest.approx([J0[0], 0.0, 2 * J0[2]])  # tau = 0.25 s: sin(pi/2) = 1
    assert force.value(0.5)[:3] == pytest.approx([1.0, 1.0, 1.0]) and force.value(0.5)[3:] == (0, 0, 0)


def test_literal_paper_moment_and_step_until(tmp_path: Path) -> None:
    # Given a literal (N m) paper moment and a step force that switches off
    path = write_mission(tmp_path, replace=(
        ("onset = 3.0\n", 'onset = 3.0\nmoment_mode = "literal"\n'),
        ("onset = 4.0\n", "onset = 4.0\nuntil = 6.0\n"),
    ))
    d = load_mission(path).build_disturbance()
    # When evaluated / Then the moment is in N m (0.5 N m yaw amplitude) and the force is on for [4, 6)
    assert d.value(3.5)[5] == pytest.approx(0.5 * math.sin(math.pi * 3.5 / 3 + math.pi / 3))
    assert d.value(4.0)[0] == 1.0 and d.value(5.99)[0] == 1.0 and d.value(6.0)[0] == 0.0


def test_mission_is_frozen_and_revalidated_on_replace() -> None:
    # Given a loaded mission
    m = load_mission(MISSIONS / "paper_steps.toml")
    # When mutated / Then it refuses; a replaced copy is validated like a loaded one
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.duration = 5.0  # type: ignore[misc]  # the refused mutation is the point
    with pytest.raises(ConfigError, match=r"mission\.control_rate_hz"):
        dataclasses.replace(m, control_rate_hz=300.0)
    assert isinstance(dataclasses.replace(m, control_rate_hz=500.0), Mission)


# ------------------------------------------------------------------------------------------ malformed files
UNKNOWN_KEYS = [
    ("top", (), "[extra]\nx = 1\n", "extra"),
    ("mission", (('name = "t"', 'name = "t"\nspeed = 1.0'),), "", "mission.speed"),
    ("initial", (("[initial]\n", "[initial]\nbogus = 1\n"),), "", "initial.bogus"),
    ("reference", (("[[reference.step]]\nt = 0.0", "[reference]\nfoo = 1\n\n[[reference.step]]\nt = 0.0"),),
     "", "reference.foo"),
    ("step", (("t = 2.0\n", "t = 2.0\nyaw = 0.0\n"),), "", "reference.step[1].yaw"),
    ("scenario", (("motor_lag = 0.0", "motor_lag = 0.0\nlag = 1.0"),), "", "scenario.lag"),
    ("disturbance", (("onset = 3.0", "onset = 3.0\nphase = 1.0"),), "", "scenario.disturbance[0].phase"),
    ("metrics", (("t_from = 1.0", "t_from = 1.0\nbins = 3"),), "", "metrics.bins"),
]


@pytest.mark.parametrize("replace, extra, key", [c[1:] for c in UNKNOWN_KEYS], ids=[c[0] for c in UNKNOWN_KEYS])
def test_unknown_keys_are_rejected(tmp_path: Path, replace: tuple, extra: str, key: str) -> None:
    # Given a mission with a misspelt / unknown key / When loaded / Then the key is named
    err = expect_error(write_mission(tmp_path, replace=replace, extra=extra), key)
    assert "unknown key" in str(err)


MISSING = [
    ("duration", (("duration = 10.0\n", ""),), (), "mission.duration"),
    ("airframe", (('airframe = "paper_quad"\n', ""),), (), "mission.airframe"),
    ("initial_pos", (("[initial]\npos_enu = [0.0, 0.0, 1.0]\n", "[initial]\n"),), (), "initial.pos_enu"),
    ("step_yaw", (("pos_enu = [1.0, 1.0, 2.0]\nyaw_deg = 0.0\n", "pos_enu = [1.0, 1.0, 2.0]\n"),), (),
     "reference.step[1].yaw_deg"),
    ("step_onset", (("onset = 4.0\n", ""),), (), "scenario.disturbance[1].onset"),
    ("kind", (('kind = "paper_moment"\n', ""),), (), "scenario.disturbance[0].kind"),
    ("mission_table", (), ("mission",), "mission"),
    ("initial_table", (), ("initial",), "initial"),
    ("reference_table", (), ("reference",), "reference"),
]


@pytest.mark.parametrize("replace, drop, key", [c[1:] for c in MISSING], ids=[c[0] for c in MISSING])
def test_missing_required_keys_are_rejected(tmp_path: Path, replace: tuple, drop: tuple, key: str) -> None:
    # Given a mission lacking a required key or table / When loaded / Then the missing key is named
    err = expect_error(write_mission(tmp_path, replace=replace, drop=drop), key)
    assert "missing" in str(err)


BAD_VALUES = [
    # wrong types
    ("duration_str", ("duration = 10.0", 'duration = "10"'), "mission.duration"),
    ("name_int", ('name = "t"', "name = 3"), "mission.name"),
    ("pos_len", ("[initial]\npos_enu = [0.0, 0.0, 1.0]", "[initial]\npos_enu = [0.0, 0.0]"), "initial.pos_enu"),
    ("yaw_str", ("yaw_deg = 45.0", 'yaw_deg = "east"'), "reference.step[2].yaw_deg"),
    ("inertia_str", ("inertia_scale = 1.3", 'inertia_scale = "big"'), "scenario.inertia_scale"),
    ("inertia_bool", ("inertia_scale = 1.3", "inertia_scale = true"), "scenario.inertia_scale"),
    ("inertia_len", ("inertia_scale = 1.3", "inertia_scale = [1.3, 1.3]"), "scenario.inertia_scale"),
    ("mass_scale_zero", ("motor_lag = 0.0", "motor_lag = 0.0\nmass_scale = 0.0"), "scenario.mass_scale"),
    ("mass_scale_str", ("motor_lag = 0.0", 'motor_lag = 0.0\nmass_scale = "heavy"'), "scenario.mass_scale"),
    ("paper_scale_negative", ("onset = 3.0", "onset = 3.0\nscale = -1.0"), "scenario.disturbance[0].scale"),
    ("paper_freq_scale_str", ("onset = 3.0", 'onset = 3.0\nfreq_scale = "x"'), "scenario.disturbance[0].freq_scale"),
    ("value_str", ("value = [1.0, 0.0, 0.0]", 'value = "x"'), "scenario.disturbance[1].value"),
    ("kind_int", ('kind = "paper_moment"', "kind = 3"), "scenario.disturbance[0].kind"),
    ("window_scalar", ("window = [6.0, 10.0]", "window = 6.0"), "metrics.window"),
    ("rotor_len", ("[initial]\n", "[initial]\nrotor_omega = [600.0, 600.0, 600.0]\n"), "initial.rotor_omega"),
    # non-finite numbers
    ("duration_inf", ("duration = 10.0", "duration = inf"), "mission.duration"),
    ("yaw_nan", ("yaw_deg = 45.0", "yaw_deg = nan"), "reference.step[2].yaw_deg"),
    ("pos_nan", ("[initial]\npos_enu = [0.0, 0.0, 1.0]", "[initial]\npos_enu = [nan, 0.0, 1.0]"),
     "initial.pos_enu[0]"),
    ("onset_inf", ("onset = 3.0", "onset = inf"), "scenario.disturbance[0].onset"),
    # out of range
    ("plant_rate_zero", ("plant_rate_hz = 1000.0", "plant_rate_hz = 0.0"), "mission.plant_rate_hz"),
    ("plant_rate_high", ("plant_rate_hz = 1000.0", "plant_rate_hz = 2e5"), "mission.plant_rate_hz"),
    ("control_rate_neg", ("control_rate_hz = 250.0", "control_rate_hz = -250.0"), "mission.control_rate_hz"),
    ("duration_zero", ("duration = 10.0", "duration = 0.0"), "mission.duration"),
    ("duration_high", ("duration = 10.0", "duration = 2e5"), "mission.duration"),
    ("pos_far", ("[initial]\npos_enu = [0.0, 0.0, 1.0]", "[initial]\npos_enu = [2e4, 0.0, 1.0]"),
     "initial.pos_enu[0]"),
    ("step_pos_far", ("pos_enu = [1.0, 1.0, 2.0]", "pos_enu = [1.0, -1e5, 2.0]"), "reference.step[1].pos_enu[1]"),
    ("yaw_big", ("yaw_deg = 45.0", "yaw_deg = 400.0"), "reference.step[2].yaw_deg"),
    ("inertia_zero", ("inertia_scale = 1.3", "inertia_scale = 0.0"), "scenario.inertia_scale"),
    ("inertia_high", ("inertia_scale = 1.3", "inertia_scale = 11.0"), "scenario.inertia_scale"),
    ("inertia_axis", ("inertia_scale = 1.3", "inertia_scale = [1.0, 0.0, 1.0]"), "scenario.inertia_scale[1]"),
    ("lag_neg", ("motor_lag = 0.0", "motor_lag = -0.1"), "scenario.motor_lag"),
    ("lag_high", ("motor_lag = 0.0", "motor_lag = 2.0"), "scenario.motor_lag"),
    ("roll_95", ("[initial]\n", "[initial]\neuler_deg = [95.0, 0.0, 0.0]\n"), "initial.euler_deg"),
    ("rotor_fast", ("[initial]\n", "[initial]\nrotor_omega = [600.0, 600.0, 600.0, 2000.0]\n"),
     "initial.rotor_omega[3]"),
    ("settle_band_zero", ("t_from = 1.0", "t_from = 1.0\nsettle_band = 0.0"), "metrics.settle_band"),
    ("t_from_late", ("t_from = 1.0", "t_from = 20.0"), "metrics.t_from"),
    ("smooth_long", ("t_from = 1.0", "t_from = 1.0\nsmooth_s = 11.0"), "metrics.smooth_s"),
    # reference steps
    ("steps_decreasing", ("t = 5.0", "t = 1.5"), "reference.step[2].t"),
    ("steps_equal", ("t = 5.0", "t = 2.0"), "reference.step[2].t"),
    ("first_not_zero", ("t = 0.0", "t = 0.5"), "reference.step[0].t"),
    ("first_negative", ("t = 0.0", "t = -1.0"), "reference.step[0].t"),
    ("step_at_end", ("t = 5.0", "t = 10.0"), "reference.step[2].t"),
    ("step_beyond", ("t = 5.0", "t = 12.0"), "reference.step[2].t"),
    # rates
    ("control_faster", ("control_rate_hz = 250.0", "control_rate_hz = 2000.0"), "mission.control_rate_hz"),
    ("control_not_dividing", ("control_rate_hz = 250.0", "control_rate_hz = 300.0"), "mission.control_rate_hz"),
    # metric windows
    ("window_past_end", ("window = [6.0, 10.0]", "window = [6.0, 12.0]"), "metrics.window"),
    ("window_reversed", ("window = [6.0, 10.0]", "window = [8.0, 6.0]"), "metrics.window"),
    ("window_negative", ("window = [6.0, 10.0]", "window = [-1.0, 5.0]"), "metrics.window[0]"),
    ("step_time_unknown", ("t_from = 1.0", "t_from = 1.0\nstep_times = [3.0]"), "metrics.step_times[0]"),
    ("step_times_order", ("t_from = 1.0", "t_from = 1.0\nstep_times = [5.0, 2.0]"), "metrics.step_times[1]"),
    # disturbances
    ("until_before_onset", ("onset = 4.0", "onset = 4.0\nuntil = 3.0"), "scenario.disturbance[1].until"),
    ("units_on_force", ("onset = 4.0", 'onset = 4.0\nunits = "normalized"'), "scenario.disturbance[1].units"),
    ("units_unknown", ("onset = 3.0", 'onset = 3.0\nmoment_mode = "si"'), "scenario.disturbance[0].moment_mode"),
    ("time_base", ("onset = 3.0", 'onset = 3.0\ntime_base = "relative"'), "scenario.disturbance[0].time_base"),
    ("target", ('target = "force"', 'target = "torque"'), "scenario.disturbance[1].target"),
    ("onset_after_end", ("onset = 4.0", "onset = 50.0"), "scenario.disturbance[1].onset"),
    # airframe
    ("airframe_unknown", ('airframe = "paper_quad"', 'airframe = "no_such_quad"'), "mission.airframe"),
    ("airframe_missing_file", ('airframe = "paper_quad"', 'airframe = "nowhere.toml"'), "mission.airframe"),
]


@pytest.mark.parametrize("old, new, key", [(c[1][0], c[1][1], c[2]) for c in BAD_VALUES],
                         ids=[c[0] for c in BAD_VALUES])
def test_bad_values_are_rejected(tmp_path: Path, old: str, new: str, key: str) -> None:
    # Given a mission with one wrong value / When loaded / Then a ConfigError names the file and dotted key
    expect_error(write_mission(tmp_path, replace=((old, new),)), key)


def test_unknown_disturbance_kind_lists_the_valid_kinds(tmp_path: Path) -> None:
    # Given a disturbance of an unknown kind
    path = write_mission(tmp_path, replace=(('kind = "paper_moment"', 'kind = "gust"'),))
    # When loaded / Then the error names the key and every valid kind
    err = expect_error(path, "scenario.disturbance[0].kind")
    assert "gust" in str(err)
    for kind in DISTURBANCE_KINDS:
        assert kind in str(err)


def test_reference_without_steps_is_rejected(tmp_path: Path) -> None:
    # Given a [reference] table that is not an array of step tables
    path = write_mission(tmp_path, drop=("reference",), extra="[reference]\nstep = 5\n")
    # When loaded / Then reference.step is named
    expect_error(path, "reference.step")


def test_disturbance_not_an_array_of_tables_is_rejected(tmp_path: Path) -> None:
    # Given a [scenario] whose disturbance key is a number instead of [[scenario.disturbance]] tables
    path = write_mission(tmp_path, drop=("scenario",), extra="[scenario]\ndisturbance = 5\n")
    # When loaded / Then scenario.disturbance is named
    expect_error(path, "scenario.disturbance")


def test_malformed_airframe_file_is_reported_through_the_mission(tmp_path: Path) -> None:
    # Given a mission pointing at an airframe file with a negative mass
    (tmp_path / "bad_quad.toml").write_text('name = "bad"\nmass = -1.0\n')
    path = write_mission(tmp_path, replace=(('airframe = "paper_quad"', 'airframe = "bad_quad.toml"'),))
    # When loaded / Then the mission key and the airframe file's problem are both named
    err = expect_error(path, "mission.airframe")
    assert "bad_quad.toml" in str(err)


def test_syntax_error_and_missing_file(tmp_path: Path) -> None:
    # Given an invalid TOML file and a path that does not exist
    bad = tmp_path / "broken.toml"
    bad.write_text("[mission\nname = 1\n")
    # When loaded / Then each raises a ConfigError naming the file
    with pytest.raises(ConfigError, match=r"broken\.toml"):
        load_mission(bad)
    with pytest.raises(ConfigError, match=r"absent\.toml"):
        load_mission(tmp_path / "absent.toml")


def test_a_rotor_lag_faster_than_half_a_plant_step_is_refused_and_half_a_step_flies():
    # RK4 at h = 1 ms diverges for a first-order lag under h / 2.785: such a lag is refused with the
    # limit named, and the shortest lag accepted (h / 2) flies step_z as ideal rotors do, to 1 mm
    import dataclasses as dc

    import numpy as np

    from fxt_offboard.control.gains import load_profile
    from fxt_offboard.mission import load_mission
    from fxt_offboard.sim.simulate import simulate

    base = load_mission("step_z")
    with pytest.raises(ConfigError, match=r"scenario.motor_lag.*half a plant step \(0.0005 s at 1000 Hz\)"):
        dc.replace(base, scenario=dc.replace(base.scenario, motor_lag=0.0003))
    fast = dc.replace(base, scenario=dc.replace(base.scenario, motor_lag=0.0005))
    prof = load_profile("recommended")
    a, b = simulate(fast, "afxtdobc", prof), simulate(base, "afxtdobc", prof)
    assert np.max(np.abs(a.pos - b.pos)) < 1e-3
