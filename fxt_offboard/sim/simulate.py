"""In-process closed loop (no MAVLink): a controller flying the SITL plant through a mission.

The plant advances by fixed-step RK4 at the mission's plant rate with the rotor command held over
each controller period; the controller runs at the control rate. One :class:`FlightLog` row per
controller tick, including the true lumped disturbances the observers try to estimate
(docs/design.md §13: plant derivative minus the observer's known model).

The four built-in controllers fly entirely compiled (:func:`fxt_offboard.sim.engine.fly_ticks`);
any other controller object is stepped from Python between the same compiled measurement and
record-and-advance halves (``engine="stepwise"`` forces that path for a built-in one: it gives the
same numbers, bit for bit, and is what the tests compare against).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fxt_offboard.base.config import ConfigError
from fxt_offboard.base.memory import available_bytes, gib
from fxt_offboard.control import cascade as C
from fxt_offboard.control.controllers import (
    CascadeController,
    ControllerStatus,
    Reference,
    VehicleState,
    make_controller,
)
from fxt_offboard.control.gains import Profile
from fxt_offboard.mission import Mission
from fxt_offboard.mission.scenario import SensorNoise, build_plant, delay_ticks, disturbance_onsets, initial_plant_state
from fxt_offboard.sim import engine as E
from fxt_offboard.sim.flightlog import FlightLog, FlightMeta
from fxt_offboard.sim.warm import ready

__all__ = ["simulate", "FLIGHT_CORES", "STEPWISE_CORES", "ProgressFn", "FlightArrays", "flight_arrays",
           "flight_meta", "flight_bytes", "check_flight_memory", "ENGINES"]

log = logging.getLogger(__name__)

ProgressFn = Callable[[float], None]
ENGINES = ("auto", "compiled", "stepwise")

#: the compiled cores a flight of a built-in controller runs (the cascade, and the loop that links
#: it with the plant and the log), and those around a controller stepped from Python
FLIGHT_CORES = (C.cascade_step, E.fly_ticks)
STEPWISE_CORES = (E.measure_tick, E.record_tick)


@dataclass(frozen=True)
class FlightArrays:
    """A mission as the compiled loops read it: plant parameters and disturbance table
    (:mod:`fxt_offboard.plant.kernels`), initial state, reference table, periods and tick count, the
    measurement noise of every tick (``noisy``) and the delay in ticks."""

    pp: np.ndarray
    dist: np.ndarray
    x0: np.ndarray
    ref_t: np.ndarray
    ref_v: np.ndarray
    dt: float
    h: float
    sub: int
    n_ticks: int
    noise: np.ndarray
    noisy: bool
    delay: int

    def history(self) -> np.ndarray:
        """A fresh buffer of the last ``delay + 1`` states for the measurement half."""
        return np.zeros((self.delay + 1, len(self.x0)))


def flight_bytes(mission: Mission) -> int:
    """The memory one flight of ``mission`` takes [bytes]: its log rows, the flight log made of them
    (a copy) and, with sensor noise, the noise drawn for every tick (measured: 880 B per tick)."""
    n_ticks = int(round(mission.duration / mission.control_dt))
    noisy = SensorNoise(mission.scenario.sensors).active
    return 8 * n_ticks * (2 * E.LOG_WIDTH + (12 if noisy else 0))


def check_flight_memory(mission: Mission, flights: int = 1) -> None:
    """Refuse, in one ConfigError naming the mission's duration, ``flights`` flights of ``mission``
    that need more memory than the machine has available (:func:`flight_bytes`)."""
    need, avail = flights * flight_bytes(mission), available_bytes()
    if avail is not None and need > avail:
        what = f"{flights} flights" if flights > 1 else "a flight"
        raise ConfigError(mission.source, "mission.duration",
                          f"{what} that {'fit' if flights > 1 else 'fits'} in the memory available ({gib(avail)})",
                          f"{mission.duration:g} s at {mission.control_rate_hz:g} Hz: {gib(need)}")


def flight_arrays(mission: Mission) -> FlightArrays:
    """The arrays of a mission's truth model and reference (the plant of :func:`build_plant`); the
    callers that allocate its log check the memory first (:func:`check_flight_memory`)."""
    plant = build_plant(mission)
    ref_t, ref_v = mission.reference_table()
    dt = mission.control_dt
    h = mission.plant_dt
    n_ticks = int(round(mission.duration / dt))
    noise = SensorNoise(mission.scenario.sensors)
    rows = noise.rows(n_ticks) if noise.active else np.zeros((1, 12))
    return FlightArrays(plant.params, plant.dist_table, np.array(initial_plant_state(mission, plant)), ref_t, ref_v,
                        dt, h, int(round(dt / h)), n_ticks, np.ascontiguousarray(rows), noise.active,
                        delay_ticks(mission))


def simulate(
    mission: Mission,
    controller: str | CascadeController,
    profile: Profile,
    progress: ProgressFn | None = None,
    profile_name: str | None = None,
    engine: str = "auto",
) -> FlightLog:
    """Fly ``mission`` with ``controller`` (a name or an instance) and return the flight log.

    ``engine``: ``auto`` (compiled for the built-in controllers, stepwise otherwise), ``compiled``
    or ``stepwise``.
    """
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; choose from {list(ENGINES)}")
    af = mission.airframe
    ctrl = controller if not isinstance(controller, str) else make_controller(controller, af, profile)
    ctrl.reset()
    check_flight_memory(mission)
    fa = flight_arrays(mission)
    if engine == "compiled" and type(ctrl) is not CascadeController:
        raise ValueError(f"controller {ctrl.name!r} is not built in: only the stepwise engine can fly it")
    rows = np.empty((fa.n_ticks, E.LOG_WIDTH))
    compiled_path = type(ctrl) is CascadeController and engine != "stepwise"
    ready(FLIGHT_CORES if compiled_path else STEPWISE_CORES)  # (never timed as part of the flight)
    wall0 = time.perf_counter()
    if isinstance(ctrl, CascadeController) and compiled_path:
        flown = _fly_compiled(ctrl, fa, rows, progress)
    else:
        flown = _fly_stepwise(ctrl, fa, rows, progress)
    wall = time.perf_counter() - wall0
    if flown < fa.n_ticks:
        log.warning("%s diverged at t = %.2f s; run stopped", ctrl.name, rows[flown - 1, 0])
    if progress is not None:
        progress(1.0)
    meta = flight_meta(mission, ctrl.name, profile_name or profile.name, ctrl.t_ob_bound, ctrl.invalid_ticks, wall)
    return FlightLog.from_array(meta, rows[:flown])


def flight_meta(mission: Mission, controller: str, profile: str, t_ob_bound: float | None, invalid_ticks: int,
                wall_time: float | None) -> FlightMeta:
    """The :class:`FlightMeta` of an in-process flight of ``mission``."""
    af = mission.airframe
    return FlightMeta(
        controller=controller,
        profile=profile,
        mission=mission.name,
        control_dt=mission.control_dt,
        plant_dt=mission.plant_dt,
        mass=af.mass,
        hover_omega=af.hover_omega,
        omega_min=af.omega_min,
        omega_max=af.omega_max,
        t_ob_bound=t_ob_bound,
        wall_time=wall_time,
        extra={**disturbance_onsets(mission), "invalid_ticks": invalid_ticks, "gravity": af.gravity,
               "duration_planned": mission.duration},
    )


def _chunks(n_ticks: int, progress: ProgressFn | None) -> list[tuple[int, int]]:
    every = n_ticks if progress is None else max(1, n_ticks // 100)
    return [(k, min(k + every, n_ticks)) for k in range(0, n_ticks, every)]


def _fly_compiled(ctrl: CascadeController, fa: FlightArrays, rows: np.ndarray, progress: ProgressFn | None) -> int:
    x = fa.x0.copy()
    hist = fa.history()
    out = ctrl.output
    for k0, k1 in _chunks(fa.n_ticks, progress):
        if progress is not None:
            progress(k0 / fa.n_ticks)
        n = E.fly_ticks(fa.pp, fa.dist, ctrl.cp, ctrl.cs, x, fa.ref_t, fa.ref_v, fa.noise, fa.noisy, hist, fa.delay,
                        fa.dt, fa.h, fa.sub, k0, k1, out, rows[k0:k1])
        if n < k1 - k0:
            ctrl.adopt_output()
            return k0 + n
    ctrl.adopt_output()
    return fa.n_ticks


def _fly_stepwise(ctrl, fa: FlightArrays, rows: np.ndarray, progress: ProgressFn | None) -> int:
    """One Python ``ctrl.step`` per tick between the compiled halves of :mod:`fxt_offboard.sim.engine`."""
    x = fa.x0.copy()
    hist = fa.history()
    inp = np.zeros(C.IN_SIZE)
    out = np.full(C.OUT_SIZE, math.nan)
    scratch = np.empty(E.SCRATCH)
    dt = fa.dt
    every = max(1, fa.n_ticks // 100)
    for k in range(fa.n_ticks):
        t = k * dt
        E.measure_tick(x, k, t, fa.ref_t, fa.ref_v, fa.noise, fa.noisy, hist, fa.delay, inp)
        v = inp.tolist()
        cmd = ctrl.step(t, VehicleState((v[0], v[1], v[2]), (v[3], v[4], v[5]), (v[6], v[7], v[8]),
                                        (v[9], v[10], v[11]), (v[21], v[22], v[23], v[24])),
                        Reference((v[12], v[13], v[14]), (v[15], v[16], v[17]), v[18], v[19]), dt)
        _pack(out, cmd, ctrl.status)
        ok = E.record_tick(fa.pp, fa.dist, x, t, fa.h, fa.sub, inp, out, rows[k], scratch)
        if progress is not None and k % every == 0:
            progress(k / fa.n_ticks)
        if not ok:
            return k + 1
    return fa.n_ticks


def _pack(out: np.ndarray, cmd, status: ControllerStatus) -> None:
    """A Python controller's command and status into the ``OUT_*`` vector the record half reads."""
    rotor = cmd.rotor
    if not all(math.isfinite(w) for w in rotor):
        raise ValueError(f"non-finite rotor command {tuple(rotor)!r}")
    out[C.OUT_ROTOR:C.OUT_ROTOR + 4] = rotor
    out[C.OUT_TORQUE:C.OUT_TORQUE + 3] = cmd.torque
    out[C.OUT_RATE_SP:C.OUT_RATE_SP + 3] = cmd.rate_sp
    out[C.OUT_THRUST_SP] = cmd.thrust_sp
    out[C.OUT_SAT] = 1.0 if cmd.saturated else 0.0
    out[C.OUT_EULER_DES:C.OUT_EULER_DES + 3] = status.euler_des
    out[C.OUT_D_HAT_T:C.OUT_D_HAT_T + 3] = status.d_hat_trans
    out[C.OUT_D_HAT_R:C.OUT_D_HAT_R + 3] = status.d_hat_rot
    out[C.OUT_TRANS_MODEL:C.OUT_TRANS_MODEL + 3] = status.trans_model
    out[C.OUT_ROT_MODEL:C.OUT_ROT_MODEL + 3] = status.rot_model

