"""A mutation fuzzer for the files users hand to fxt: missions, gain profiles, campaign files and
tlogs. Each case mutates a bundled file (or a short flight's tlog) with a seeded random operator and
loads it the way the commands do, in this process: it must load, or fail with one line (ConfigError
or UserError, the CLI's one-line exit 2); `fxt replay` and `fxt replay --rerun` on a damaged tlog
must return an exit status with at most one error line, never raise. A few dozen cases run in the
fast subset, 1,200 behind ``slow`` (docs/faults.md, "Attacks and takeovers")."""

from __future__ import annotations

import random
import threading
from pathlib import Path

import numpy as np
import pytest

from fxt_offboard.base.config import ConfigError
from fxt_offboard.campaign.spec import load_campaign
from fxt_offboard.cli.common import UserError
from fxt_offboard.cli.main import main
from fxt_offboard.control.gains import load_profile, profile_path
from fxt_offboard.mavlink.px4 import SIM_EPOCH_US
from fxt_offboard.mavlink.tlog import read_tlog
from fxt_offboard.mavlink.transport import UdpEndpoint, free_udp_ports
from fxt_offboard.mission import load_mission
from fxt_offboard.offboard.flight import FlyOptions, fly_mission
from sitl.autopilot.server import SitlServer

from fault_helpers import MISSIONS

pytestmark = pytest.mark.timeout(600)

FAST_CASES = 36
SLOW_CASES = 1200
SLOW_TLOG_CASES = 1000
_TOKENS = ["nan", "inf", "-inf", "-1", "0", "-0.0", "1e309", "1e-320", "9" * 40, '"x"', '""', "[]", "[1, 2]",
           "{}", "{a = 1}", "true", "1979-05-27", '"\\u0000"', "[[1]]", "'''", "= =", "0x7fffffff", "[nan]"]


def _text_mutation(text: str, rng: random.Random) -> str:
    """One seeded mutation of a TOML text."""
    lines = text.splitlines(keepends=True) or [""]
    i = rng.randrange(len(lines))
    op = rng.randrange(8)
    if op == 0:
        del lines[i]
    elif op == 1:
        lines.insert(i, lines[i])  # a duplicated key or table
    elif op in (2, 3) and "=" in lines[i]:
        key = lines[i].split("=", 1)[0]
        lines[i] = f"{key}= {rng.choice(_TOKENS)}\n"
    elif op == 4:
        return text[:rng.randrange(len(text) + 1)]
    elif op == 5:
        pos = rng.randrange(len(text) + 1)
        return text[:pos] + rng.choice(["\x00", "\ufffd", "[", "]", "\"", "=", "\n[x]\n", "é"]) + text[pos:]
    elif op == 6 and "=" in lines[i]:
        key, value = lines[i].split("=", 1)
        lines[i] = f"{key.rstrip()}_x ={value}"  # an unknown key
    else:
        lines[i] = "".join(str(-float(t)) if t.replace(".", "", 1).isdigit() else t
                           for t in lines[i].split(" "))  # numbers negated
    return "".join(lines)


def _sources() -> list[tuple[str, str, object]]:
    """(kind, text, loader) of every bundled mission, profile and campaign file."""
    out = []
    for p in sorted(MISSIONS.glob("*.toml")):
        out.append(("mission", p.read_text(), load_mission))
    for name in ("paper", "recommended", "saturation_aware"):
        out.append(("profile", profile_path(name).read_text(), load_profile))
    for p in sorted((MISSIONS / "campaigns").glob("*.toml")):
        # the mission reference made absolute, so the mutated copy finds it from a temporary folder
        text = p.read_text().replace('mission = "../', f'mission = "{MISSIONS}/')
        out.append(("campaign", text, load_campaign))
    return out


def _check_file_case(case: int, tmp: Path) -> None:
    rng = random.Random(case)
    kind, text, loader = rng.choice(_SOURCES)
    path = tmp / f"case{case}.toml"
    mutated = _text_mutation(text, rng)
    path.write_text(mutated, encoding="utf-8", errors="surrogateescape")
    try:
        loader(path)
    except (ConfigError, UserError) as exc:
        msg = str(exc)
        assert msg and "\n" not in msg, (kind, case, msg)
    except Exception as exc:
        raise AssertionError(f"{kind} case {case}: {type(exc).__name__}: {exc}\n--- mutated file:\n{mutated}") from exc


_SOURCES = _sources()


