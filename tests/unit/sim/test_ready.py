"""The cores are compiled or loaded before anything is timed, and a compile is announced once, a
load from the cache not at all (:func:`fxt_offboard.sim.warm.ready`)."""

from __future__ import annotations

import threading

from fxt_offboard.sim.simulate import FLIGHT_CORES
from fxt_offboard.sim.warm import COMPILE_NOTE, ready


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
    ready([slow, _Core()], announce, after_s=0.01)
    assert slow.loaded and said == [COMPILE_NOTE]
    said.clear()
    quick = _Core()
    ready([quick], announce, after_s=60.0)
    assert quick.loaded and said == []


def test_the_note_fits_a_line_and_the_flight_cores_load():
    assert len(COMPILE_NOTE) <= 100
    ready(FLIGHT_CORES)
    assert all(core._run is not None for core in FLIGHT_CORES)
