"""The rotor layout is declared once (fxt_offboard.base.airframe.PLUS, docs/design.md §1 item 4) and
every user agrees with it, rotor by rotor: the plant's compiled core (torques and gyroscopic term),
the allocation (its wrench and its inverse) and the rate loop's full-scale torque."""

from __future__ import annotations

import dataclasses
import math
from importlib import resources

import numpy as np
import pytest

from fxt_offboard.base import airframe as A
from fxt_offboard.base.airframe import PLUS, RotorLayout, load_airframe
from fxt_offboard.base.config import ConfigError
from fxt_offboard.control.allocation import Allocator, wrench
from fxt_offboard.control.rate_control import torque_authority
from fxt_offboard.plant.dynamics import QuadrotorPlant

ROTORS = range(len(PLUS.spins))


@pytest.fixture(params=["paper_quad", "px4_quad"])
def af(request):
    return load_airframe(request.param)


def _declared(af, i: int, w: float) -> tuple[float, float, float, float]:
    """(T, tau_x, tau_y, tau_z) of rotor i alone at w, from the declaration's geometry: thrust
    rho w^2 along +z_b at l (x, y, 0), so tau = l rho w^2 (y, -x); drag torque -spin rho_bar w^2."""
    (x, y), s = PLUS.arms_xy[i], PLUS.spins[i]
    f = af.thrust_coeff * w * w
    return (f, af.arm_length * y * f, -af.arm_length * x * f, -s * af.drag_coeff * w * w)


def _alone(i: int, w: float) -> list[float]:
    return [w if k == i else 0.0 for k in ROTORS]


def test_every_bundled_airframe_flies_the_declared_layout(af):
    assert af.layout == "plus" and af.rotor_layout is PLUS


def test_the_declaration_is_the_plus_quadrotor_of_the_design_notes():
    # rotor 1 front (+x_b), 2 right (-y_b), 3 back (-x_b), 4 left (+y_b); 1 and 3 clockwise from above
    assert PLUS.arms_xy == ((1.0, 0.0), (0.0, -1.0), (-1.0, 0.0), (0.0, 1.0))
    assert PLUS.spins == (-1, 1, -1, 1)


