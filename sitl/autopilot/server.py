"""The SITL process: a vehicle and its autopilot face on MAVLink links, driven by a clock.

Two ways to pace simulated time (docs/mavlink.md, "Lockstep"); the clock itself is passed in
(:mod:`fxt_offboard.base.clock`: wall time, or a fake one in tests):

* **real time** at a real-time rate (like ``PX4_SIM_SPEED_FACTOR``; 1 = real time): one loop
  tick per ``loop_dt / rate`` of clock time, whatever the clients do;
* **lockstep**: simulated time advances only when the offboard has answered the current tick.
  Each tick the autopilot sends ODOMETRY with ``time_usec`` = the tick's simulated time; a setpoint
  that echoes it (SET_ACTUATOR_CONTROL_TARGET.time_usec, or SET_ATTITUDE_TARGET.time_boot_ms in ms)
  answers the tick. Until the first answer the server waits (sending a HEARTBEAT every wall second
  so clients can connect); once a peer has answered, a peer silent for ``SIM_LS_TIMEOUT`` wall
  seconds is declared dead and the server free-runs in real time (so the offboard-loss failsafe
  can act) until answers resume.
"""

from __future__ import annotations

import collections
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

from fxt_offboard.base.clock import Clock, RealTimePacer, SimClock, WallClock
from fxt_offboard.control.rate_control import RateController, default_rate_gains, torque_authority
from fxt_offboard.mavlink.transport import UdpEndpoint, spin_readable, wait_readable
from fxt_offboard.plant.vehicle_config import VehicleConfig
from sitl.autopilot.attitude_control import AttitudeController, AttitudeGains
from sitl.autopilot.autopilot import Autopilot, Link
from sitl.autopilot.estimator import Estimator
from sitl.autopilot.log_store import LogStore
from sitl.autopilot.parameters import ParamStore
from sitl.autopilot.position_control import PositionController, PositionGains
from sitl.autopilot.vehicle import Vehicle

__all__ = ["SitlServer", "TickStats", "build_vehicle", "serve_udp"]

log = logging.getLogger(__name__)

SPIN_S = 0.002  # lockstep: poll this long for the peer's answer before blocking (wake-up latency)
RESEND_S = 0.05  # lockstep: resend the tick's state after this long without an answer (lossy links)
BAD_INPUT_REPORT_S = 5.0  # at most one warning about refused input per this much clock time
# real time: a tick due longer ago than this (a stalled process, SIGSTOP) is not caught up: the lost
# clock time is dropped (PX4's lockstep-free SITL does not replay a stall either)
MAX_LAG_S = 0.1


def build_vehicle(config: VehicleConfig) -> Vehicle:
    """The configured plant with the autopilot's inner stack and PX4's default gains (the autopilot
    replaces them with its parameters' when it takes the vehicle)."""
    plant = config.build_plant()
    af = config.airframe
    x0 = config.initial_state(plant)
    rate = RateController(default_rate_gains(), torque_authority(af.arm_length, af.thrust_coeff, af.drag_coeff,
                                                                 af.omega_max))
    att_g = AttitudeGains()
    pos = PositionController(PositionGains(), att_g, af.mass, af.gravity, af.thrust_max)
    return Vehicle(plant, x0, rate, pos, AttitudeController(att_g), config.plant_dt,
                   estimator=Estimator(config.sensors, config.loop_dt, x0))


class Transport(Protocol):
    """What the server uses of an endpoint (:class:`~fxt_offboard.mavlink.transport.UdpEndpoint`,
    ``MemoryPipe``, or a test's wrapper of one)."""

    def send(self, data: bytes, /) -> None: ...

    def recv_all(self) -> list[bytes]: ...

    def close(self) -> None: ...


@dataclass
class TickStats:
    ticks: int = 0
    lockstep_waits: int = 0
    peer_timeouts: int = 0
    resends: int = 0
    stalls: int = 0  # real time: times the server fell more than MAX_LAG_S behind its clock
    lost_wall_s: float = 0.0  # the clock time dropped then instead of being replayed as simulated time


