"""Messages <-> core types at the ROS boundary (REP-103/105 outside, the papers' frames inside).

Pure functions, no rclpy import: they read and write message objects by attribute, so the same
code serves the fusion node (rclpy messages from DDS) and offline processing (rclpy messages
deserialized from a bag). Both paths therefore hand the core bit-identical inputs.

Frames (docs/interfaces.md): ``imu_link``/``base_link`` are FLU, the core's body frame is FRD;
``rts_enu`` is the l-frame with y and z negated. Both changes are ``D = diag(1, -1, -1)``, a
rotation by pi about x, so a quaternion ``(w, x, y, z)`` maps to ``(w, x, -y, -z)`` and a
covariance ``P`` to ``D P D``. ``base_link`` is the IMU's body frame (origin at the IMU).
The attitude error of the core (``phi``, l-frame, ``C_true = Exp(phi) C_est``) becomes a
rotation error about the fixed ``rts_enu`` axes, which is what the orientation block of a
ROS pose covariance (rot x, rot y, rot z) holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from rtsins_fusion.core.filter import ATT, N_STATES, POS, VEL
from rtsins_fusion.core.frames import FLIP_YZ, flu_to_frd, l_to_enu, quaternion_to_matrix, skew
from rtsins_fusion.core.types import FusionOutput, ImuSample, RtsObservation

_D = np.diag(FLIP_YZ)
#: The filter output has no angular rate: twist.angular is zero with this variance (unknown).
UNKNOWN_VARIANCE = 1.0e6
LOCK_IN = 1  # rtsins_msgs/RtsObservation.LOCK_IN


class InputRejectedError(ValueError):
    """A message the boundary refuses before the core sees it; ``reason`` names the counter."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


# --- time ----------------------------------------------------------------------------------
def stamp_to_ns(stamp: Any) -> int:
    """Nanoseconds of a ``builtin_interfaces/Time``."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def stamp_to_s(stamp: Any) -> float:
    """Seconds (float) of a ``builtin_interfaces/Time``: the core's ``t_s``."""
    return stamp_to_ns(stamp) / 1e9


def s_to_ns(t_s: float) -> int:
    """Nanoseconds nearest to ``t_s`` (inverse of :func:`stamp_to_s` to the nanosecond)."""
    return round(t_s * 1e9)


def set_stamp(stamp: Any, t_ns: int) -> None:
    """Write ``t_ns`` into a ``builtin_interfaces/Time`` object."""
    stamp.sec, stamp.nanosec = divmod(int(t_ns), 1_000_000_000)


# --- inputs --------------------------------------------------------------------------------
def imu_from_msg(msg: Any) -> ImuSample:
    """``sensor_msgs/Imu`` (FLU, REP-145 specific force) -> core ``ImuSample`` (FRD).

    Values are passed on as they are (NaN included): the pipeline counts and drops bad ones.
    """
    w, a = msg.angular_velocity, msg.linear_acceleration
    return ImuSample(
        t_s=stamp_to_s(msg.header.stamp),
        gyro_rad_s=flu_to_frd(np.array([w.x, w.y, w.z], dtype=float)),
        accel_m_s2=flu_to_frd(np.array([a.x, a.y, a.z], dtype=float)),
    )


def rts_from_msg(msg: Any) -> RtsObservation:
    """``rtsins_msgs/RtsObservation`` -> core ``RtsObservation`` (both in the l-frame).

    A repeated distance (``distance_new`` false) is not a new observation: the epoch becomes
    angle-only. Sigmas that are not positive become NaN, so the core uses its defaults.

    Raises
    ------
    InputRejectedError
        ``rts_not_locked`` when the instrument was not locked on the prism (lock_state other
        than LOCK_IN): its angles do not point at the prism.
    """
    if int(msg.lock_state) != LOCK_IN:
        raise InputRejectedError("rts_not_locked", f"lock_state {msg.lock_state}")
    distance_valid = bool(msg.distance_valid) and bool(msg.distance_new)
    return RtsObservation(
        t_s=stamp_to_s(msg.header.stamp),
        hz_rad=float(msg.hz_rad),
        zenith_rad=float(msg.zenith_rad),
        slope_distance_m=float(msg.slope_distance_m) if distance_valid else math.nan,
        distance_valid=distance_valid,
        sigma_hz_rad=_sigma(msg.sigma_hz_rad),
        sigma_zenith_rad=_sigma(msg.sigma_zenith_rad),
        sigma_distance_m=_sigma(msg.sigma_distance_m),
    )


def _sigma(value: float) -> float:
    value = float(value)
    return value if math.isfinite(value) and value > 0.0 else math.nan


# --- outputs -------------------------------------------------------------------------------
def quaternion_enu_flu_xyzw(q_wxyz_l_frd: np.ndarray) -> tuple[float, float, float, float]:
    """Quaternion body FRD -> l (w, x, y, z) as ROS's FLU -> rts_enu (x, y, z, w)."""
    w, x, y, z = (float(v) for v in q_wxyz_l_frd)
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    return (x / norm, -y / norm, -z / norm, w / norm)


def pose_covariance_enu(out: FusionOutput) -> np.ndarray:
    """6x6 covariance (x, y, z, rot x, rot y, rot z) of the IMU pose in rts_enu."""
    J = np.zeros((6, N_STATES))
    J[0:3, POS] = _D
    J[3:6, ATT] = _D
    return _sym(J @ np.asarray(out.covariance) @ J.T)


