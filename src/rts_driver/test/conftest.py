"""Fixtures of the rts_driver tests: emulator subprocesses, stopped after each test."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest

from rts_driver.emulator_process import EmulatorProcess

# quick automation, so recoveries take fractions of a second
FAST_EMULATOR = ["--search-s", "0.2", "--fine-adjust-s", "0.1"]


@pytest.fixture()
def emulator_factory() -> Iterator[Callable[..., EmulatorProcess]]:
    """Start emulators (stopped at the end of the test)."""
    started: list[EmulatorProcess] = []

    def start(*args: str) -> EmulatorProcess:
        emu = EmulatorProcess([*FAST_EMULATOR, *args]).start()
        started.append(emu)
        return emu

    yield start
    for emu in started:
        emu.stop()