class SitlServer:
    """Runs the autopilot of the vehicle ``config`` on its links, one tick per loop period of the
    vehicle (``config.loop_rate_hz``). ``endpoints``: (name, transport) pairs (UdpEndpoint/MemoryPipe).

    ``clock`` (default :class:`WallClock`) is the only source of real time; simulated time is a
    :class:`SimClock` of control ticks; ``realtime_rate`` paces it in real-time mode (and after a
    lockstep peer timeout, at rate 1). ``log_store``: where the flight logs go (None: none);
    ``px4_only``: the autopilot's real-PX4 face (:class:`~sitl.autopilot.autopilot.Autopilot`).
    """

    def __init__(self, config: VehicleConfig, endpoints: Sequence[tuple[str, Transport]], lockstep: bool = True,
                 realtime_rate: float = 1.0, clock: Clock | None = None, params: ParamStore | None = None,
                 signing_key: bytes | None = None, allow_sysids: Sequence[int] = (), spin: bool = False,
                 log_store: LogStore | None = None, px4_only: bool = False):
        if not (realtime_rate > 0 and math.isfinite(realtime_rate)):
            raise ValueError("the real-time rate must be > 0")
        self.config = config
        self.vehicle = build_vehicle(config)
        self.lockstep = lockstep
        self.clock = clock if clock is not None else WallClock()
        self.sim_clock = SimClock(config.loop_dt)
        self.pacer = RealTimePacer(self.clock, realtime_rate)
        self.ap = Autopilot(self.vehicle, config.loop_dt, params, lockstep=lockstep, signing_key=signing_key,
                            allowed_sysids=allow_sysids, log_store=log_store, mission_name=config.name,
                            px4_only=px4_only)
        self.ap.params.set_internal("SIM_SPEED", realtime_rate)
        self.endpoints = [e for _, e in endpoints]
        self.links: list[tuple[Link, Transport]] = [(self.ap.add_link(n, e.send), e) for n, e in endpoints]
        # per link: datagrams read but not yet handled (at most one bounded read, see poll)
        self._backlog: list[collections.deque[bytes]] = [collections.deque() for _ in self.links]
        self._first_link = -1
        self.stats = TickStats()
        # busy-poll for the lockstep answer (worth it only when the peer is another process: in one
        # process the spinning thread would hold the interpreter lock the peer needs)
        self.spin = spin
        self.peer_seen = False
        self.free_running = not lockstep
        self._stop = False
        self._bad_seen = (0, 0, 0, 0)
        self._bad_warned = -math.inf
        self._last_hb = self._last_resend = 0.0

    @property
    def sim_time(self) -> float:
        """Simulated seconds since boot (whole loop ticks)."""
        return self.sim_clock.now()

    def stop(self) -> None:
        self._stop = True

    # ------------------------------------------------------------------ input
    def poll(self, until: float | None = None) -> int:
        """Read waiting datagrams into the autopilot (one bounded read per link); returns how many
        were handled. ``until``: the clock time at which the next tick is due (real time): what was
        read but not handled by then waits in the link's backlog for the next poll, so the tick is
        never late behind the receive queue (a flood of signed frames costs pymavlink's parser
        tens of microseconds each). The links take turns in being read first."""
        n = 0
        now = self.sim_time
        wall = self.clock.now()
        k = len(self.links)
        self._first_link = (self._first_link + 1) % k if k else 0
        for j in range(k):
            i = (self._first_link + j) % k
            link, ep = self.links[i]
            backlog = self._backlog[i]
            if not backlog:
                backlog.extend(ep.recv_all())
            while backlog:
                if until is not None and self.clock.now() >= until:
                    self._report_bad_input()
                    return n
                self.ap.receive(link, backlog.popleft(), now, wall)
                n += 1
        if n:
            self._report_bad_input()
        return n

    def _report_bad_input(self) -> None:
        """A warning at most every BAD_INPUT_REPORT_S of clock time while refused input keeps coming."""
        c = self.ap.counters
        bad = (c.bad_frames, c.setpoints_rejected, c.stranger_ignored, self.ap.unsigned_rejected)
        if bad == self._bad_seen:
            return
        now = self.clock.now()
        if now - self._bad_warned < BAD_INPUT_REPORT_S:
            return
        d = [b - a for a, b in zip(self._bad_seen, bad)]
        log.warning("input refused since last report: %d bad frames, %d setpoints rejected, %d from strangers, "
                    "%d unsigned/badly signed", *d)
        self._bad_seen, self._bad_warned = bad, now

    def _tick(self) -> None:
        ap = self.ap
        t = self.sim_time
        self.vehicle.step(t, ap.command(t), self.config.loop_dt)
        self.sim_clock.advance()
        self.stats.ticks += 1
        now = self.sim_time
        ap.publish(now, tick_state=self.lockstep, wall=self.clock.now())
        ap.after_step(now)

    # ------------------------------------------------------------------ loops
    def tick_answered(self) -> bool:
        return self.ap.tick_answered

    def try_advance(self) -> bool:
        """Lockstep without a loop (tests, embedding): read input; if the current tick is answered,
        advance one tick and return True."""
        self.poll()
        if self.tick_answered():
            self.peer_seen = True
            self._tick()
            return True
        return False

    def start(self) -> None:
        """Boot: first heartbeat and the t = 0 tick state."""
        self.ap.heartbeat(0.0)
        self.ap.publish(0.0, tick_state=self.lockstep, wall=self.clock.now())

    def run(self, until: Callable[[], bool] | None = None, max_sim_time: float | None = None) -> None:
        """Serve until ``stop()``, ``until()`` is true, or ``max_sim_time`` is reached."""
        self.start()
        self.pacer.anchor(0.0)
        self._last_hb = self._last_resend = self.clock.now()
        while not self._stop and not (until is not None and until()):
            if max_sim_time is not None and self.sim_time >= max_sim_time - 1e-9:
                break
            if self.lockstep and not self.free_running:
                if not self._lockstep_step(until):
                    return
            else:
                self._paced_step()

    def _lockstep_step(self, until: Callable[[], bool] | None) -> bool:
        """Wait for the answer to the current tick, then step; False when ``until()`` ended the wait.

        While paused: a HEARTBEAT and the tick's state every clock second (connecting clients), the
        tick's state again after RESEND_S (a lost datagram), and after SIM_LS_TIMEOUT of silence from
        a peer that has answered before, free-running in real time (so the failsafe can act).
        """
        ap, clock = self.ap, self.clock
        t_wait = clock.now()
        while not self._stop:
            if self.try_advance():
                self._last_hb = clock.now()  # only a server paused for a whole second repeats itself
                return True
            w = clock.now()
            if self.peer_seen and w - t_wait > ap.params["SIM_LS_TIMEOUT"]:
                log.warning("lockstep peer silent for %.1f s: free-running in real time", ap.params["SIM_LS_TIMEOUT"])
                self.stats.peer_timeouts += 1
                self.free_running = True
                self.pacer.anchor(self.sim_time)
                return True
            if w - self._last_hb >= 1.0:
                self._last_hb = w
                ap.heartbeat(self.sim_time)
                ap.publish_tick_state(self.sim_time)
            elif self.peer_seen and w - self._last_resend >= RESEND_S and w - t_wait >= RESEND_S:
                self._last_resend = w
                self.stats.resends += 1
                ap.publish_tick_state(self.sim_time)
            self.stats.lockstep_waits += 1
            ap.idle(self.sim_time, clock.now())
            if self.spin and self.peer_seen and spin_readable(self.endpoints, SPIN_S):
                continue
            self._wait(0.02 if not self.peer_seen else 0.002)
            if until is not None and until():
                return False
        return True

    def _paced_step(self) -> None:
        """Real time (or a lockstep server whose peer went silent): read input until the next tick is
        due, then step; back to lockstep as soon as the peer answers the current tick again."""
        due = self.sim_time + self.config.loop_dt
        deadline = self.pacer.deadline(due)
        until = deadline if math.isfinite(deadline) else None
        while not self._stop:
            self.poll(until)
            if self.lockstep and self.free_running and self.tick_answered():
                log.info("lockstep peer back: resuming lockstep")
                self.free_running = False
                return  # the loop steps it in lockstep
            rem = self.pacer.remaining(due)
            if rem <= 0:
                self._drop_lag(-rem)
                break
            self._wait(min(rem, 0.01))
        self._tick()

    def _drop_lag(self, late_s: float) -> None:
        """More than MAX_LAG_S late (the process was stopped or starved): re-anchor simulated time on
        the clock instead of running the missed ticks back to back with a stale command; the lost
        clock time is counted (``stats.stalls``, ``stats.lost_wall_s``) and reported."""
        if late_s <= MAX_LAG_S or not math.isfinite(late_s):
            return
        self.stats.stalls += 1
        self.stats.lost_wall_s += late_s
        log.warning("real-time loop %.3f s behind its clock (stalled): that time is dropped, not replayed", late_s)
        self.pacer.anchor(self.sim_time + self.config.loop_dt)

    def _wait(self, timeout: float) -> None:
        if self.clock.real and any(hasattr(e, "sock") for e in self.endpoints):
            wait_readable(self.endpoints, timeout)
        else:
            self.clock.sleep(timeout)

    def close(self) -> None:
        self.ap.close()
        for e in self.endpoints:
            e.close()