def tip_pose_covariance_enu(out: FusionOutput) -> np.ndarray:
    """6x6 covariance of the tip position and the pole's attitude, rts_enu.

    The position block is the core's tip covariance; the cross block follows from
    ``tip = r + C l_bv`` with ``C l_bv = tip - r`` (F-eq C16), as the core computes it.
    """
    P = np.asarray(out.covariance)
    lever_l = np.asarray(out.tip_m) - np.asarray(out.position_m)
    J_tip = np.zeros((3, N_STATES))
    J_tip[:, ATT] = -skew(lever_l)
    J_tip[:, POS] = np.eye(3)
    cross = J_tip @ P[:, ATT]
    cov_l = np.zeros((6, 6))
    cov_l[0:3, 0:3] = np.asarray(out.tip_covariance_m2)
    cov_l[0:3, 3:6] = cross
    cov_l[3:6, 0:3] = cross.T
    cov_l[3:6, 3:6] = P[ATT, ATT]
    D6 = np.diag(np.concatenate([FLIP_YZ, FLIP_YZ]))
    return _sym(D6 @ cov_l @ D6)


def twist_flu(out: FusionOutput) -> tuple[np.ndarray, np.ndarray]:
    """Velocity in base_link (FLU) and the 6x6 twist covariance (angular part unknown)."""
    C = quaternion_to_matrix(np.asarray(out.quaternion_wxyz))
    J = _D @ C.T  # l -> body FRD -> FLU
    v = J @ np.asarray(out.velocity_m_s)
    cov = np.zeros((6, 6))
    cov[0:3, 0:3] = _sym(J @ np.asarray(out.covariance)[VEL, VEL] @ J.T)
    cov[3:6, 3:6] = np.eye(3) * UNKNOWN_VARIANCE
    return v, cov


def fill_odometry(msg: Any, out: FusionOutput, world_frame: str, body_frame: str) -> Any:
    """Fill a ``nav_msgs/Odometry`` with the output (pose of base_link in rts_enu)."""
    set_stamp(msg.header.stamp, s_to_ns(out.t_s))
    msg.header.frame_id = world_frame
    msg.child_frame_id = body_frame
    _set_xyz(msg.pose.pose.position, l_to_enu(out.position_m))
    _set_quaternion(msg.pose.pose.orientation, quaternion_enu_flu_xyzw(out.quaternion_wxyz))
    msg.pose.covariance = _flat36(pose_covariance_enu(out))
    v, twist_cov = twist_flu(out)
    _set_xyz(msg.twist.twist.linear, v)
    _set_xyz(msg.twist.twist.angular, np.zeros(3))
    msg.twist.covariance = _flat36(twist_cov)
    return msg


def fill_tip(msg: Any, out: FusionOutput, world_frame: str) -> Any:
    """Fill a ``geometry_msgs/PointStamped`` with the tip in rts_enu."""
    set_stamp(msg.header.stamp, s_to_ns(out.t_s))
    msg.header.frame_id = world_frame
    _set_xyz(msg.point, l_to_enu(out.tip_m))
    return msg


def fill_tip_covariance(msg: Any, out: FusionOutput, world_frame: str) -> Any:
    """Fill a ``geometry_msgs/PoseWithCovarianceStamped``: tip position, pole attitude."""
    set_stamp(msg.header.stamp, s_to_ns(out.t_s))
    msg.header.frame_id = world_frame
    _set_xyz(msg.pose.pose.position, l_to_enu(out.tip_m))
    _set_quaternion(msg.pose.pose.orientation, quaternion_enu_flu_xyzw(out.quaternion_wxyz))
    msg.pose.covariance = _flat36(tip_pose_covariance_enu(out))
    return msg


@dataclass(frozen=True)
class StatusCounters:
    """Counters since start that FilterStatus carries."""

    imu_samples: int = 0
    updates: int = 0
    rejected_observations: int = 0
    rejected_inputs: int = 0


def fill_status(
    msg: Any, out: FusionOutput, model: str, frame: str, counters: StatusCounters
) -> Any:
    """Fill an ``rtsins_msgs/FilterStatus`` (test report of the epoch, if any, and counters)."""
    set_stamp(msg.header.stamp, s_to_ns(out.t_s))
    msg.header.frame_id = frame
    msg.phase = str(out.phase)
    msg.ready = bool(out.ready)
    report = out.update
    msg.model = str(report.model) if report is not None else model
    if report is not None:
        msg.observation_names = [str(n) for n in report.names]
        msg.innovation = [float(v) for v in report.innovation]
        msg.innovation_sigma = [float(v) for v in report.innovation_sigma]
        msg.w_test = [float(v) for v in report.w_test]
        msg.w_threshold = float(report.w_threshold)
        msg.lom_statistic = float(report.lom_statistic)
        msg.lom_threshold = float(report.lom_threshold)
        msg.lom_rejected = bool(report.lom_rejected)
        msg.rejected = [bool(v) for v in report.rejected]
    else:
        msg.observation_names, msg.innovation, msg.innovation_sigma = [], [], []
        msg.w_test, msg.rejected = [], []
        msg.w_threshold = msg.lom_statistic = msg.lom_threshold = math.nan
        msg.lom_rejected = False
    msg.imu_samples = _u32(counters.imu_samples)
    msg.updates = _u32(counters.updates)
    msg.rejected_observations = _u32(counters.rejected_observations)
    msg.rejected_inputs = _u32(counters.rejected_inputs)
    return msg


# --- helpers -------------------------------------------------------------------------------
def _set_xyz(target: Any, v: np.ndarray) -> None:
    target.x, target.y, target.z = (float(v[0]), float(v[1]), float(v[2]))


def _set_quaternion(target: Any, xyzw: tuple[float, float, float, float]) -> None:
    target.x, target.y, target.z, target.w = xyzw


def _flat36(m: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(m, dtype=float).reshape(36)


def _sym(m: np.ndarray) -> np.ndarray:
    return 0.5 * (m + m.T)


def _u32(n: int) -> int:
    return max(0, min(int(n), 2**32 - 1))
