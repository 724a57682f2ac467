"""Fixtures: mti-emulator subprocesses on real pseudo-terminals."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest

from imu_driver.emulator import EmulatorProcess


@pytest.fixture
def start_emulator() -> Iterator[Callable[..., EmulatorProcess]]:
    """Factory: ``start_emulator(*args)`` starts one; all are stopped after the test."""
    started: list[EmulatorProcess] = []

    def start(*args: str) -> EmulatorProcess:
        emu = EmulatorProcess(list(args))
        started.append(emu)
        return emu

    yield start
    for emu in started:
        emu.stop()
