"""Compiled prediction step of the error-state EKF (F-eq 2, 5-7), numba where it exists.

One function, :func:`predict_members`, does what :meth:`BatchEKF.predict` does without earth
rotation, for every member of a batch, in place on the filter's buffers: the strapdown step
(F-eq 2: attitude by the exact exponential of the rate, the mean attitude rotating the
specific force, trapezoidal position) and ``P <- T P T^T + Q tau`` with ``T = I + A``,
``A = F tau`` (F-eq 5-7). ``T P T^T`` is formed as ``P + A P + (A P)^T + A P A^T`` on the
sparsity of ``A`` (rows 0-8 only: ``-C tau`` in the attitude/gyro-bias and velocity/accel-bias
blocks, ``-[f_l]x tau`` in velocity/attitude, ``I tau`` in position/velocity), about 1,500
multiply-adds instead of the 6,750 of two dense 15 x 15 products.

The same equations as the numpy paths of :mod:`rtsins_fusion.core.filter`, to rounding
(test_core_kernels; the regression test holds all results within 1e-9 either way).
Without numba (``SMARTPOLE_NO_NUMBA=1``, or a platform without wheels) :data:`ENABLED` is
False and the filter keeps its numpy paths.
"""

from __future__ import annotations

import math
import os

import numpy as np

try:  # numba is a requirement; the numpy paths stay for platforms without it
    if os.environ.get("SMARTPOLE_NO_NUMBA", "") not in ("", "0"):
        raise ImportError("disabled by SMARTPOLE_NO_NUMBA")
    from numba import njit
except ImportError:  # pragma: no cover - exercised with SMARTPOLE_NO_NUMBA=1
    njit = None

#: True when the compiled kernel is used (tests may switch it off to check the numpy paths).
ENABLED = njit is not None


def rodrigues(ux: float, uy: float, uz: float) -> tuple[float, ...]:
    """``Exp([u]x)`` in plain floats, row-major 9-tuple: ``I + a K + b K^2`` (Rodrigues).

    The attitude step of F-eq 2 with the exact exponential; plain Python for the numpy
    paths, compiled into the kernel (one source for both).
    """
    th2 = ux * ux + uy * uy + uz * uz
    if th2 < 1e-12:
        a, b = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
    else:
        th = math.sqrt(th2)
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th2
    d = 1.0 - b * th2  # K^2 = u u^T - th2 I
    bxy, bxz, byz = b * ux * uy, b * ux * uz, b * uy * uz
    return (d + b * ux * ux, bxy - a * uz, bxz + a * uy,
            bxy + a * uz, d + b * uy * uy, byz - a * ux,
            bxz - a * uy, byz + a * ux, d + b * uz * uz)


def _a_times(c: np.ndarray, fl: np.ndarray, dt: float, u: np.ndarray, out: np.ndarray) -> None:
    """``out = A u`` for the rows of ``A = F tau`` that are not zero (0-8), F-eq 5-7.

    ``A`` has ``-C tau`` in the attitude/gyro-bias and velocity/accel-bias blocks (``c`` the
    attitude at the start, row-major), ``-[f_l]x tau`` in velocity/attitude and ``I tau`` in
    position/velocity; ``u`` is a 15-vector (a column of ``P``, or of ``(A P)^T``).
    """
    f0, f1, f2 = fl[0], fl[1], fl[2]
    p0, p1, p2 = u[0], u[1], u[2]
    for i in range(3):
        ci0, ci1, ci2 = c[3 * i], c[3 * i + 1], c[3 * i + 2]
        out[i] = -dt * (ci0 * u[12] + ci1 * u[13] + ci2 * u[14])
        out[6 + i] = dt * u[3 + i]
        ba_part = ci0 * u[9] + ci1 * u[10] + ci2 * u[11]
        # -[f_l]x phi: rows (0, -f2, f1), (f2, 0, -f0), (-f1, f0, 0)
        if i == 0:
            sk = -f2 * p1 + f1 * p2
        elif i == 1:
            sk = f2 * p0 - f0 * p2
        else:
            sk = -f1 * p0 + f0 * p1
        out[3 + i] = -dt * (sk + ba_part)


if ENABLED:  # the kernel calls the compiled forms of both
    rodrigues_compiled = njit(cache=True)(rodrigues)
    _a_times = njit(cache=True)(_a_times)
else:  # pragma: no cover
    rodrigues_compiled = rodrigues


