"""The offboard process: fly a mission with one of our controllers over MAVLink, the way a companion
computer flies PX4.

Sequence (PX4/MAVSDK practice): wait for the autopilot's heartbeat; ask for the state stream at the
control rate (SET_MESSAGE_INTERVAL); stream setpoints before requesting OFFBOARD; switch mode and
arm, each with COMMAND_ACK handling and retries; fly the mission's references; then land
(MAV_CMD_NAV_LAND) and wait for the autopilot's auto-disarm.

Two outputs: ``motors`` (the whole cascade, four rotor speeds in SET_ACTUATOR_CONTROL_TARGET group 0)
and ``rates`` (body rates and collective thrust in SET_ATTITUDE_TARGET for the autopilot's rate loop).
In real time both predict the state over the link's dead time (:mod:`~fxt_offboard.offboard.predictor`;
for ``rates`` through a model of the autopilot's rate loop with the gains read from it,
:mod:`~fxt_offboard.offboard.rate_model`).
Every frame sent and received, plus the controller's internals (DEBUG_FLOAT_ARRAY "FXT") and the
flight's metadata (STATUSTEXT "fxt meta ..."), goes to the tlog.
"""

from __future__ import annotations

import dataclasses
import enum
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from fxt_offboard.control.controllers import Controller, Reference, make_controller
from fxt_offboard.control.gains import Profile
from fxt_offboard.mavlink.codec import FastMessage
from fxt_offboard.mavlink.layouts import (
    AUTOPILOT_ID,
    FXT_ARRAY_ID,
    FXT_ARRAY_NAME,
    flight_meta_pairs,
    meta_texts,
    setpoint_values,
    state_from_odometry,
    tick_internals,
)
from fxt_offboard.mavlink.px4 import AutoSub, Main
from fxt_offboard.mavlink.tlog import TlogWriter
from fxt_offboard.mavlink.transport import endpoint_from_url, spin_readable
from fxt_offboard.mission import Mission
from fxt_offboard.mission.loss import LossWatch
from fxt_offboard.mission.scenario import disturbance_onsets
from fxt_offboard.offboard.client import OffboardClient
from fxt_offboard.offboard.pilot import PilotWatch, TakenOver
from fxt_offboard.offboard.predictor import DelayPredictor
from fxt_offboard.offboard.rate_model import RATE_PARAMS, RateLoopGains, RateLoopModel
from fxt_offboard.offboard.realtime import StaleState, StateGuard, realtime_priority

__all__ = ["OffboardFlight", "FlyOptions", "FlightOutcome", "FlightError", "NoAutopilot", "Phase", "fly_mission",
           "TLOG_FLUSH_S", "TakenOver"]

TLOG_FLUSH_S = 0.1  # a killed process loses at most this much wall time of its tlog

log = logging.getLogger(__name__)

M = mavlink
AUTOPILOT = AUTOPILOT_ID
_FXT_NAME = FXT_ARRAY_NAME.encode()
_ACT = FastMessage.from_class(M.MAVLink_set_actuator_control_target_message)
_DFA = FastMessage.from_class(M.MAVLink_debug_float_array_message)
SPIN_S = 0.002  # lockstep: poll this long for the next state before blocking (wake-up latency)
#: what the offboard does once the mission's loss rules (fxt_offboard.mission.loss) fire in flight:
#: hand the vehicle to the autopilot's Hold (whose own failure detector then watches it), ask for
#: flight termination (MAV_CMD_DO_FLIGHTTERMINATION: rotors off), or keep flying the mission
ON_LOSS = ("hold", "terminate", "continue")
LOST_WATCH_S = 5.0  # s sim time: how long the offboard stays on the link after the on-loss action


class FlightError(RuntimeError):
    """The flight could not be carried out (no autopilot, refused mode/arming, link lost)."""


class NoAutopilot(FlightError):
    """No autopilot answered on the link within ``FlyOptions.connect_timeout``."""


class Phase(enum.Enum):
    STREAM = "stream"
    OFFBOARD = "offboard"
    ARM = "arm"
    FLY = "fly"
    LAND = "land"
    LOST = "lost"  # control lost: the on-loss action asked for, waiting for the vehicle to come down
    DONE = "done"


