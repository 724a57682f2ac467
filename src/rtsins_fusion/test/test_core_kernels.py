"""The compiled prediction kernel against the numpy paths it replaces (core/kernels.py).

Same equations (F-eq 2, 5-7), so the same numbers to rounding: for one filter, for a batch
with one sample for all members and with a sample per member, and at large rates (the
Rodrigues branch) and tiny ones (its series branch). A non-finite sample is refused with the
state untouched, as by the numpy paths.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rtsins_fusion.core import kernels
from rtsins_fusion.core.filter import FilterInputError
from rtsins_fusion.core.simulation import Scenario, default_p0, init_from_truth, truth_at

pytestmark = pytest.mark.skipif(not kernels.ENABLED, reason="numba is not available")


def _batch(n: int, seed: int = 5):
    scn = Scenario()
    cfg = scn.fusion_config()
    tr = truth_at(scn, np.full(n, 1.0))
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, 15, 15)) * 1e-3
    P0 = default_p0(cfg, math.radians(2.0)) + A @ A.transpose(0, 2, 1)
    ekf = init_from_truth(tr.C, tr.r_m, tr.v_m_s, P0, rng.standard_normal((n, 15)), 1.0, cfg)
    ekf.ba = rng.normal(size=(n, 3)) * 1e-3
    ekf.bg = rng.normal(size=(n, 3)) * 1e-4
    return ekf, rng


def _run(ekf, samples, compiled: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(kernels, "ENABLED", compiled)
    for g, a, dt in samples:
        ekf.predict(g, a, dt)


def _samples(rng, n_steps: int, shape: tuple[int, ...], rate_rad_s: float):
    out = []
    for _ in range(n_steps):
        g = rng.normal(size=shape) * rate_rad_s
        a = np.array([0.0, 0.0, -9.81]) + rng.normal(size=shape)
        out.append((g, a, 0.0025 * (1.0 + 0.1 * rng.uniform(-1.0, 1.0))))
    return out


@pytest.mark.parametrize(("n", "per_member"), [(1, False), (12, False), (12, True)])
@pytest.mark.parametrize("rate_rad_s", [3.0, 1e-6])
def test_kernel_equals_numpy(n, per_member, rate_rad_s, monkeypatch):
    ekf, rng = _batch(n)
    other = ekf.select(np.arange(n))
    samples = _samples(rng, 300, (n, 3) if per_member else (3,), rate_rad_s)
    _run(ekf, samples, True, monkeypatch)
    _run(other, samples, False, monkeypatch)
    for name in ("C", "v", "r", "ba", "bg", "omega_b"):
        np.testing.assert_allclose(getattr(ekf, name), getattr(other, name), rtol=1e-12,
                                   atol=1e-12, err_msg=name)
    np.testing.assert_allclose(ekf.P, other.P, rtol=1e-10, atol=1e-18)
    np.testing.assert_array_equal(ekf.P, ekf.P.transpose(0, 2, 1))  # symmetric by construction
    assert ekf.t_s == other.t_s
    assert np.all(np.linalg.eigvalsh(ekf.P) > 0.0)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_kernel_refuses_a_non_finite_sample_and_keeps_the_state(bad, monkeypatch):
    monkeypatch.setattr(kernels, "ENABLED", True)
    ekf, _ = _batch(3)
    x, P, t = ekf._x.copy(), ekf.P.copy(), ekf.t_s
    gyro = np.zeros((3, 3))
    gyro[2, 1] = bad
    with pytest.raises(FilterInputError):
        ekf.predict(gyro, np.zeros((3, 3)), 0.0025)
    with pytest.raises(FilterInputError):
        ekf.predict(np.zeros((2, 3)), np.zeros((2, 3)), 0.0025)  # neither 1 nor N samples
    np.testing.assert_array_equal(ekf._x, x)
    np.testing.assert_array_equal(ekf.P, P)
    assert ekf.t_s == t


def test_kernel_works_on_a_covariance_that_is_not_its_own_buffer(monkeypatch):
    ekf, _ = _batch(2)
    other = ekf.select([0, 1])
    ekf.P = np.asfortranarray(ekf.P)  # a layout the kernel does not take: copied, not corrupted
    sample = (np.array([0.1, -0.2, 0.3]), np.array([0.0, 0.0, -9.81]), 0.0025)
    _run(ekf, [sample], True, monkeypatch)
    _run(other, [sample], False, monkeypatch)
    assert ekf.P.flags.c_contiguous
    np.testing.assert_allclose(ekf.P, other.P, rtol=1e-10, atol=1e-18)


@pytest.mark.parametrize("yaw_deg", [0.0, 100.0, 179.0, -90.0])
@pytest.mark.parametrize("roll_deg", [0.0, 30.0, 175.0])
def test_compiled_output_values_equal_the_numpy_ones(yaw_deg, roll_deg):
    """Tip and its covariance (F-eq C16), quaternion (every branch of Shepperd's method:
    trace, x, y and z largest) and tilt of the compiled output against the numpy functions."""
    from rtsins_fusion.core.frames import euler_to_matrix, matrix_to_quaternion
    from rtsins_fusion.core.output_values import output_values
    from rtsins_fusion.core.tip import pole_axis, tilt_angle_one, tip_point_one

    rng = np.random.default_rng(int(yaw_deg + 1000 * roll_deg) % 2**32)
    C = euler_to_matrix(np.radians([roll_deg]), np.radians([12.0]), np.radians([yaw_deg]))[0]
    r = rng.normal(size=3) * 10.0
    A = rng.normal(size=(15, 15)) * 1e-2
    P = A @ A.T
    tip_b, lever_b = np.array([0.01, -0.02, 1.8]), np.array([0.0, 0.0, -0.2])
    axis_b = pole_axis(lever_b, tip_b)
    tip, tip_cov, q, tilt = output_values(C, r, P, tip_b, axis_b)
    tip_np, tip_cov_np = tip_point_one(C, r, P, tip_b)
    np.testing.assert_allclose(tip, tip_np, rtol=0, atol=1e-14)
    np.testing.assert_allclose(tip_cov, tip_cov_np, rtol=1e-13, atol=1e-18)
    assert np.array_equal(tip_cov, tip_cov.T)
    np.testing.assert_array_equal(q, matrix_to_quaternion(C))  # the same operations
    assert tilt == pytest.approx(tilt_angle_one(C, axis_b), abs=1e-15)
