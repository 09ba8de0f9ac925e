"""The cores are compiled or loaded before anything is timed, and a compile is announced once, a
load from the cache not at all (:func:`fxt_offboard.sim.warm.ready`)."""

from __future__ import annotations

import subprocess
import sys
import threading

import pytest

from fxt_offboard.sim import warm
from fxt_offboard.sim.simulate import FLIGHT_CORES
from fxt_offboard.sim.warm import COMPILE_NOTE, HELPER_CORES, ready


class _Core:
    """A core whose load lasts until ``release`` is set (a compile) or not at all."""

    def __init__(self, release: threading.Event | None = None) -> None:
        self.release, self.loaded = release, False

    def load(self) -> None:
        if self.release is not None:
            assert self.release.wait(60), "the compile was never announced"
        self.loaded = True


def test_a_long_load_is_announced_once_and_a_quick_one_not():
    said: list[str] = []
    announced = threading.Event()

    def announce(text: str) -> None:
        said.append(text)
        announced.set()

    slow = _Core(release=announced)  # (its load ends once the announcement has been made)
    ready([slow, _Core()], announce, after_s=0.01, helper=False)
    assert slow.loaded and said == [COMPILE_NOTE]
    said.clear()
    quick = _Core()
    ready([quick], announce, after_s=60.0, helper=False)
    assert quick.loaded and said == []


class _Helper:
    """A stand-in for the helper process: records how it was ended."""

    def __init__(self) -> None:
        self.terminated = self.waited = False

    def terminate(self) -> None:
        self.terminated = True

    def wait(self) -> int:
        self.waited = True
        return 0


class _Interrupted(_Core):
    def load(self) -> None:
        super().load()
        raise KeyboardInterrupt


def test_a_loop_s_compile_starts_one_helper_stopped_once_the_cores_are_in(monkeypatch):
    helpers: list[_Helper] = []
    started = threading.Event()

    def start() -> _Helper:
        helpers.append(_Helper())
        started.set()
        return helpers[-1]

    loop = _Core(release=started)
    monkeypatch.setattr(warm, "jit_disabled", lambda: False)
    monkeypatch.setattr(warm, "start_helper", start)
    monkeypatch.setattr(warm, "LINKING", (loop,))
    # Given a compile (a load still going after after_s) of a loop that links the cascade and the
    # plant / Then one helper, stopped and waited for once this process has its cores
    ready([_Core(release=started), loop], after_s=0.01)
    assert len(helpers) == 1 and helpers[0].terminated and helpers[0].waited
    # and a quick load starts none, nor the compile of a core that is not such a loop
    ready([loop], after_s=60.0)
    started.clear()
    other = _Core(release=None)
    ready([other, _Core(release=None)], after_s=0.0)
    assert len(helpers) == 1
    # nor one without cross-process locks (the two would compile the same cores)
    monkeypatch.setattr(warm, "locks_available", lambda: False)
    announced = threading.Event()
    unlocked = _Core(release=announced)  # (its load ends once the compile has been announced)
    monkeypatch.setattr(warm, "LINKING", (unlocked,))
    ready([unlocked], lambda text: announced.set(), after_s=0.01)
    assert len(helpers) == 1
    monkeypatch.setattr(warm, "locks_available", lambda: True)
    monkeypatch.setattr(warm, "LINKING", (loop,))
    # When a loop's compile is interrupted / Then the helper is stopped too
    started.clear()
    with pytest.raises(KeyboardInterrupt):
        ready([_Interrupted(release=started), loop], after_s=0.01)
    assert len(helpers) == 2 and helpers[1].terminated and helpers[1].waited


def test_the_helper_command_loads_named_cores_and_refuses_unknown_ones():
    assert set(HELPER_CORES) <= set(warm.CORES)
    ok = subprocess.run([sys.executable, "-m", "fxt_offboard.sim.warm", "--cores", "derivatives"],
                        capture_output=True, text=True, timeout=600)
    assert ok.returncode == 0, ok.stderr
    for arg in ("advance,nope", ""):
        bad = subprocess.run([sys.executable, "-m", "fxt_offboard.sim.warm", "--cores", arg],
                             capture_output=True, text=True, timeout=600)
        assert bad.returncode == 2 and "--cores" in bad.stderr and "Traceback" not in bad.stderr, bad.stderr
        assert all(len(line) <= 100 for line in bad.stderr.splitlines()), bad.stderr


def test_the_note_fits_a_line_and_the_flight_cores_load():
    assert len(COMPILE_NOTE) <= 100
    ready(FLIGHT_CORES)
    assert all(core._run is not None for core in FLIGHT_CORES)
