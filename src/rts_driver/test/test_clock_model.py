"""The host/instrument clock fit: drift and offset from noisy, late-biased stamps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rts_driver.clock_model import ClockModel


def _stamps(
    drift_ppm: float, n: int, seed: int = 1, true_epochs: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Host stamps with 0.1 ms jitter and 10 % late outliers; instrument time in whole ms."""
    rng = np.random.default_rng(seed)
    # irregular epochs, as polls are: regular ones would alias with the ms rounding
    host_true_s = 1.8e9 + np.cumsum(rng.uniform(0.03, 0.07, n))
    instrument_s = (
        np.round((5000.0 + (host_true_s - host_true_s[0]) * (1 + drift_ppm * 1e-6)) * 1e3) / 1e3
    )
    if true_epochs:
        return instrument_s, host_true_s
    host_s = host_true_s + rng.normal(0.0, 1e-4, n)
    late = rng.random(n) < 0.1
    host_s[late] += rng.exponential(0.02, late.sum())  # a descheduled reader is late, never early
    return instrument_s, host_s


@pytest.mark.parametrize("drift_ppm", [-80.0, 0.0, 35.0, 1000.0])
def test_fit_recovers_drift_despite_late_stamps(drift_ppm: float) -> None:
    model = ClockModel(window=600)
    instrument_s, host_s = _stamps(drift_ppm, 600)
    for i_s, h_s in zip(instrument_s, host_s, strict=True):
        model.add(float(i_s), float(h_s))
    fit = model.fit
    assert fit.drift_ppm == pytest.approx(drift_ppm, abs=5.0)
    assert fit.residual_rms_s < 0.5e-3
    assert fit.n_used < fit.n_pairs  # the late ones were left out
    # the inverse maps instrument time back to host time within a millisecond
    mid = 300
    true_host = _stamps(drift_ppm, 600, true_epochs=True)[1][mid]
    assert model.host_time(float(instrument_s[mid])) == pytest.approx(true_host, abs=1e-3)


def test_not_reported_before_enough_pairs() -> None:
    model = ClockModel(min_pairs=20)
    for k in range(10):
        model.add(5000.0 + k * 0.05, 1.8e9 + k * 0.05)
    assert math.isnan(model.fit.drift_ppm)
    assert math.isnan(model.host_time(5000.2))


def test_instrument_restart_resets_the_fit() -> None:
    model = ClockModel(min_pairs=5)
    for k in range(50):
        model.add(5000.0 + k * 0.05, 1.8e9 + k * 0.05)
    assert model.fit.resets == 0
    model.add(3.0, 1.8e9 + 2.6)  # SYSTIME back near zero: the instrument was power-cycled
    assert model.fit.resets == 1
    assert model.fit.n_pairs == 1


def test_non_finite_pairs_are_counted_not_used() -> None:
    model = ClockModel()
    assert not model.add(math.nan, 1.8e9)
    assert not model.add(5000.0, math.inf)
    assert model.fit.rejected == 2 and model.fit.n_pairs == 0