@dataclass(frozen=True)
class FlyOptions:
    output: str = "motors"  # "motors" | "rates"
    lockstep: bool = True
    ground_truth: bool = True  # ask the SITL for DEBUG_FLOAT_ARRAY "GT" (ignored by a real autopilot)
    stream_ticks: int = 10  # setpoints streamed before requesting OFFBOARD
    connect_timeout: float = 10.0  # s wall: waiting for the first heartbeat / state
    link_timeout: float = 3.0  # s wall: heartbeat / state loss while flying
    ack_timeout: float = 0.5  # s (sim time) before a command is retried
    retries: int = 5
    land_timeout: float = 30.0  # s sim time for landing and auto-disarm
    spin: bool = False  # lockstep: busy-poll for the next state (when the autopilot is another process)
    rt_priority: int = 0  # real time: SCHED_FIFO priority for the control loop (0: leave the scheduler alone)
    delay_comp: bool = True  # real time: predict the state over the link's dead time (predictor.py)
    param_timeout: float = 2.0  # s wall: waiting for the autopilot's rate-loop parameters (rates, real time)
    state_hold_s: float = 0.1  # s wall, real time: a state this old is not acted on (the last setpoint is held)
    state_timeout_s: float = 1.0  # s wall, real time: a state this old ends the flight (FlightError)
    on_loss: str = "hold"  # once the mission's loss rules fire: "hold", "terminate" or "continue" (ON_LOSS)
    # real time: an autopilot whose clock is further past its boot than this at the first state (a PX4
    # booted minutes earlier) has the mission start there, not at its boot [s]
    epoch_slack_s: float = 10.0

    def __post_init__(self) -> None:
        if self.output not in ("motors", "rates"):
            raise ValueError("output must be 'motors' or 'rates'")
        if self.on_loss not in ON_LOSS:
            raise ValueError(f"on_loss must be one of {list(ON_LOSS)}")


@dataclass
class FlightOutcome:
    completed: bool
    reason: str
    ticks: int = 0
    t_end: float = 0.0
    invalid_ticks: int = 0
    periods: list[float] = field(default_factory=list)  # wall-clock tick periods (real-time mode) [s]
    bad_frames: int = 0  # frames received with a bad CRC or unparseable
    unsigned_rejected: int = 0  # frames refused for a missing or wrong signature
    taken_over: bool = False  # someone else took the vehicle out of OFFBOARD (reason says who)
    stale_holds: int = 0  # real-time ticks not computed because the state was older than state_hold_s
    skipped_ticks: int = 0  # real-time ticks dropped after a stall of the offboard itself (no catch-up)
    tlog_error: str | None = None  # why the tlog stopped (a failed write); the flight went on without it
    lost: str | None = None  # the loss rule that fired, with its time ("lost control at 2.77 s: roll ...")