@pytest.mark.parametrize("i", ROTORS)
def test_the_plant_torques_of_each_rotor_alone_are_the_declared_ones(af, i):
    # Given one rotor spinning, the others stopped, and a plant at rest (no gyroscopic coupling)
    plant = QuadrotorPlant(af)
    w = 0.6 * af.omega_max
    want = _declared(af, i, w)
    # Then the compiled core's wrench (through the angular accelerations) is the declaration's
    xd = plant.derivatives(0.0, plant.initial_state(rotor_omega=(0.0,) * 4), _alone(i, w))
    tau = [xd[10 + k] * plant.inertia[k] for k in range(3)]
    np.testing.assert_allclose(tau, want[1:], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(plant.thrust_torque(_alone(i, w)), want, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("i", ROTORS)
def test_the_plant_gyroscopic_term_follows_the_declared_spin(af, i):
    # Given a rolling and pitching body and one rotor alone, with and without rotor inertia
    w = 0.6 * af.omega_max
    p, q = 0.7, -0.4
    x = QuadrotorPlant(af).initial_state(omega_flu=(p, q, 0.0), rotor_omega=(0.0,) * 4)
    with_jr = QuadrotorPlant(af).derivatives(0.0, x, _alone(i, w))
    no_jr = QuadrotorPlant(dataclasses.replace(af, rotor_inertia=0.0)).derivatives(0.0, x, _alone(i, w))
    # Then the difference is -Jr Om_r (w x e3) / J with Om_r = spin_i w (the rotor's angular velocity on z_b)
    h = af.rotor_inertia * PLUS.spins[i] * w
    assert with_jr[10] - no_jr[10] == pytest.approx(-h * q / af.inertia[0], rel=1e-9)
    assert with_jr[11] - no_jr[11] == pytest.approx(h * p / af.inertia[1], rel=1e-9)
    assert A.spin_sum(*_alone(i, w)) == PLUS.spins[i] * w


@pytest.mark.parametrize("i", ROTORS)
def test_the_allocation_wrench_of_each_rotor_alone_is_the_declared_one(af, i):
    w = 0.6 * af.omega_max
    q = [v * v for v in _alone(i, w)]
    got = wrench(af.arm_length, af.thrust_coeff, af.drag_coeff, *q)
    np.testing.assert_allclose(got, _declared(af, i, w), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("i", ROTORS)
def test_the_allocation_inverse_gives_back_the_rotor_that_made_the_wrench(af, i):
    # Given hover plus extra speed on rotor i alone, its wrench from the declaration
    base = af.hover_omega ** 2
    extra = 0.2 * base
    want = [base + (extra if k == i else 0.0) for k in ROTORS]
    tot = [0.0, 0.0, 0.0, 0.0]
    for k in ROTORS:
        for j, v in enumerate(_declared(af, k, math.sqrt(want[k]))):
            tot[j] += v
    # When it is allocated
    al = Allocator(af.arm_length, af.thrust_coeff, af.drag_coeff, af.omega_min, af.omega_max).allocate(*tot)
    # Then the rotor speeds are the ones that made it, unsaturated
    assert not al.saturated
    np.testing.assert_allclose([o * o for o in al.omega], want, rtol=1e-9)


def test_the_rate_loop_full_scale_torque_is_what_the_plant_makes_with_the_axis_rotors(af):
    # For each axis: the rotors the declaration says push it positive at omega_max, the rest stopped
    plant = QuadrotorPlant(af)
    tmax = torque_authority(af.arm_length, af.thrust_coeff, af.drag_coeff, af.omega_max)
    for k in range(3):
        push = [i for i in ROTORS if _declared(af, i, 1.0)[1 + k] > 0.0]
        assert len(push) == (2 if k == 2 else 1)
        u = [af.omega_max if i in push else 0.0 for i in ROTORS]
        assert plant.thrust_torque(u)[1 + k] == pytest.approx(tmax[k], rel=1e-12)
        # and the opposite rotors make the same torque the other way
        u = [af.omega_max if (i not in push and _declared(af, i, 1.0)[1 + k] < 0.0) else 0.0 for i in ROTORS]
        assert plant.thrust_torque(u)[1 + k] == pytest.approx(-tmax[k], rel=1e-12)


def test_a_layout_of_another_form_is_refused_by_the_cores_index_derivation():
    r = math.sqrt(0.5)
    x_quad = RotorLayout("x", ((r, -r), (-r, -r), (-r, r), (r, r)), (-1, 1, -1, 1))
    with pytest.raises(ValueError, match="not a '\\+' quadrotor"):
        A._plus_indices(x_quad)
    same_spin_pairs = RotorLayout("odd", PLUS.arms_xy, (-1, -1, 1, 1))
    with pytest.raises(ValueError, match="each opposite pair"):
        A._plus_indices(same_spin_pairs)
    with pytest.raises(ValueError, match="unit vectors"):
        RotorLayout("bad", ((2.0, 0.0),), (1,))


def test_an_unknown_layout_in_an_airframe_file_is_refused_in_one_line(tmp_path):
    src = (resources.files("fxt_offboard.base") / "airframes" / "paper_quad.toml").read_text()
    path = tmp_path / "x_quad.toml"
    path.write_text(src.replace('layout = "plus"', 'layout = "x"'))
    with pytest.raises(ConfigError) as e:
        load_airframe(path)
    assert "layout" in str(e.value) and "plus" in str(e.value) and "\n" not in str(e.value)
    # without the key the layout is the "+" one
    path.write_text(src.replace('layout = "plus"', ""))
    assert load_airframe(path).rotor_layout is PLUS
