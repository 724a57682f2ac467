"""Fixtures: an mti-emulator subprocess on a real pseudo-terminal."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from typing import Any

import pytest


class Emulator:
    """A running ``mti-emulator``: its port, t0, and the stdin control channel."""

    def __init__(self, args: list[str]) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "imu_driver.emulator", *args],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert self.proc.stdout is not None
        self.port = self.proc.stdout.readline().strip()
        t0_line = self.proc.stdout.readline().split()
        assert t0_line[0] == "t0", t0_line
        self.t0_s = float(t0_line[1])

    def command(self, line: str) -> dict[str, Any]:
        """Send one control command and return its JSON answer."""
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        return json.loads(self.proc.stdout.readline())

    def stop(self) -> None:
        if self.proc.poll() is None:
            try:
                self.command("quit")
                self.proc.wait(10)
            except (OSError, ValueError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait(5)


@pytest.fixture
def start_emulator() -> Iterator[Any]:
    """Factory: ``start_emulator(*args)`` starts one; all are stopped after the test."""
    started: list[Emulator] = []

    def start(*args: str) -> Emulator:
        emu = Emulator(list(args))
        started.append(emu)
        return emu

    yield start
    for emu in started:
        emu.stop()

