"""Controllers of one's own (fxt_offboard.control.registry): found by entry point, module:attr and
file.py:attr wherever a controller name is accepted, and given the interface the simulator, the
offboard and the rerun read."""

from __future__ import annotations

import math
import sys
from importlib import metadata

import pytest

from fxt_offboard.control import registry
from fxt_offboard.control.controllers import CONTROLLERS, ControllerStatus, Reference, VehicleState, make_controller
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mission import load_mission
from fxt_offboard.sim.simulate import simulate

STEP_Z = load_mission("step_z")
PROFILE = load_profile("recommended")
AF = STEP_Z.airframe

HOLD = '''
from fxt_offboard.control.controllers import Command


class Hold:
    """Hover thrust, no torque: the least a controller can be (no name, no reset, no status)."""

    def __init__(self, airframe, profile):
        self.w = airframe.hover_omega
        self.thrust = airframe.mass * airframe.gravity
        self.calls = 0

    def step(self, t, state, ref, dt):
        self.calls += 1
        w = self.w * (float("nan") if state.pos[2] > 50.0 else 1.0)  # a bad command far up
        return Command(self.thrust, (0.0, 0.0, 0.0), (w, w, w, w), (0.0, 0.0, 0.0), self.thrust, False, True)
'''


@pytest.fixture
def hold_file(tmp_path, monkeypatch):
    path = tmp_path / "hold_ctrl.py"
    path.write_text(HOLD)
    monkeypatch.chdir(tmp_path)
    return path


def _state(z: float = 1.0, x: float = 0.0) -> VehicleState:
    return VehicleState((x, 0.0, z), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


REF = Reference((0.0, 0.0, 1.0))


def test_a_file_spec_builds_a_controller_with_the_whole_interface(hold_file):
    # Given a controller class in a file, with nothing but __init__(airframe, profile) and step()
    # When it is named as file.py:Class
    ctrl = make_controller("hold_ctrl.py:Hold", AF, PROFILE)
    # Then it has what the simulator, the offboard and the rerun read
    assert ctrl.name == "hold" and ctrl.profile is PROFILE and ctrl.t_ob_bound is None
    assert ctrl.invalid_ticks == 0 and isinstance(ctrl.status, ControllerStatus)
    assert all(math.isnan(v) for v in ctrl.status.d_hat_trans)
    ctrl.reset()
    cmd = ctrl.step(0.0, _state(), REF, 0.004)
    assert cmd.valid and cmd.rotor == (AF.hover_omega,) * 4


def test_the_nan_policy_holds_around_a_controller_of_ones_own(hold_file):
    # Given a controller of one's own
    ctrl = make_controller("hold_ctrl.py:Hold", AF, PROFILE)
    # When its input is not finite before any valid command: hover, flagged invalid, not handed on
    first = ctrl.step(0.0, _state(x=math.nan), REF, 0.004)
    assert not first.valid and first.rotor == (AF.hover_omega,) * 4 and first.thrust == AF.mass * AF.gravity
    assert ctrl.inner.calls == 0
    # and after a valid one, a non-finite command of its own repeats the last valid command
    good = ctrl.step(0.004, _state(), REF, 0.004)
    bad = ctrl.step(0.008, _state(z=60.0), REF, 0.004)
    assert not bad.valid and bad.rotor == good.rotor
    assert ctrl.invalid_ticks == 2


def test_a_module_spec_and_an_entry_point_find_the_same_controller(hold_file, monkeypatch):
    # Given the same file importable as a module and announced as an entry point named "hold"
    monkeypatch.syspath_prepend(str(hold_file.parent))
    ep = metadata.EntryPoint(name="hold", value="hold_ctrl:Hold", group=registry.ENTRY_POINT_GROUP)
    monkeypatch.setattr(registry.metadata, "entry_points",
                        lambda group: [ep] if group == registry.ENTRY_POINT_GROUP else [])
    # Then both names build it, and the entry point's name is a --controller name like the built-ins
    for name in ("hold_ctrl:Hold", "hold"):
        assert type(make_controller(name, AF, PROFILE).inner).__name__ == "Hold"
    assert registry.controller_names("bc,hold", CONTROLLERS) == ["bc", "hold"]
    assert "hold" in registry.registered_controllers()
    sys.modules.pop("hold_ctrl", None)


def test_controller_names_keep_specs_as_written(hold_file):
    # Given a list mixing built-ins (any case) and a spec with capitals
    names = registry.controller_names(" AFxTDOBC, hold_ctrl.py:Hold ", CONTROLLERS)
    # Then built-ins are lower-cased, the spec kept as written, and "all" is the four built-ins
    assert names == ["afxtdobc", "hold_ctrl.py:Hold"]
    assert registry.controller_names("all", CONTROLLERS) == list(CONTROLLERS)


@pytest.mark.parametrize("name, says", [
    ("pid", "afxtdobc, esobc, ftbc, bc, module:attr"),
    ("missing_file.py:PD", "does not exist"),
    ("no_such_module_xyz:PD", "cannot import"),
    ("hold_ctrl.py:Nothing", "no callable 'Nothing'"),
])
def test_unknown_names_fail_with_what_there_is(hold_file, name, says):
    with pytest.raises(ValueError, match=says):
        make_controller(name, AF, PROFILE)
    with pytest.raises(ValueError, match=says):
        registry.controller_names(name, CONTROLLERS)


def test_a_factory_without_step_is_refused(tmp_path, monkeypatch):
    (tmp_path / "nostep.py").write_text("class N:\n    def __init__(self, airframe, profile):\n        pass\n")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match="no step"):
        make_controller("nostep.py:N", AF, PROFILE)


def test_the_simulator_flies_a_controller_of_ones_own_by_name(hold_file):
    # Given the hold controller and the step_z mission (hover at 1 m, step to 2 m at 0.5 s)
    # When the in-process simulator is given its name
    flog = simulate(STEP_Z, "hold_ctrl.py:Hold", PROFILE)
    # Then it flies the whole mission: hover thrust keeps the vehicle at 1 m (it never steps up)
    assert flog.meta.controller == "hold" and len(flog) == round(STEP_Z.duration / STEP_Z.control_dt)
    assert abs(flog.pos[-1, 2] - 1.0) < 0.05
    assert flog.meta.extra["invalid_ticks"] == 0
