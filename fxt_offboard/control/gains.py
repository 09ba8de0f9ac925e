"""Gain profiles (docs/design.md §10): frozen dataclasses loaded strictly from TOML.

Two profiles ship as data files next to this module: ``paper`` (Table 1 literally on both loops,
profile P of docs/design.md §10.2) and ``recommended`` (profile R, the default). Every controller switch
of docs/design.md §16 is a key of the profile; plant-side switches (moment_mode, J_scale) belong to the
mission's scenario instead, since the offboard side never knows the plant.

Per-axis gains are arrays of three (x, y, z for the position loop; roll, pitch, yaw for the
attitude loop). Fixed-time gains are plain numbers applied to SI values (docs/design.md §0). "Dn" is
deviation Dn of docs/design.md §15.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from fxt_offboard.base.config import field, from_table, load_toml, not_found

__all__ = [
    "Profile",
    "CommonGains",
    "FxtLoopGains",
    "LinearLoopGains",
    "ObserverGains",
    "FtbcGains",
    "EsoGains",
    "load_profile",
    "profile_path",
    "bundled_profiles",
]

V3 = tuple[float, float, float]


@dataclass(frozen=True)
class CommonGains:
    """Switches shared by all controllers (docs/design.md §4, §5, §6, §7.5, §11, §16)."""

    p: int = field(3, doc="numerator of the sub-linear exponent a = p/q", min=1, max=99)
    q: int = field(5, doc="denominator of a = p/q; q > p (deviation D1)", min=2, max=99)
    prefilter_wf: float = field(20.0, unit="rad/s", doc="attitude prefilter bandwidth; 0 = none (etad_filter)",
                                min=0.0, max=1000.0)
    use_psi_meas: bool = field(True, doc="(3.41) with measured psi (true) or psi_d (paper)")
    coriolis: bool = field(True, doc="add Cn in (3.60) (deviation D8)")
    gyro_comp: bool = field(True, doc="rotor gyroscopic compensation in tau_b (docs/design.md §6.4)")
    airmode: bool = field(False, doc="allocation keeps roll and pitch torque by moving the collective thrust, "
                                     "as PX4's MC_AIRMODE (docs/design.md §8)")
    filt_disc: str = field("clamp", doc="command-filter discretization", choices=("clamp", "euler"))
    q_tau: float = field(0.0, unit="s", doc="Q-filter on position estimates (AFxTDOBC, ESOBC); 0 = off",
                         min=0.0, max=100.0)
    fz_min_g: float = field(0.3, doc="minimum vertical specific force, fraction of g", gt=0.0, max=1.0)
    tilt_max: float = field(0.6, unit="rad", doc="maximum commanded tilt", gt=0.0, lt=1.5)
    observer_rotors: str = field("commanded", doc="rotor speeds of the observers' model: the applied command or "
                                                  "the measured speeds (docs/design.md §16)",
                                 choices=("commanded", "measured"))

    def __post_init__(self) -> None:
        if not self.q > self.p:
            raise ValueError("q > p (sub-linear exponent p/q < 1, docs/design.md, deviation D1)")


@dataclass(frozen=True)
class FxtLoopGains:
    """One loop of AFxTDOBC: step 1 ``K1 sig_d^a + B1 sig^b``, step 2 ``K2 sig_d^a + B2 sig^b``, filter sigma."""

    k1: V3 = field(unit="SI", min=0.0, max=1e4)
    b1: V3 = field(unit="SI", min=0.0, max=1e4)
    k2: V3 = field(unit="SI", min=0.0, max=1e4)
    b2: V3 = field(unit="SI", min=0.0, max=1e4)
    sigma: V3 = field(unit="s", gt=0.0, max=100.0)
    delta: float = field(0.0, unit="m or rad (and per s)", doc="linear zone of sig^a; 0 = exact", min=0.0, max=10.0)
    v_max: float = field(0.0, unit="m/s", doc="saturation-aware position law (docs/design.md §4.2): the largest "
                                              "virtual speed; 0 = the paper's law", min=0.0, max=100.0)
    a_brake: float = field(0.0, unit="m/s^2", doc="saturation-aware position law: the braking acceleration the "
                                                   "virtual speed allows, sqrt(2 a_brake |e1|); 0 = none",
                           min=0.0, max=100.0)
    t_shape: float = field(0.0, unit="s", doc="prescribed-time reference (docs/design.md §4.2): a new position "
                                              "target is approached along a minimum-jerk path of at least this "
                                              "duration (longer where v_max or a_brake demand it); 0 = the "
                                              "reference as given", min=0.0, max=60.0)


@dataclass(frozen=True)
class LinearLoopGains:
    """One loop of BC / ESOBC / FTBC: step gains a1, a2 (Table 1's baseline a1, a2), filter sigma."""

    a1: V3 = field(unit="1/s", min=0.0, max=1e4)
    a2: V3 = field(unit="1/s", min=0.0, max=1e4)
    sigma: V3 = field(unit="s", gt=0.0, max=100.0)


@dataclass(frozen=True)
class ObserverGains:
    """AFxTDO gains (docs/design.md §7.2): kappa1, kappa2, r0 and smoothing eps; optional explicit overrides."""

    kappa1: float = field(gt=0.0, max=1e4)
    kappa2: float = field(gt=0.0, max=1e4)
    r0: float = field(gt=0.0, max=1e6)
    eps: float = field(0.01, unit="m/s or rad/s", doc="tanh smoothing of sign; 0 = exact", min=0.0, max=10.0)
    formula: str = field("fixed", choices=("fixed", "paper"))
    l1: float | None = field(None, doc="override L1", gt=0.0)
    l2: float | None = field(None, doc="override L2", gt=0.0)
    r1: float | None = field(None, doc="override r1", gt=0.0)


@dataclass(frozen=True)
class FtbcGains:
    alpha: float = field(0.6, doc="finite-time exponent", gt=0.0, lt=1.0)
    delta_pos: float = field(0.0, unit="m, m/s", min=0.0, max=10.0)
    delta_att: float = field(0.0, unit="rad, rad/s", min=0.0, max=10.0)


@dataclass(frozen=True)
class EsoGains:
    mode: str = field("bandwidth", choices=("bandwidth", "poles", "literal"))
    w_o_pos: float = field(10.0, unit="rad/s", gt=0.0, max=1e4)
    w_o_att: float = field(10.0, unit="rad/s", gt=0.0, max=1e4)
    poles: V3 = field((2.0, 5.0, 10.0), unit="rad/s", gt=0.0, max=1e4)
    literal: V3 = field((2.0, 5.0, 10.0), doc="Table 1 (beta1, beta2, beta3)", gt=0.0, max=1e9)


@dataclass(frozen=True)
class AfxtdobcGains:
    position: FxtLoopGains
    attitude: FxtLoopGains
    observer_trans: ObserverGains
    observer_rot: ObserverGains


@dataclass(frozen=True)
class BaselineGains:
    position: LinearLoopGains
    attitude: LinearLoopGains


@dataclass(frozen=True)
class Profile:
    name: str
    description: str = ""
    common: CommonGains = CommonGains()
    afxtdobc: AfxtdobcGains | None = None
    baseline: BaselineGains | None = None
    ftbc: FtbcGains = FtbcGains()
    esobc: EsoGains = EsoGains()

    def __post_init__(self) -> None:
        if self.afxtdobc is None or self.baseline is None:
            raise ValueError("tables [afxtdobc.*] and [baseline.*] are required")

    @property
    def a(self) -> float:
        return self.common.p / self.common.q

    @property
    def b(self) -> float:
        return self.common.q / self.common.p


def bundled_profiles() -> list[str]:
    d = resources.files("fxt_offboard.control") / "profiles"
    return sorted(p.name[:-5] for p in d.iterdir() if p.name.endswith(".toml"))


def profile_path(name_or_path: str | os.PathLike[str]) -> Path:
    """The file behind a bundled profile name (``paper``, ``recommended``) or a TOML path."""
    s = str(name_or_path)
    if s.endswith(".toml"):
        return Path(s)
    if s in bundled_profiles():
        return Path(str(resources.files("fxt_offboard.control") / "profiles" / f"{s}.toml"))
    raise not_found("profile", s, bundled_profiles())


def load_profile(name_or_path: str | os.PathLike[str]) -> Profile:
    """A bundled profile by name (``paper``, ``recommended``) or a TOML file by path."""
    path = profile_path(name_or_path)
    return from_table(Profile, load_toml(path), str(path))