def serve_udp(config: VehicleConfig, lockstep: bool, realtime_rate: float, bind: str, port: int, remote_port: int,
              gcs_port: int | None = None, gcs_remote_port: int | None = None, max_sim_time: float | None = None,
              stop_flag: Callable[[], bool] | None = None, ready: Callable[[SitlServer], None] | None = None,
              signing_key: bytes | None = None, allow_sysids: Sequence[int] = (),
              log_store: LogStore | None = None, px4_only: bool = False) -> SitlServer:
    """Serve the SITL on UDP (an offboard link and optionally a GCS link) until stopped; returns the
    server (for its counters). ``ready(server)`` is called once the links are bound, before serving
    (``stop_flag`` is polled between ticks: a caller may watch the server's state there)."""
    eps = [("offboard", UdpEndpoint((bind, port), (bind, remote_port)))]
    if gcs_port is not None and gcs_remote_port is not None:
        eps.append(("gcs", UdpEndpoint((bind, gcs_port), (bind, gcs_remote_port))))
    srv = SitlServer(config, eps, lockstep=lockstep, realtime_rate=realtime_rate, spin=True,
                     signing_key=signing_key, allow_sysids=allow_sysids, log_store=log_store,
                     px4_only=px4_only)
    if ready is not None:
        ready(srv)
    try:
        srv.run(until=stop_flag, max_sim_time=max_sim_time)
    finally:
        srv.close()
    return srv
