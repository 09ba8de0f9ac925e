"""Airframe parameters (docs/design.md §2.1), loaded strictly from TOML, and the rotor layout
(docs/design.md §1 item 4), declared once here as :data:`PLUS`.

The rotor layout is the one place a reader finds where the rotors sit and which way they turn.
Everything that turns rotor speeds into a wrench or back takes it from here: the plant's compiled
core (:mod:`fxt_offboard.plant.kernels`) and the controllers' allocation (:mod:`fxt_offboard.control.allocation`)
through :func:`rotor_wrench`, :func:`spin_sum` and the rotor indices below, the rate loop's full-scale
torque (:func:`fxt_offboard.control.rate_control.torque_authority`) from the geometry itself.

The compiled cores implement the "+" form: one opposite pair of rotors on each of the body's x and
y axes, each pair turning one way. Their arithmetic is written with the rotor indices
:data:`ROLL_POS` ... :data:`CCW_B`, compile-time constants derived from :data:`PLUS` at import
(which fails if :data:`PLUS` is not of that form), so the layout's numbering lives only in
:data:`PLUS`; a layout of another form (an "x" quadrotor) would need cores that take the geometry
at run time, and an airframe cannot name one (:data:`LAYOUTS`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from fxt_offboard.base.compiled import jitable
from fxt_offboard.base.config import ConfigError, field, from_table, load_toml

__all__ = ["Airframe", "load_airframe", "airframe_path", "bundled_airframes", "RotorLayout", "PLUS", "LAYOUTS",
           "rotor_wrench", "spin_sum", "ROLL_POS", "ROLL_NEG", "PITCH_POS", "PITCH_NEG", "CW_A", "CW_B", "CCW_A",
           "CCW_B"]


@dataclass(frozen=True)
class RotorLayout:
    """Where the rotors sit and which way they turn, rotor i = 1..n at index i - 1.

    ``arms_xy``: the unit direction of each rotor's arm in the body frame (FLU, x forward, y left),
    the rotor at ``arm_length`` along it, its thrust along +z_b. ``spins``: +1 for a rotor turning
    counter-clockwise seen from above (its angular velocity along +z_b), -1 clockwise. A rotor's
    drag torque on the body opposes its spin: ``-spin rho_bar Om^2`` about z_b.
    """

    name: str
    arms_xy: tuple[tuple[float, float], ...]
    spins: tuple[int, ...]

    def __post_init__(self) -> None:
        if len(self.arms_xy) != len(self.spins) or any(s not in (-1, 1) for s in self.spins):
            raise ValueError("one arm direction and one spin (+1 or -1) per rotor")
        if any(abs(math.hypot(x, y) - 1.0) > 1e-12 for x, y in self.arms_xy):
            raise ValueError("arm directions must be unit vectors")

    def wrench_coefficients(self, arm_length: float, thrust_coeff: float, drag_coeff: float
                            ) -> tuple[tuple[float, float, float, float], ...]:
        """Per rotor, its (T [N], tau_x, tau_y, tau_z [N m]) per unit Om^2 [(rad/s)^2]: thrust
        ``rho``, the moment of that thrust ``l rho (y, -x)`` and the drag torque ``-spin rho_bar``
        ((2.3) and (2.5) of the paper for :data:`PLUS`)."""
        lr = arm_length * thrust_coeff
        return tuple((thrust_coeff, lr * y, -(lr * x), -s * drag_coeff) for (x, y), s in zip(self.arms_xy, self.spins))


PLUS = RotorLayout("plus", arms_xy=((1.0, 0.0), (0.0, -1.0), (-1.0, 0.0), (0.0, 1.0)), spins=(-1, 1, -1, 1))
"""The "+" quadrotor of docs/design.md §1 item 4: rotor 1 on +x_b (front), 2 on -y_b (right), 3 on
-x_b (back), 4 on +y_b (left); 1 and 3 turn clockwise seen from above, 2 and 4 counter-clockwise.
The layout of every bundled airframe (``layout = "plus"``, the default)."""

LAYOUTS: dict[str, RotorLayout] = {PLUS.name: PLUS}
"""The layouts an airframe may name: the ones the compiled cores implement (module docstring)."""


def _plus_indices(lay: RotorLayout) -> tuple[int, ...]:
    """The rotor indices of the "+" form: (+y_b, -y_b, -x_b, +x_b) arms, then the clockwise and
    counter-clockwise rotors in index order; ValueError for a layout of another form."""
    def at(x: float, y: float) -> int:
        hits = [i for i, a in enumerate(lay.arms_xy) if a == (x, y)]
        if len(hits) != 1:
            raise ValueError(f"layout {lay.name!r}: not a '+' quadrotor (one rotor on each of +-x_b, +-y_b)")
        return hits[0]
    arms = (at(0.0, 1.0), at(0.0, -1.0), at(-1.0, 0.0), at(1.0, 0.0))
    cw = [i for i, s in enumerate(lay.spins) if s < 0]
    ccw = [i for i, s in enumerate(lay.spins) if s > 0]
    if len(lay.spins) != 4 or len(cw) != 2 or lay.spins[arms[0]] != lay.spins[arms[1]] \
            or lay.spins[arms[2]] != lay.spins[arms[3]]:
        raise ValueError(f"layout {lay.name!r}: each opposite pair must turn one way, the pairs opposite ways")
    return (*arms, *cw, *ccw)


# the rotor indices the compiled cores are written with, derived from PLUS: the rotor whose thrust
# gives +tau_x (on +y_b) and -tau_x (on -y_b), +tau_y (on -x_b) and -tau_y (on +x_b); the clockwise
# rotors A, B (drag torque +tau_z) and the counter-clockwise ones (-tau_z), each pair in index order
ROLL_POS, ROLL_NEG, PITCH_POS, PITCH_NEG, CW_A, CW_B, CCW_A, CCW_B = _plus_indices(PLUS)


@jitable
def rotor_wrench(lr: float, rho: float, rho_bar: float, q0: float, q1: float, q2: float,
                 q3: float) -> tuple[float, float, float, float]:
    """Thrust [N] and body torques [N m] of the squared rotor speeds ``q_i = Om_i^2`` [(rad/s)^2] in
    the layout :data:`PLUS`, (2.3) and (2.5): ``T = rho sum q_i``, ``tau_x = l rho (q_roll+ - q_roll-)``,
    ``tau_y = l rho (q_pitch+ - q_pitch-)``, ``tau_z = rho_bar (q_cw - q_ccw + q_cw' - q_ccw')``;
    ``lr = l rho``. The one implementation: the plant and the allocation both call it. The order of
    the floating-point operations is part of every recorded flight: keep it when editing."""
    q = (q0, q1, q2, q3)
    return (rho * (q0 + q1 + q2 + q3), lr * (q[ROLL_POS] - q[ROLL_NEG]), lr * (q[PITCH_POS] - q[PITCH_NEG]),
            rho_bar * (q[CW_A] - q[CCW_A] + q[CW_B] - q[CCW_B]))


@jitable
def spin_sum(o0: float, o1: float, o2: float, o3: float) -> float:
    """``Om_r = sum_i spin_i Om_i`` [rad/s] of the layout :data:`PLUS` (``-Om1 + Om2 - Om3 + Om4``):
    the rotors' angular momentum is ``Jr Om_r e3`` (the gyroscopic term, docs/design.md §1 item 4)."""
    o = (o0, o1, o2, o3)
    return -o[CW_A] + o[CCW_A] - o[CW_B] + o[CCW_B]


