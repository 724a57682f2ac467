"""Rotations, Euler angles, the l-frame and units (F-eq 1).

All functions accept a leading batch dimension where it is natural: vectors ``(..., 3)``,
matrices ``(..., 3, 3)``. Body frame is forward-right-down (FRD), l-frame x to the Hz zero,
y to the right, z down along gravity. Euler angles are the paper's roll, pitch, yaw (ZYX):
``C_b^l = Rz(yaw) Ry(pitch) Rx(roll)``; they are only used for reporting, never as a state.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

GON_TO_RAD = math.pi / 200.0
RAD_TO_GON = 200.0 / math.pi
#: diagonal that maps l <-> rts_enu and FRD <-> FLU (interfaces.md)
FLIP_YZ = np.array([1.0, -1.0, -1.0])


def gon_to_rad(gon: float | np.ndarray) -> float | np.ndarray:
    """Convert gon (400 to the circle) to radians."""
    return gon * GON_TO_RAD


def rad_to_gon(rad: float | np.ndarray) -> float | np.ndarray:
    """Convert radians to gon."""
    return rad * RAD_TO_GON


def wrap_pi(angle_rad: float | np.ndarray) -> float | np.ndarray:
    """Wrap an angle to [-pi, pi)."""
    return (np.asarray(angle_rad) + math.pi) % (2.0 * math.pi) - math.pi


def skew(v: np.ndarray) -> np.ndarray:
    """Skew-symmetric matrix ``[v]x`` with ``[v]x @ u == cross(v, u)``; shape (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    out = np.zeros((*v.shape[:-1], 3, 3))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def exp_so3(phi: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (Rodrigues), exact for any angle; (..., 3, 3)."""
    phi = np.asarray(phi, dtype=float)
    theta2 = np.sum(phi * phi, axis=-1)
    theta = np.sqrt(theta2)
    small = theta < 1e-6
    safe = np.where(small, 1.0, theta)
    # series below 1e-6 rad: sin(t)/t = 1 - t^2/6, (1 - cos t)/t^2 = 1/2 - t^2/24
    a = np.where(small, 1.0 - theta2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0, (1.0 - np.cos(safe)) / (safe * safe))
    k = skew(phi)
    return np.eye(3) + a[..., None, None] * k + b[..., None, None] * (k @ k)


def log_so3(C: np.ndarray) -> np.ndarray:
    """Rotation vector of a rotation matrix (inverse of :func:`exp_so3`); (..., 3)."""
    C = np.asarray(C, dtype=float)
    flat = C.reshape(-1, 3, 3)
    cos_t = np.clip((np.trace(flat, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    theta = np.arccos(cos_t)
    w = np.stack(
        [
            flat[:, 2, 1] - flat[:, 1, 2],
            flat[:, 0, 2] - flat[:, 2, 0],
            flat[:, 1, 0] - flat[:, 0, 1],
        ],
        axis=-1,
    )
    sin_t = np.sin(theta)
    small = sin_t < 1e-6
    factor = np.where(small, 0.5 + theta**2 / 12.0, theta / (2.0 * np.where(small, 1.0, sin_t)))
    out = factor[:, None] * w
    # near pi the antisymmetric part vanishes: take the axis from the symmetric part
    for i in np.nonzero(small & (cos_t < 0.0))[0]:
        m = flat[i]
        axis = np.sqrt(np.clip((np.diag(m) + 1.0) / 2.0, 0.0, None))
        k = int(np.argmax(axis))
        for j in range(3):
            if j != k:
                axis[j] = math.copysign(axis[j], m[k, j] + m[j, k])
        out[i] = axis / np.linalg.norm(axis) * theta[i]
    return out.reshape(*C.shape[:-2], 3)


def rot_x(a: float | np.ndarray) -> np.ndarray:
    """Rotation about x by ``a`` rad (active, body to reference)."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros((*a.shape, 3, 3))
    out[..., 0, 0] = 1.0
    out[..., 1, 1], out[..., 1, 2], out[..., 2, 1], out[..., 2, 2] = c, -s, s, c
    return out


def rot_y(a: float | np.ndarray) -> np.ndarray:
    """Rotation about y by ``a`` rad."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros((*a.shape, 3, 3))
    out[..., 1, 1] = 1.0
    out[..., 0, 0], out[..., 0, 2], out[..., 2, 0], out[..., 2, 2] = c, s, -s, c
    return out


def rot_z(a: float | np.ndarray) -> np.ndarray:
    """Rotation about z by ``a`` rad."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros((*a.shape, 3, 3))
    out[..., 2, 2] = 1.0
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = c, -s, s, c
    return out


def euler_to_matrix(roll_rad, pitch_rad, yaw_rad) -> np.ndarray:
    """``C_b^l = Rz(yaw) Ry(pitch) Rx(roll)`` (ZYX, the paper's roll/pitch/yaw)."""
    return rot_z(yaw_rad) @ rot_y(pitch_rad) @ rot_x(roll_rad)


def matrix_to_euler(C: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (rad) of ``C_b^l``; (..., 3). Singular only at pitch = +-90 deg."""
    C = np.asarray(C, dtype=float)
    roll = np.arctan2(C[..., 2, 1], C[..., 2, 2])
    pitch = -np.arcsin(np.clip(C[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(C[..., 1, 0], C[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


def _shepperd(m: Sequence[float]) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z), w >= 0, of a row-major 3x3 rotation in plain floats (also
    compiled by :mod:`rtsins_fusion.core.output_values`, given a 9-tuple)."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m
    tr = m00 + m11 + m22
    k, best = 0, tr  # the first largest of (tr, m00, m11, m22), as argmax
    if m00 > best:
        k, best = 1, m00
    if m11 > best:
        k, best = 2, m11
    if m22 > best:
        k = 3
    if k == 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif k == 1:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif k == 2:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    return q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])


def matrix_to_quaternion(C: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix (Shepperd's method)."""
    C = np.asarray(C, dtype=float)
    flat = C.reshape(-1, 9).tolist()
    out = np.array([_shepperd(m) for m in flat]).reshape(-1, 4)
    return out.reshape(*C.shape[:-2], 4)


def quaternion_to_matrix(q_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion (w, x, y, z); normalised first."""
    q = np.asarray(q_wxyz, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty((*q.shape[:-1], 3, 3))
    out[..., 0, 0] = 1 - 2 * (y * y + z * z)
    out[..., 0, 1] = 2 * (x * y - w * z)
    out[..., 0, 2] = 2 * (x * z + w * y)
    out[..., 1, 0] = 2 * (x * y + w * z)
    out[..., 1, 1] = 1 - 2 * (x * x + z * z)
    out[..., 1, 2] = 2 * (y * z - w * x)
    out[..., 2, 0] = 2 * (x * z - w * y)
    out[..., 2, 1] = 2 * (y * z + w * x)
    out[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return out


def c_t_to_l(alpha0_rad: float) -> np.ndarray:
    """``C_t^l`` of F-eq 1: rotation by the orientation unknown alpha0 (t-frame NED to l)."""
    c, s = math.cos(alpha0_rad), math.sin(alpha0_rad)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def l_to_enu(v_l: np.ndarray) -> np.ndarray:
    """l-frame (x Hz zero, y right, z down) to ``rts_enu`` (x Hz zero, y left, z up)."""
    return np.asarray(v_l, dtype=float) * FLIP_YZ


def enu_to_l(v_enu: np.ndarray) -> np.ndarray:
    """``rts_enu`` to l-frame (the same diagonal, its own inverse)."""
    return np.asarray(v_enu, dtype=float) * FLIP_YZ


def frd_to_flu(v_frd: np.ndarray) -> np.ndarray:
    """Body FRD to FLU (REP-103 ``base_link``/``imu_link``)."""
    return np.asarray(v_frd, dtype=float) * FLIP_YZ


def flu_to_frd(v_flu: np.ndarray) -> np.ndarray:
    """Body FLU to FRD."""
    return np.asarray(v_flu, dtype=float) * FLIP_YZ


def attitude_l_frd_to_enu_flu(C_b_l: np.ndarray) -> np.ndarray:
    """Attitude FRD->l expressed as FLU->rts_enu: ``diag(1,-1,-1) C diag(1,-1,-1)``."""
    return (FLIP_YZ[:, None] * np.asarray(C_b_l)) * FLIP_YZ[None, :]