class OffboardFlight:
    """One mission flown by one controller through an :class:`OffboardClient`."""

    def __init__(self, mission: Mission, controller: Controller, client: OffboardClient,
                 options: FlyOptions = FlyOptions(), profile_name: str = "", progress=None,
                 should_stop: Callable[[], bool] | None = None):
        self.mission = mission
        self.ctrl = controller
        self.client = client
        self.opt = options
        self.profile_name = profile_name or controller.profile.name
        self.progress = progress
        self.should_stop = should_stop or (lambda: False)
        af = mission.airframe
        self.omega_max = af.omega_max
        self.thrust_max = af.thrust_max
        self.phase = Phase.STREAM
        self.ticks = 0
        self._cmd_sent_t = 0.0  # when the pending mode or arm command was sent [s] (set before it is read)
        self._tries = 0
        self._t_land = 0.0  # when the land command was sent [s] (set on entering LAND)
        self.periods: list[float] = []  # wall-clock tick periods of the real-time loop [s]
        self.land_requested = False
        self.pilot = PilotWatch()
        self.watch = LossWatch(mission.outcome)
        self.lost: str | None = None
        self.guard = StateGuard(options.state_hold_s, options.state_timeout_s)
        self._last_setpoint: Callable[[], bytes] | None = None
        # real time: motors predicted now; rates once the autopilot's rate gains are known (connect)
        self.predictor = (DelayPredictor(mission.airframe, mission.control_dt)
                          if options.delay_comp and options.output == "motors" and not options.lockstep else None)
        self._rates_comp = options.delay_comp and options.output == "rates" and not options.lockstep

    # -------------------------------------------------------------- setup
    def connect(self) -> None:
        c = self.client
        c.sim_stamps = self.opt.lockstep
        t0 = c.clock.now()
        while c.heartbeat is None:
            if c.clock.now() - t0 > self.opt.connect_timeout:
                raise NoAutopilot(f"no autopilot heartbeat within {self.opt.connect_timeout:g} s")
            c.wait(0.1)
            c.poll()
        dt = self.mission.control_dt
        c.set_interval(M.MAVLINK_MSG_ID_ODOMETRY, dt)
        c.set_interval(M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, dt)
        if self.opt.ground_truth:
            c.set_param("SIM_GT_ENABLE", 1, M.MAV_PARAM_TYPE_INT32)
        if self._rates_comp:
            self.predictor = self._rate_loop_predictor()

    def _mission_epoch(self, t_us: int) -> int:
        """The autopilot time [us] of mission time 0: its boot, as for a SITL flown with the
        offboard (its scenario runs on that clock), unless in real time its clock at the first
        state is already ``epoch_slack_s`` past it: then that state, so the whole mission is flown."""
        if self.opt.lockstep or t_us * 1e-6 <= self.opt.epoch_slack_s:
            return 0
        log.warning("the autopilot's clock is at %.1f s since its boot: the mission starts now (a scenario "
                    "the autopilot simulates runs on its own clock)", t_us * 1e-6)
        return t_us

    def _rate_loop_predictor(self) -> DelayPredictor:
        """The rates output's predictor: the autopilot's rate-loop gains read from it (PX4's defaults
        for those it does not answer within ``param_timeout``), the rate loop at the plant step."""
        c = self.client
        for name in RATE_PARAMS:
            c.request_param(name)
        t0 = c.clock.now()
        while any(n not in c.params for n in RATE_PARAMS) and c.clock.now() - t0 < self.opt.param_timeout:
            c.wait(0.05)
            c.poll()
        missing = [n for n in RATE_PARAMS if n not in c.params]
        if missing:
            log.warning("the autopilot did not answer %s: PX4's defaults assumed for the rate-loop model",
                        ", ".join(missing))
        af = self.mission.airframe
        model = RateLoopModel(RateLoopGains.from_params(c.params), af)
        return DelayPredictor(af, self.mission.plant_dt, rate_loop=model)

    def _write_meta(self) -> None:
        af = self.mission.airframe
        # mission time is the autopilot's time since _epoch_us (the references are flown against it)
        pairs = flight_meta_pairs(
            controller=self.ctrl.name, profile=self.profile_name, mission=self.mission.name,
            control_dt=self.mission.control_dt, plant_dt=self.mission.plant_dt, mass=af.mass,
            hover_omega=af.hover_omega, omega_min=af.omega_min, omega_max=af.omega_max,
            t_ob_bound=self.ctrl.t_ob_bound, output=self.opt.output, onsets=disturbance_onsets(self.mission),
            t0_us=self._epoch_us)
        enc = self.client.enc
        for line in meta_texts(pairs):
            self.client.log_only(enc.statustext_encode(M.MAV_SEVERITY_INFO, line.encode()))

    # -------------------------------------------------------------- per tick
    def _setpoint(self, t_us: int, cmd) -> None:
        c = self.client
        values = setpoint_values(self.opt.output, cmd, self.omega_max, self.thrust_max)
        if self.opt.output == "motors":
            # wire order: time_usec, controls[8], group_mlx, target_system, target_component
            # (a resend is framed again: new sequence number and, when signing, a new signature timestamp)
            self._last_setpoint = lambda: c.framer.frame(_ACT, t_us, *values, 0.0, 0.0, 0.0, 0.0, 0, AUTOPILOT[0],
                                                         AUTOPILOT[1])
        else:
            mask = M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
            msg = c.enc.set_attitude_target_encode(t_us // 1000, AUTOPILOT[0], AUTOPILOT[1], mask,
                                                   [1.0, 0.0, 0.0, 0.0], values[0], values[1], values[2], values[3])
            self._last_setpoint = lambda: c.framer.pack(msg)
        c.send_frame(self._last_setpoint())

    def _internals(self, t_us: int, ref: Reference, cmd) -> None:
        c = self.client
        data = tick_internals(ref, self.ctrl.status, cmd)
        # wire order: time_usec, array_id, name[10], data[58]
        c.log_frame(c.framer.frame(_DFA, t_us, FXT_ARRAY_ID, _FXT_NAME, *data))

    def _advance_phase(self, t: float) -> None:
        c = self.client
        ph = self.phase
        if ph == Phase.STREAM and self.ticks >= self.opt.stream_ticks:
            self.phase = Phase.OFFBOARD
            self._request(t)
        elif ph in (Phase.OFFBOARD, Phase.ARM):
            cmd = M.MAV_CMD_DO_SET_MODE if ph == Phase.OFFBOARD else M.MAV_CMD_COMPONENT_ARM_DISARM
            res = c.acks.get(cmd)
            if res == M.MAV_RESULT_ACCEPTED:
                self._tries = 0
                self.phase = Phase.ARM if ph == Phase.OFFBOARD else Phase.FLY
                if self.phase == Phase.ARM:
                    self._request(t)
                else:
                    log.info("armed in OFFBOARD at t = %.3f s", t)
            elif (res is not None and res != M.MAV_RESULT_IN_PROGRESS) or t - self._cmd_sent_t > self.opt.ack_timeout:
                if self._tries >= self.opt.retries:
                    what = "OFFBOARD mode" if ph == Phase.OFFBOARD else "arming"
                    raise FlightError(f"{what} refused after {self._tries} tries (last result {res})")
                self._request(t)
        elif ph == Phase.FLY:
            self.pilot.check(c.heartbeat, landing=False)
            if t >= self.mission.duration - 1e-9 or self.land_requested:
                self.phase = Phase.LAND
                self._t_land = t
                c.command(M.MAV_CMD_NAV_LAND)
        elif ph == Phase.LOST:
            if (not c.armed and t - self._t_land > 0.1) or t - self._t_land > LOST_WATCH_S:
                self.phase = Phase.DONE
        elif ph == Phase.LAND:
            self.pilot.check(c.heartbeat, landing=True)
            if not c.armed and t - self._t_land > 0.1:
                self.phase = Phase.DONE
            elif t - self._t_land > self.opt.land_timeout:
                raise FlightError(f"not disarmed {self.opt.land_timeout:g} s after the land command")
            elif c.mode == (Main.OFFBOARD, 0) and c.armed and (self.ticks % 100 == 0):
                c.command(M.MAV_CMD_NAV_LAND)  # not taken up yet (lost on the link): ask again

    def _on_loss(self, t: float, why: str) -> None:
        """The loss rules fired: say so and take the on-loss action (:data:`ON_LOSS`)."""
        self.lost = f"lost control at {t:.2f} s: {why}"
        act = self.opt.on_loss
        log.warning("%s; %s", self.lost, {"hold": "handing the vehicle to the autopilot's Hold",
                                          "terminate": "asking for flight termination",
                                          "continue": "flying on"}[act])
        if act == "continue":
            return
        c = self.client
        if act == "terminate":
            c.command(M.MAV_CMD_DO_FLIGHTTERMINATION, 1.0)
        else:
            c.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Main.AUTO, AutoSub.LOITER)
        self.phase = Phase.LOST
        self._t_land = t

    def _request(self, t: float) -> None:
        c = self.client
        self._tries += 1
        self._cmd_sent_t = t
        if self.phase == Phase.OFFBOARD:
            c.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, Main.OFFBOARD, 0)
        else:
            c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)

    def tick(self, odo) -> None:
        """Control one tick from an ODOMETRY message (its time_usec is the tick's time)."""
        t_us = int(odo.time_usec)
        if self._epoch_us is None:  # the first state: mission time 0 is decided, the record's header written
            self._epoch_us = self._mission_epoch(t_us)
            self._write_meta()
        t = (t_us - self._epoch_us) * 1e-6
        self._t_last = t
        state = state_from_odometry(odo)
        if self.client.rotor_speeds is not None:
            # the newest measured speeds (the autopilot sends them after the tick's state: one tick
            # old in lockstep); the observers read them with observer_rotors = "measured"
            state = dataclasses.replace(state, rotor=self.client.rotor_speeds)
        ref_pos, ref_vel, yaw, yaw_rate = self.mission.reference(t)
        ref = Reference(ref_pos, ref_vel, yaw, yaw_rate)
        if self.phase == Phase.FLY and self.lost is None:
            why = self.watch.update(t, state.pos, state.vel, state.euler, ref_pos)
            if why is not None:
                self._on_loss(t, why)
        pred = self.predictor
        c = self.client
        rtt, od_wall = (c.rtt, c.odometry_wall) if pred is not None else (None, None)
        if pred is not None and rtt is not None and od_wall is not None:
            # the command meets the vehicle one round trip after the state left it (plus its age here)
            t_apply = t + (c.clock.now() - od_wall) + rtt
            if pred.rate_loop is not None:
                t_apply += 0.5 / self.mission.autopilot_loop_rate_hz  # taken up at the autopilot's next tick
            state_c = pred.predict(state, t, t_apply)
            rp, rv, ry, ryr = self.mission.reference(t_apply)
            cmd = self.ctrl.step(t_apply, state_c, Reference(rp, rv, ry, ryr), self.mission.control_dt)
            if pred.rate_loop is None:
                pred.record(t_apply, cmd.rotor)
            else:  # what SET_ATTITUDE_TARGET carries: the rate setpoint and the thrust clipped to [0, T_max]
                pred.record(t_apply, (cmd.rate_sp, min(max(cmd.thrust_sp, 0.0), self.thrust_max)))
        else:
            cmd = self.ctrl.step(t, state, ref, self.mission.control_dt)
        self.ticks += 1
        # mode/arm commands go out before the setpoint that answers the tick, so a lockstep autopilot
        # always handles them before it steps, however it happens to read its socket (determinism)
        self._advance_phase(t)
        self._setpoint(t_us, cmd)
        if t < self.mission.duration - 1e-9:
            self._internals(t_us, ref, cmd)  # the mission's ticks only: the record ends with the mission
        if self.progress is not None and self.ticks % 25 == 0:
            self.progress(min(1.0, t / self.mission.duration))

    # -------------------------------------------------------------- loops
    def run(self) -> FlightOutcome:
        self.connect()
        try:
            if self.opt.lockstep:
                self._run_lockstep()
            else:
                self._run_realtime()
        except KeyboardInterrupt:
            self.land_requested = True
            log.warning("interrupted: landing")
            return self._finish_after_interrupt()
        except TakenOver as exc:
            # PX4's rule: once the pilot (or a failsafe) has the vehicle, nothing more goes out
            log.info("%s: no more setpoints or commands", exc)
            return self._outcome(False, str(exc), taken_over=True)
        if self.lost is not None:
            return self._outcome(False, self.lost)
        return self._outcome(True, "mission complete")

    def _outcome(self, completed: bool, reason: str, taken_over: bool = False) -> FlightOutcome:
        c = self.client
        return FlightOutcome(completed, reason, self.ticks, self._t_last, self.ctrl.invalid_ticks,
                             self.periods, c.bad_frames, c.unsigned_rejected, taken_over,
                             self.guard.stale_holds, self.guard.skipped_ticks, lost=self.lost)

    _t_last = 0.0  # mission time of the last tick [s]
    _epoch_us: int | None = None  # autopilot time of mission time 0 [us], set at the first state

    def _run_lockstep(self) -> None:
        c = self.client
        last_us = None
        t_wait = c.clock.now()
        while self.phase != Phase.DONE:
            if self.should_stop():
                self.land_requested = True
            c.poll(until_state=True)
            odo = c.odometry
            if odo is not None and odo.time_usec != last_us:
                last_us = odo.time_usec
                self.tick(odo)
                t_wait = c.clock.now()
                continue
            if odo is not None and c.odometry_repeats:
                # the autopilot said this tick again: our answer was lost, send it again (no recompute)
                c.odometry_repeats = 0
                if self._last_setpoint is not None:
                    c.send_frame(self._last_setpoint())
            if c.clock.now() - t_wait > self.opt.link_timeout:
                raise FlightError(f"autopilot silent for {self.opt.link_timeout:g} s (no state, no heartbeat)")
            if not (self.opt.spin and spin_readable([c.ep], SPIN_S)):
                c.wait(0.05)

    def _run_realtime(self) -> None:
        with realtime_priority(self.opt.rt_priority):
            self._run_realtime_loop()

    def _run_realtime_loop(self) -> None:
        c = self.client
        dt = self.mission.control_dt
        t0 = c.clock.now()
        k = 0
        self.periods = []
        last = None
        while self.phase != Phase.DONE:
            if self.should_stop():
                self.land_requested = True
            deadline = t0 + (k + 1) * dt
            while True:
                rem = deadline - c.clock.now()
                if rem <= 0:
                    break
                if rem > 0.0015:
                    c.wait(rem - 0.001)
                    c.poll()
            now = c.clock.now()
            k = self.guard.skip_missed(now, t0, k, dt)
            if last is not None:
                self.periods.append(now - last)
            last = now
            c.poll()
            k += 1
            if k % max(1, int(round(0.1 / dt))) == 0:
                c.timesync()  # 10 Hz link round-trip measurement
            if c.autopilot_wall is not None and now - c.autopilot_wall > self.opt.link_timeout:
                # like MAVSDK's 3 s heartbeat timeout, but any frame from the autopilot proves it alive
                raise FlightError(f"autopilot lost: nothing received for {self.opt.link_timeout:g} s")
            odo = c.odometry
            if odo is None or self._stale(now):
                continue
            self.tick(odo)

    def _stale(self, now: float) -> bool:
        """Real time: the state too old to act on (the last setpoint held); FlightError past the timeout."""
        try:
            return self.guard.too_old(now, self.client, self._last_setpoint)
        except StaleState as exc:
            raise FlightError(str(exc)) from None

    def _finish_after_interrupt(self) -> FlightOutcome:
        try:
            if self.phase in (Phase.FLY, Phase.LAND):
                self.phase = Phase.FLY
                self.land_requested = True
                self._run_lockstep() if self.opt.lockstep else self._run_realtime()
                return FlightOutcome(False, "interrupted; landed", self.ticks, self._t_last, self.ctrl.invalid_ticks)
        except KeyboardInterrupt:
            pass
        except TakenOver as exc:
            return self._outcome(False, f"interrupted; {exc}", taken_over=True)
        return FlightOutcome(False, "interrupted", self.ticks, self._t_last, self.ctrl.invalid_ticks)


