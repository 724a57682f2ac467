"""The numbers of one fusion output from one filter state, compiled where numba exists.

:func:`output_values` gives what an output carries besides the state itself: the pole tip
and its covariance (F-eq C15-C16, ``J P J^T`` with ``J = [-[C l_bv]x, 0, I, 0, 0]``), the
attitude as a quaternion (Shepperd's method, w >= 0) and the pole's tilt. It is called for
every output (50 Hz live, ~1,500 per 30 s bag offline), so it is one compiled call instead of
a dozen small numpy ones; without numba (``SMARTPOLE_NO_NUMBA=1``) it is made of
:func:`~rtsins_fusion.core.tip.tip_point_one`, :func:`~rtsins_fusion.core.frames.
matrix_to_quaternion` and :func:`~rtsins_fusion.core.tip.tilt_angle_one`, which give the same
numbers to rounding (test_core_kernels).
"""

from __future__ import annotations

import math

import numpy as np

from rtsins_fusion.core import kernels
from rtsins_fusion.core.frames import _shepperd, matrix_to_quaternion
from rtsins_fusion.core.tip import tilt_angle_one, tip_point_one

# Shepperd's method, one source: frames' plain-float function, compiled for the kernel
_quaternion = kernels.njit(cache=True)(_shepperd) if kernels.ENABLED else _shepperd


def _values_numpy(
    C: np.ndarray, r: np.ndarray, P: np.ndarray, tip_b: np.ndarray, axis_b: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    tip, tip_cov = tip_point_one(C, r, P, tip_b)
    return tip, tip_cov, matrix_to_quaternion(C), tilt_angle_one(C, axis_b)


def _values_compiled(
    C: np.ndarray, r: np.ndarray, P: np.ndarray, tip_b: np.ndarray, axis_b: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    u = np.empty(3)  # the lever arm body -> tip in the l-frame, C l_bv
    for i in range(3):
        u[i] = C[i, 0] * tip_b[0] + C[i, 1] * tip_b[1] + C[i, 2] * tip_b[2]
    tip = np.empty(3)
    for i in range(3):
        tip[i] = r[i] + u[i]
    S = np.array([[0.0, u[2], -u[1]], [-u[2], 0.0, u[0]], [u[1], -u[0], 0.0]])  # -[u]x
    # J P on the columns J needs (attitude 0-2, position 6-8), then (J P) J^T
    JP = np.empty((3, 6))
    for i in range(3):
        for c in range(6):
            col = c if c < 3 else c + 3
            JP[i, c] = S[i, 0] * P[0, col] + S[i, 1] * P[1, col] + S[i, 2] * P[2, col] \
                + P[6 + i, col]
    cov = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            cov[i, j] = JP[i, 0] * S[j, 0] + JP[i, 1] * S[j, 1] + JP[i, 2] * S[j, 2] \
                + JP[i, 3 + j]
    tip_cov = 0.5 * (cov + cov.T)
    w, x, y, z = _quaternion((C[0, 0], C[0, 1], C[0, 2], C[1, 0], C[1, 1], C[1, 2],
                              C[2, 0], C[2, 1], C[2, 2]))
    q = np.empty(4)
    q[0], q[1], q[2], q[3] = w, x, y, z
    cos_tilt = C[2, 0] * axis_b[0] + C[2, 1] * axis_b[1] + C[2, 2] * axis_b[2]
    tilt = math.acos(min(1.0, max(-1.0, cos_tilt)))
    return tip, tip_cov, q, tilt


if kernels.ENABLED:
    output_values = kernels.njit(cache=True)(_values_compiled)
else:  # pragma: no cover - exercised with SMARTPOLE_NO_NUMBA=1
    output_values = _values_numpy
output_values.__doc__ = """Tip (3,), tip covariance (3, 3), quaternion (w, x, y, z) and tilt
(rad) of one state: attitude ``C`` (3, 3), position ``r`` (3,), covariance ``P`` (15, 15),
tip vector ``tip_b`` and unit pole axis ``axis_b`` in the body frame (F-eq C15-C16)."""


def warm_up() -> None:
    """Load (or compile) the compiled form now, not at the first live output."""
    C = np.eye(3)
    output_values(C, np.zeros(3), np.eye(15), np.array([0.0, 0.0, 1.0]),
                  np.array([0.0, 0.0, 1.0]))