# -------------------------------------------------------------------------------------------- tlogs
@pytest.fixture(scope="module")
def short_tlog(tmp_path_factory) -> bytes:
    """The first 0.3 s of a short lockstep flight's tlog (hover, 0.5 s of mission, then the landing)."""
    tmp = tmp_path_factory.mktemp("fuzz")
    mission_path = tmp / "short.toml"
    text = (MISSIONS / "hover.toml").read_text().replace("duration = 10.0", "duration = 0.5")
    text = text.replace("window = [0.0, 10.0]", "window = [0.0, 0.5]")
    mission_path.write_text(text)
    mission = load_mission(mission_path)
    p_sitl, p_off = free_udp_ports(2)
    srv = SitlServer(mission.vehicle, [("offboard", UdpEndpoint(("127.0.0.1", p_sitl), ("127.0.0.1", p_off)))],
                     lockstep=True)
    th = threading.Thread(target=srv.run, daemon=True)
    th.start()
    tlog = tmp / "short.tlog"
    try:
        out = fly_mission(mission, "afxtdobc", load_profile("recommended"), FlyOptions(), f"udpin:127.0.0.1:{p_off}",
                          tlog)
    finally:
        srv.stop()
        th.join(timeout=5)
        srv.close()
    assert out.completed
    # the first 0.3 s of it (cut after a whole entry): replay and rerun cost tens of milliseconds a case
    data = tlog.read_bytes()
    c = read_tlog(data)
    k = int(np.searchsorted(c.time_us, SIM_EPOCH_US + 300_000))
    return data[:int(c.offset[k]) - 8]


def _byte_mutation(data: bytes, rng: random.Random) -> bytes:
    """One seeded mutation of a tlog's bytes."""
    b = bytearray(data)
    n = len(b)
    op = rng.randrange(6)
    if op == 0:
        for _ in range(rng.randint(1, 20)):
            b[rng.randrange(n)] = rng.randrange(256)
    elif op == 1:
        p = rng.randrange(n)
        b[p:p] = rng.randbytes(rng.randint(1, 64))
    elif op == 2:
        p = rng.randrange(n)
        del b[p:p + rng.randint(1, 200)]
    elif op == 3:
        return bytes(b[:rng.randrange(n)])
    elif op == 4:
        p, q = sorted(rng.randrange(n) for _ in range(2))
        b[q:q] = b[p:p + 400]  # a stretch repeated (a log appended twice, timestamps backwards)
    else:
        for _ in range(rng.randint(1, 10)):
            b[rng.randrange(n)] = 0xFD  # false frame starts
    return bytes(b)


def _check_tlog_case(case: int, data: bytes, tmp: Path, capsys) -> None:
    rng = random.Random(10_000 + case)
    path = tmp / f"case{case}.tlog"
    path.write_bytes(_byte_mutation(data, rng))
    args = ["replay", str(path)] + (["--rerun"] if case % 3 == 0 else [])
    try:
        rc = main(args)
    except SystemExit as exc:  # argparse only: not expected here
        raise AssertionError(f"tlog case {case}: exit {exc.code}") from exc
    except Exception as exc:
        raise AssertionError(f"tlog case {case} ({' '.join(args[2:])}): {type(exc).__name__}: {exc}") from exc
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("fxt replay:")]
    assert rc in (0, 2, 3, 4), (case, rc)
    assert len(err) <= 1, (case, err)
    if rc == 2:
        assert len(err) == 1, (case, rc)


# -------------------------------------------------------------------------------------------- tests
@pytest.mark.parametrize("case", range(FAST_CASES))
def test_a_mutated_mission_profile_or_campaign_loads_or_fails_in_one_line(case, tmp_path):
    _check_file_case(case, tmp_path)


@pytest.mark.slow
def test_a_thousand_mutated_files_each_load_or_fail_in_one_line(tmp_path):
    for case in range(FAST_CASES, FAST_CASES + SLOW_CASES):
        _check_file_case(case, tmp_path)


@pytest.mark.parametrize("case", range(12))
def test_replay_and_rerun_of_a_mutated_tlog_end_in_a_status_and_at_most_one_line(case, short_tlog, tmp_path,
                                                                                  capsys):
    _check_tlog_case(case, short_tlog, tmp_path, capsys)


@pytest.mark.slow
def test_a_thousand_mutated_tlogs_replay_and_rerun_without_a_traceback(short_tlog, tmp_path, capsys):
    for case in range(12, 12 + SLOW_TLOG_CASES):
        _check_tlog_case(case, short_tlog, tmp_path, capsys)