@dataclass(frozen=True)
class Airframe:
    """Rigid quadrotor; ``layout`` names its rotor layout (:data:`LAYOUTS`; :data:`PLUS`, docs/design.md §1 item 4)."""

    name: str = field(doc="airframe name")
    mass: float = field(unit="kg", gt=0.0, max=100.0)
    arm_length: float = field(unit="m", gt=0.0, max=5.0)
    inertia: tuple[float, float, float] = field(unit="kg m^2", gt=0.0, max=100.0)
    rotor_inertia: float = field(unit="kg m^2", min=0.0, max=1.0)
    thrust_coeff: float = field(unit="N s^2", gt=0.0, max=1.0)
    drag_coeff: float = field(unit="N m s^2", gt=0.0, max=1.0)
    omega_min: float = field(0.0, unit="rad/s", min=0.0)
    omega_max: float = field(1000.0, unit="rad/s", gt=0.0, max=1e5)
    gravity: float = field(9.81, unit="m/s^2", gt=0.0, max=100.0)
    linear_drag: tuple[float, float, float] = field((0.0, 0.0, 0.0), unit="N/(m/s), body x y z", min=0.0,
                                                    max=100.0, doc="F_b = -linear_drag * v_b (0: no drag)")
    layout: str = field(PLUS.name, choices=tuple(LAYOUTS), doc="rotor layout (fxt_offboard.base.airframe.LAYOUTS)")

    def __post_init__(self) -> None:
        if self.layout not in LAYOUTS:
            raise ValueError(f"layout one of {list(LAYOUTS)}, got {self.layout!r}")
        if self.omega_max <= self.omega_min:
            raise ValueError("omega_max > omega_min")
        if 4.0 * self.thrust_coeff * self.omega_max**2 <= self.mass * self.gravity:
            raise ValueError("omega_max high enough to hover (4 rho omega_max^2 > m g)")

    @property
    def rotor_layout(self) -> RotorLayout:
        """Where the rotors sit and which way they turn."""
        return LAYOUTS[self.layout]

    @property
    def hover_omega(self) -> float:
        """Rotor speed that balances gravity, sqrt(m g / (4 rho)) [rad/s]."""
        return math.sqrt(self.mass * self.gravity / (4.0 * self.thrust_coeff))

    @property
    def thrust_max(self) -> float:
        """Total thrust with all rotors at omega_max [N]."""
        return 4.0 * self.thrust_coeff * self.omega_max**2


def bundled_airframes() -> list[str]:
    """Names of the airframes shipped with the package."""
    d = resources.files("fxt_offboard.base") / "airframes"
    return sorted(p.name[:-5] for p in d.iterdir() if p.name.endswith(".toml"))


def airframe_path(name_or_path: str | os.PathLike[str], base_dir: Path | None = None) -> Path:
    """The file behind a bundled airframe name (``paper_quad``) or a TOML path; relative paths are
    resolved against ``base_dir`` (the mission file's folder) first."""
    s = str(name_or_path)
    if not s.endswith(".toml"):
        if s not in bundled_airframes():
            raise ConfigError("", "airframe", f"a bundled airframe {bundled_airframes()} or a .toml path", s)
        return Path(str(resources.files("fxt_offboard.base") / "airframes" / f"{s}.toml"))
    path = Path(s)
    if not path.is_absolute() and base_dir is not None and (base_dir / path).exists():
        path = base_dir / path
    return path


def load_airframe(name_or_path: str | os.PathLike[str], base_dir: Path | None = None) -> Airframe:
    """Load a bundled airframe by name (``paper_quad``) or a TOML file by path (:func:`airframe_path`)."""
    path = airframe_path(name_or_path, base_dir)
    return from_table(Airframe, load_toml(path), str(path))