def _predict_members(
    x: np.ndarray, P: np.ndarray, gyro: np.ndarray, accel: np.ndarray, dt: float,
    g: np.ndarray, q: np.ndarray,
) -> bool:
    """Predict every member ``n`` of ``x`` (N, 24) and ``P`` (N, 15, 15) over ``dt``.

    ``x`` rows are the filter buffer ``[C (9, row-major) | v | r | omega_b | ba | bg]``;
    ``gyro`` and ``accel`` are (M, 3) raw samples with M = N (one per member) or M = 1 (one
    for all); ``g`` the l-frame gravity (3,), ``q`` the PSD diagonal of Q / tau (15,).
    Returns False, changing nothing, when a sample is not finite.
    """
    n_members = x.shape[0]
    m = gyro.shape[0]
    for k in range(m):
        for i in range(3):
            if not (math.isfinite(gyro[k, i]) and math.isfinite(accel[k, i])):
                return False
    c = np.empty(9)
    cn = np.empty(9)
    fl = np.empty(3)
    ap = np.empty((9, 15))
    b = np.empty((9, 9))
    col = np.empty(9)
    for n in range(n_members):
        s = n if m > 1 else 0
        xn = x[n]
        pn = P[n]
        for i in range(9):
            c[i] = xn[i]
        wx, wy, wz = gyro[s, 0] - xn[21], gyro[s, 1] - xn[22], gyro[s, 2] - xn[23]
        fx, fy, fz = accel[s, 0] - xn[18], accel[s, 1] - xn[19], accel[s, 2] - xn[20]
        e = rodrigues_compiled(wx * dt, wy * dt, wz * dt)
        for i in range(3):
            for j in range(3):
                cn[3 * i + j] = (c[3 * i] * e[j] + c[3 * i + 1] * e[3 + j]
                                 + c[3 * i + 2] * e[6 + j])
        # F-eq 2: the mean attitude rotates the specific force
        for i in range(3):
            fl[i] = 0.5 * ((c[3 * i] + cn[3 * i]) * fx + (c[3 * i + 1] + cn[3 * i + 1]) * fy
                           + (c[3 * i + 2] + cn[3 * i + 2]) * fz)
        for i in range(3):
            v0 = xn[9 + i]
            v1 = v0 + dt * (fl[i] + g[i])
            xn[12 + i] = xn[12 + i] + 0.5 * dt * (v0 + v1)
            xn[9 + i] = v1
        for i in range(9):
            xn[i] = cn[i]
        xn[15], xn[16], xn[17] = wx, wy, wz
        for j in range(15):  # A P (rows 0-8)
            _a_times(c, fl, dt, pn[:, j], col)
            ap[:, j] = col
        for k in range(9):  # A P A^T = A (A P)^T, rows and columns 0-8
            _a_times(c, fl, dt, ap[k, :], col)
            b[:, k] = col
        # P + AP + (AP)^T + A P A^T: symmetric by construction (P is)
        for r in range(9):
            for k in range(r, 9):
                val = pn[r, k] + ap[r, k] + ap[k, r] + 0.5 * (b[r, k] + b[k, r])
                pn[r, k] = val
                pn[k, r] = val
            for k in range(9, 15):
                val = pn[r, k] + ap[r, k]
                pn[r, k] = val
                pn[k, r] = val
        for k in range(15):
            pn[k, k] += q[k] * dt
    return True


predict_members = njit(cache=True)(_predict_members) if ENABLED else _predict_members


def _predict_run(
    x: np.ndarray, P: np.ndarray, t_s: float, stamps_s: np.ndarray, gyro: np.ndarray,
    accel: np.ndarray, g: np.ndarray, q: np.ndarray, x_before: np.ndarray,
    P_before: np.ndarray,
) -> float:
    """One filter (``x`` (1, 24), ``P`` (1, 15, 15) at ``t_s``) over consecutive samples.

    Sample ``k`` (``stamps_s[k]``, ``gyro[k]``, ``accel[k]``, already checked finite and
    later than the one before) is predicted over ``stamps_s[k] - t`` exactly as
    :meth:`BatchEKF.predict` does it one call at a time (``t += dt`` in the same float
    arithmetic); the state before it is saved in ``x_before[k]``, ``P_before[k]`` (the
    pipeline's rewind history). Returns the filter time after the last sample.
    """
    for k in range(stamps_s.shape[0]):
        x_before[k] = x
        P_before[k] = P
        dt = stamps_s[k] - t_s
        predict_members(x, P, gyro[k:k + 1], accel[k:k + 1], dt, g, q)
        t_s = t_s + dt
    return t_s


predict_run = njit(cache=True)(_predict_run) if ENABLED else _predict_run
_warm = not ENABLED


def warm_up() -> None:
    """Load (or compile) the kernel now: numba does it at the first call, 0.1-0.3 s (cached
    in ``__pycache__``; a first compile takes a few s), which must not fall on a live epoch."""
    global _warm
    if _warm:
        return
    x = np.zeros((1, 24))
    x[0, [0, 4, 8]] = 1.0
    predict_members(x, np.eye(15)[None].copy(), np.zeros((1, 3)), np.zeros((1, 3)), 0.0025,
                    np.zeros(3), np.zeros(15))
    predict_run(x, np.eye(15)[None].copy(), 0.0, np.full(1, 0.0025), np.zeros((1, 3)),
                np.zeros((1, 3)), np.zeros(3), np.zeros(15), np.empty((1, 1, 24)),
                np.empty((1, 1, 15, 15)))
    _warm = True
