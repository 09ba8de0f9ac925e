"""The parameter list streams under a byte budget per link (sitl/autopilot/parameters.py, as PX4's
mavlink module streams it): a bounded share per control tick, beside the telemetry, never the whole
list at once; a repeated request restarts it. Time is the bench's simulated time (a fake clock),
which the autopilot's budgets refill on when no server clock is passed."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from fxt_offboard.mavlink.budget import Rate, RequestBudget, SendBudget
from sitl.autopilot.parameters import LIST_PER_SERVICE, LIST_RATE, PARAM_SPECS

sys.path.insert(0, str(Path(__file__).parent))
from sitl_bench import Bench, Peer, of_type

N = len(PARAM_SPECS)


def _per_tick(b: Bench, ticks: int, feed=None) -> list[list]:
    """What the GCS received in each of ``ticks`` control ticks."""
    return [b.tick(1, feed) for _ in range(ticks)]


def _size(msgs) -> int:
    return sum(len(m.get_msgbuf()) for m in msgs)


def test_send_budget_spends_its_burst_then_its_rate_per_link():
    # Given a budget of 1,000 bytes/s and 400 at once, per link
    sb = SendBudget(Rate(per_s=1000.0, burst=400.0))
    # When link a spends frames of 37 bytes at t = 0
    n0 = sum(sb.spend("a", 37, 0.0) for _ in range(100))
    # Then only the burst went out (10 frames); link b still has its own
    assert n0 == 10
    assert sb.spend("b", 37, 0.0)
    # and 0.1 s later the refill (100 bytes, with the 30 left over) buys 3 more frames, no more
    assert sum(sb.spend("a", 37, 0.1) for _ in range(100)) == 3
    # and a long pause refills to the burst, never beyond it
    assert sum(sb.spend("a", 37, 100.0) for _ in range(100)) == 10
    assert sb.spent == 37 * (10 + 1 + 3 + 10)


def test_a_parameter_list_streams_a_bounded_share_per_tick_beside_unchanged_telemetry():
    # Given two identical autopilots, one asked for its parameter list
    asked, quiet = Bench(), Bench()
    asked.send(asked.gcs.enc.param_request_list_encode(1, 1))
    first = asked.gcs.recv()
    # When both serve 1 s of control ticks
    ticks = _per_tick(asked, 250)
    twin = _per_tick(quiet, 250)
    # Then nothing of the list went out with the request itself
    assert of_type(first, "PARAM_VALUE") == []
    # and every tick carried at most LIST_PER_SERVICE PARAM_VALUEs and at most the burst's bytes
    values = [of_type(t, "PARAM_VALUE") for t in ticks]
    assert max(len(v) for v in values) <= LIST_PER_SERVICE
    assert max(_size(v) for v in values) <= LIST_RATE.burst
    # and by each tick no more bytes than the burst and the rate since the request (37 bytes a frame)
    spent = 0
    for k, v in enumerate(values):
        spent += _size(v)
        assert spent <= LIST_RATE.burst + LIST_RATE.per_s * (k + 1) * asked.dt + 1e-9
    # and the telemetry of every tick is the undisturbed twin's, message for message
    assert [[m.get_type() for m in t if m.get_type() != "PARAM_VALUE"] for t in ticks] == \
           [[m.get_type() for m in t] for t in twin]
    # and the whole list came once, in index order, within 0.25 s ((N x 37 - 1,400) / 10,000 = 0.16 s)
    got = [m.param_index for v in values for m in v]
    assert got == list(range(N))
    done = max(k for k, v in enumerate(values) if v)
    assert (done + 1) * asked.dt <= 0.25
    assert not asked.ap.param_protocol.streaming


def test_a_list_requested_again_while_it_streams_restarts_from_the_first_parameter():
    # Given a list streaming, its first datagram sent
    b = Bench()
    b.send(b.gcs.enc.param_request_list_encode(1, 1))
    head = of_type(b.tick(1), "PARAM_VALUE")
    assert 0 < len(head) < N
    # When the ground station asks again (it lost the start) and 1 s passes
    b.send(b.gcs.enc.param_request_list_encode(1, 1))
    rest = [m.param_index for m in of_type(b.tick(250), "PARAM_VALUE")]
    # Then the list starts over at index 0 and runs once to the end (as PX4 restarts it)
    assert rest == list(range(N))
    assert b.ap.param_protocol.lists_restarted == 1


def test_a_flood_of_list_requests_costs_no_more_than_the_lists_byte_budget():
    # Given an autopilot whose request budgets let every list request through
    b = Bench()
    b.ap.requests = RequestBudget(rates={}, link_rates={})
    # When a ground station asks for the list 10 times every tick for 1 s (2,500 requests)
    def flood():
        for _ in range(10):
            b.send(b.gcs.enc.param_request_list_encode(1, 1))

    ticks = _per_tick(b, 250, flood)
    # Then the PARAM_VALUEs of that second stayed within the burst and one second's rate
    sent = sum(_size(of_type(t, "PARAM_VALUE")) for t in ticks)
    assert 0 < sent <= LIST_RATE.burst + LIST_RATE.per_s * 1.0
    # and each tick's share stayed bounded
    assert max(len(of_type(t, "PARAM_VALUE")) for t in ticks) <= LIST_PER_SERVICE
    assert b.ap.param_protocol.lists_restarted == 2500 - 1


def test_each_link_streams_its_own_list_within_its_own_budget():
    # Given a ground station and a companion on two links, both asking for the list
    b = Bench()
    comp = Peer(b.ap, "offboard", 1, 191)
    b.send(b.gcs.enc.param_request_list_encode(1, 1))
    b.send(comp.enc.param_request_list_encode(1, 1), comp)
    # When 0.5 s passes
    gcs_msgs, comp_msgs = [], []
    for _ in range(125):
        gcs_msgs += b.tick(1)
        comp_msgs += comp.recv()
    # Then each link got the whole list once, and neither link's bytes took from the other's budget
    for msgs in (gcs_msgs, comp_msgs):
        values = of_type(msgs, "PARAM_VALUE")
        assert [m.param_index for m in values] == list(range(N))
        assert _size(values) == pytest.approx(N * 37, abs=N * 2)
