"""Shared fixtures for the cross-package tests (the DDS domain is set by the root conftest)."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True)
def no_leftover_processes(request: pytest.FixtureRequest):
    """A failing test must not leave a launcher, a paused replay or a recorder running: a
    module that starts processes lists them in its ``STARTED``; those still alive are killed
    (a launcher's nodes die with it: PDEATHSIG)."""
    yield
    started = getattr(request.module, "STARTED", [])
    while started:
        proc = started.pop()
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=10)