def fly_mission(mission: Mission, controller: str, profile: Profile, options: FlyOptions, connect: str,
                tlog_path: Path | None, progress=None, should_stop: Callable[[], bool] | None = None,
                signing_key: bytes | None = None) -> FlightOutcome:
    """Fly ``mission`` through the autopilot at ``connect``; the tlog is closed (kept) whatever happens.
    A failed tlog write (a full disk) stops the logging, not the flight: the outcome's ``tlog_error``
    says why."""
    ep = endpoint_from_url(connect)
    # flushed every TLOG_FLUSH_S of wall time: about 1 s of simulated flight when lockstep runs at 10x
    tlog = (TlogWriter(tlog_path, flush_interval_s=TLOG_FLUSH_S, disable_on_error=True)
            if tlog_path is not None else None)
    out = None
    try:
        client = OffboardClient(ep, tlog=tlog, signing_key=signing_key)
        ctrl = make_controller(controller, mission.airframe, profile)
        flight = OffboardFlight(mission, ctrl, client, options, progress=progress, should_stop=should_stop)
        out = flight.run()
        return out
    finally:
        if tlog is not None:
            tlog.close()
            if out is not None and tlog.error is not None:
                out.tlog_error = f"{tlog.error.strerror or tlog.error}; {tlog.bytes_flushed} bytes kept"
        ep.close()
