"""The offboard flight's wall-clock timeouts (fxt_offboard.offboard.flight: connect_timeout,
link_timeout) on a fake clock: an OffboardClient with ``clock=FakeClock()`` waits by advancing that
clock, so when it gives up is exact, whatever the machine's load. (The same failures over real UDP
are in tests/integration/test_offboard.py, with lower bounds only.)"""

from __future__ import annotations

from pathlib import Path

import pytest

from fxt_offboard.base.clock import FakeClock
from fxt_offboard.control.controllers import make_controller
from fxt_offboard.control.gains import load_profile
from fxt_offboard.mavlink.transport import MemoryPipe
from fxt_offboard.mission import load_mission
from fxt_offboard.offboard.client import OffboardClient
from fxt_offboard.offboard.flight import FlightError, FlyOptions, OffboardFlight
from sitl.autopilot.server import SitlServer

MISSIONS = Path(__file__).resolve().parents[3] / "missions"
STEP_Z = load_mission(MISSIONS / "step_z.toml")
PROFILE = load_profile("recommended")

pytestmark = pytest.mark.timeout(60)


def _flight(client: OffboardClient, **opts) -> OffboardFlight:
    return OffboardFlight(STEP_Z, make_controller("afxtdobc", STEP_Z.airframe, PROFILE), client, FlyOptions(**opts))


def test_no_heartbeat_gives_up_after_exactly_the_connect_timeout():
    # Given an offboard on a fake clock whose link leads nowhere
    clock = FakeClock()
    client = OffboardClient(MemoryPipe(), clock=clock)
    flight = _flight(client, connect_timeout=0.5)
    # When it tries to fly
    with pytest.raises(FlightError, match="heartbeat"):
        flight.run()
    # Then it gave up once connect_timeout of clock time had passed (waiting 0.1 s at a time), not before
    assert 0.5 < clock.now() <= 0.5 + 0.1 + 1e-9
    assert client.heartbeat is None and flight.ticks == 0


class _DyingSitl(MemoryPipe):
    """The offboard's end of an in-memory link to a lockstep SITL stepped whenever the offboard reads,
    until ``sim_limit`` of simulated time: then the SITL is gone (no tick, no heartbeat)."""

    def __init__(self, sim_limit: float):
        super().__init__()
        self.sim_limit = sim_limit
        sitl_end = MemoryPipe()
        sitl_end.other, self.other = self, sitl_end
        self.srv = SitlServer(STEP_Z.vehicle, [("offboard", sitl_end)], lockstep=True, clock=FakeClock())
        self.srv.start()

    def recv_all(self, limit: int = 10000) -> list[bytes]:
        if self.srv.sim_time < self.sim_limit - 1e-9:
            self.srv.try_advance()
        return super().recv_all(limit)


def test_silent_lockstep_autopilot_is_given_up_after_exactly_the_link_timeout():
    # Given a lockstep SITL that dies after 0.2 s of simulated time, and the offboard on a fake clock
    clock = FakeClock()
    link = _DyingSitl(sim_limit=0.2)
    client = OffboardClient(link, clock=clock)
    flight = _flight(client, link_timeout=0.5)
    # When the offboard flies and the autopilot goes silent
    with pytest.raises(FlightError, match="silent"):
        flight.run()
    # Then it had flown every tick up to the SITL's end, and gave up once link_timeout of clock time had
    # passed since the last state (waiting 0.05 s at a time), not before
    assert flight.ticks >= round(0.2 / STEP_Z.control_dt)
    assert link.srv.sim_time == pytest.approx(0.2)
    silent = clock.now() - client.odometry_wall
    assert 0.5 < silent <= 0.5 + 0.05 + 1e-9, silent
