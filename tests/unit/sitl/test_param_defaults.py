"""PX4's defaults of the rate and attitude loops are written once
(fxt_offboard.control.rate_control.PX4_RATE_DEFAULTS, sitl.autopilot.attitude_control.PX4_ATTITUDE_DEFAULTS):
the SITL's parameter table, the laws' default gains and the offboard's model of the autopilot's rate
loop must all come out the same, through their own conversions."""

from __future__ import annotations

import math
import random
import re

import pytest

from fxt_offboard.control.rate_control import PX4_RATE_DEFAULTS, RateGains, default_rate_gains, rate_gains_from_params
from fxt_offboard.offboard.rate_model import RATE_PARAMS, RateLoopGains
from sitl.autopilot.attitude_control import PX4_ATTITUDE_DEFAULTS, AttitudeGains
from sitl.autopilot.param_table import PARAM_SPECS
from sitl.autopilot.parameters import ParamStore, attitude_gains_from, position_gains_from, rate_gains_from
from sitl.autopilot.position_control import PX4_POSITION_DEFAULTS, PositionGains

_RATE_LOOP = re.compile(r"MC_(ROLL|PITCH|YAW)RATE_(P|I|D|FF|K)|MC_(RR|PR|YR)_INT_LIM|IMU_DGYRO_CUTOFF")


def test_the_sitl_table_holds_every_rate_loop_parameter_with_the_laws_default():
    table = {s.name: s.default for s in PARAM_SPECS}
    assert {n for n in table if _RATE_LOOP.fullmatch(n)} == set(PX4_RATE_DEFAULTS) == set(RATE_PARAMS)
    for name, v in {**PX4_RATE_DEFAULTS, **PX4_ATTITUDE_DEFAULTS, **PX4_POSITION_DEFAULTS}.items():
        assert table[name] == v, name


def test_the_sitl_default_parameters_give_the_laws_default_gains():
    # Given the autopilot's parameters as they boot (no airframe file laid over them)
    store = ParamStore()
    # Then the SITL's conversion gives the law's defaults, and so does the offboard's model
    rate = rate_gains_from(store)
    assert rate == default_rate_gains()
    assert RateLoopGains.from_params({}) == RateLoopGains.from_params({n: store[n] for n in RATE_PARAMS})
    assert RateLoopGains.from_params({}) == RateLoopGains(rate.p, rate.i, rate.d, rate.ff, rate.int_lim, rate.d_cutoff)
    # the dataclass' own defaults of the parameters it does not require
    assert RateGains(p=rate.p, i=rate.i, d=rate.d, int_lim=rate.int_lim) == rate
    # and the attitude loop: gains and roll/pitch limits as the dataclass' defaults (its yaw rate
    # limit is the paper airframe's 60 deg/s, not PX4's, see AttitudeGains)
    att, dflt = attitude_gains_from(store), AttitudeGains()
    assert (att.p, att.yaw_weight, att.rate_max[:2]) == (dflt.p, dflt.yaw_weight, dflt.rate_max[:2])
    assert att.rate_max[2] == pytest.approx(math.radians(PX4_ATTITUDE_DEFAULTS["MC_YAWRATE_MAX"]))
    # and the position loop: the gains, the climb and tilt limits as the dataclass' defaults (the
    # horizontal and descent limits and the thrust range are the airframe's, set per airframe)
    pos, pdflt = position_gains_from(store, 10.0), PositionGains()
    for f in ("pos_p", "vel_p", "vel_i", "vel_d", "vel_max_up", "tilt_max"):
        assert getattr(pos, f) == pytest.approx(getattr(pdflt, f)), f


def test_the_sitl_and_the_offboard_read_any_rate_parameters_alike():
    # Given the rate-loop parameters set to values within their ranges
    rng = random.Random(7)
    specs = {s.name: s for s in PARAM_SPECS}
    for _ in range(20):
        values = {n: rng.uniform(specs[n].lo, specs[n].hi) for n in RATE_PARAMS}
        store = ParamStore(values)
        # Then the SITL's loop and the offboard's model of it get the same gains
        assert rate_gains_from(store) == rate_gains_from_params(values)
        g = rate_gains_from(store)
        assert RateLoopGains.from_params(values) == RateLoopGains(g.p, g.i, g.d, g.ff, g.int_lim, g.d_cutoff)
