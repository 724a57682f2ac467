"""Clock model on synthetic arrivals; SampleTimeFine unwrapping under both wrap rules."""

from __future__ import annotations

import numpy as np
import pytest

from imu_driver.clock_model import (
    STF_WRAP_32BIT,
    STF_WRAP_DAILY,
    ClockModel,
    SampleTimeUnwrapper,
    stf_wrap_ticks,
)


@pytest.mark.parametrize("wrap", [STF_WRAP_32BIT, STF_WRAP_DAILY])
def test_unwrap_across_the_wrap(wrap: int) -> None:
    u = SampleTimeUnwrapper(wrap)
    start = wrap - 100
    raw = [(start + 25 * i) % wrap for i in range(10)]
    assert [u.unwrap(r) for r in raw] == [start + 25 * i for i in range(10)]
    assert u.unwrap((start + 25 * 9 - 419) % wrap) == start + 25 * 9 - 419  # older GNSS time


def test_wrap_rule_follows_the_product() -> None:
    assert stf_wrap_ticks("MTi-630-2A8G4") == STF_WRAP_32BIT
    assert stf_wrap_ticks("MTi-G-710-2A8G4") == STF_WRAP_DAILY
    assert stf_wrap_ticks("MTi-100-2A8G4") == STF_WRAP_DAILY
    assert stf_wrap_ticks("MTi-1-8A7G6") == STF_WRAP_32BIT


def simulate(n: int, rate_hz: float, drift_ppm: float, jitter_s: float, seed: int = 1,
             model: ClockModel | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Stamp errors of a model fed arrivals = truth + uniform jitter (+ rare stalls)."""
    rng = np.random.default_rng(seed)
    model = model or ClockModel()
    device = 5000.0 + np.arange(n) / rate_hz
    truth = 1.8e9 + (device - device[0]) * (1 + drift_ppm * 1e-6)
    delay = rng.uniform(0, jitter_s, n)
    stalls = rng.random(n) < 0.01
    delay[stalls] += rng.uniform(0.005, 0.05, stalls.sum())
    err = np.empty(n)
    for i in range(n):
        model.update(device[i], truth[i] + delay[i])
        err[i] = model.stamp(device[i]) - truth[i]
    return err, delay


def test_jitter_and_drift_do_not_reach_the_stamps() -> None:
    model = ClockModel()
    err, delay = simulate(400 * 60, 400, 50.0, 0.002, model=model)
    late = err[400 * 10:]
    assert model.converged
    assert abs(model.state().drift_ppm - 50.0) < 2.0
    assert np.abs(late).max() < 50e-6  # jitter is 2 ms, stalls 50 ms
    assert np.abs(late).max() < 0.05 * delay.std()


def test_host_clock_step_restarts_the_model() -> None:
    model = ClockModel()
    simulate(400 * 5, 400, 0.0, 0.002, model=model)
    assert model.resets == 0
    model.update(5000.0 + 5.0, 1.8e9 + 5.0 - 1.0)  # host clock stepped back by 1 s
    assert model.resets == 1
    assert abs(model.stamp(5005.0) - (1.8e9 + 4.0)) < 1e-9
