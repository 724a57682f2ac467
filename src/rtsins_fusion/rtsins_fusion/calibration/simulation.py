"""Simulated calibration data whose truth is the paper's estimates (C-Tables 2-4, 6).

The truth is given in the paper's body frame (forward-right-down, as C-eq 6 uses it).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from rtsins_fusion.calibration.accel_models import (
    G_VIENNA_M_S2,
    PoseObservation,
    pose_from_samples,
    simulate_raw,
)

GON = np.pi / 200.0
MGON = GON / 1000.0
PPM = 1e-6

# C-Tables 2-4, full model I2 with the 24-position scheme
PAPER_I2_24 = np.array([
    -349.81e-3, -199.30e-3, -263.59e-3,
    19683 * PPM, -12914 * PPM, -5553 * PPM,
    -10.8 * MGON, -172.3 * MGON, -310.4 * MGON,
])
PAPER_I2_24_SIGMA = np.array([
    1.49e-3, 1.47e-3, 1.40e-3, 175 * PPM, 172 * PPM, 163 * PPM,
    28.0 * MGON, 27.4 * MGON, 29.2 * MGON,
])
# C-Table 6, M2 (full model, 24 positions)
PAPER_MOUNTING_M2_RAD = np.array([1.2465 * GON, -0.8364 * GON])
PAPER_MOUNTING_M2_SIGMA_RAD = np.array([0.0128 * GON, 0.0138 * GON])
# C-Section 4.1 / 3.1: noise per sample and samples per pose
PAPER_SIGMA_SAMPLE_M_S2 = 30e-3
PAPER_SAMPLES_PER_POSE = 250


def simulate_pose_samples(
    p9: np.ndarray, up_b: np.ndarray, rng: np.random.Generator,
    n_samples: int = PAPER_SAMPLES_PER_POSE, sigma_m_s2: float = PAPER_SIGMA_SAMPLE_M_S2,
    g_m_s2: float = G_VIENNA_M_S2,
) -> np.ndarray:
    """Raw samples (n, 3) of one static pose: C-eq 5 plus white noise."""
    raw = simulate_raw(p9, g_m_s2 * np.asarray(up_b)[None, :])
    return raw + sigma_m_s2 * rng.standard_normal((n_samples, 3))


def simulate_poses(
    p9: np.ndarray, poses: Mapping[str, np.ndarray], rng: np.random.Generator,
    n_samples: int = PAPER_SAMPLES_PER_POSE, sigma_m_s2: float = PAPER_SIGMA_SAMPLE_M_S2,
    g_m_s2: float = G_VIENNA_M_S2,
) -> list[PoseObservation]:
    """Pose observations (mean and variance of the mean) for a position scheme."""
    return [
        pose_from_samples(
            simulate_pose_samples(p9, up, rng, n_samples, sigma_m_s2, g_m_s2), name=name
        )
        for name, up in poses.items()
    ]


# --- tilted pole over a ground point (mounting calibration C-Section 3.2, evaluation 5.3) ---

def pole_attitude(tilt_rad: float, tilt_azimuth_rad: float, yaw_rad: float) -> np.ndarray:
    """C_p^n of a pole tilted by ``tilt_rad`` towards ``tilt_azimuth_rad`` (n-frame, NED).

    The pole's z axis (prism to tip) points down and away from the tilt direction, so the
    prism is displaced towards the azimuth. ``yaw_rad`` turns the pole about the vertical first.
    """
    from scipy.spatial.transform import Rotation

    # tilting the prism towards azimuth a is a rotation about the horizontal axis (-sin a, cos a)
    axis = np.array([-np.sin(tilt_azimuth_rad), np.cos(tilt_azimuth_rad), 0.0])
    r_tilt = Rotation.from_rotvec(-tilt_rad * axis)
    r_yaw = Rotation.from_rotvec(yaw_rad * np.array([0.0, 0.0, 1.0]))
    return (r_tilt * r_yaw).as_matrix()


def ring_positions(tilts_gon: tuple[float, ...], per_ring: int) -> list[tuple[float, float]]:
    """(tilt, azimuth) [rad] of an evenly distributed scheme (C-Section 5: 40 positions)."""
    out = []
    for j, t in enumerate(tilts_gon):
        for k in range(per_ring):
            out.append((t * GON, 2 * np.pi * (k + 0.5 * (j % 2)) / per_ring))
    return out


def simulate_tilted_positions(
    positions: list[tuple[float, float]],
    yaw_rad: np.ndarray,
    imu_truth_p9: np.ndarray,
    mounting_truth_rad: np.ndarray,
    pole_length_m: float,
    rng: np.random.Generator,
    sigma_prism_m: float,
    sigma_prism_up_m: float,
    sigma_glide_m: float,
    n_samples: int = PAPER_SAMPLES_PER_POSE,
    sigma_sample_m_s2: float = PAPER_SIGMA_SAMPLE_M_S2,
    g_m_s2: float = G_VIENNA_M_S2,
) -> dict[str, np.ndarray]:
    """Static tilted-pole positions: raw IMU samples, measured prism, true pole vectors.

    Returns a mapping with ``raw`` (k, n, 3) raw FRD samples, ``prism_t`` (k, 3) measured prism
    (t-frame ENU, noisy), ``tip_t`` (k, 3) true tip (ground point plus gliding), ``ground_t``
    (3,) known ground point, ``l_n`` (k, 3) true pole vectors, ``c_bn`` (k, 3, 3).
    """
    from rtsins_fusion.calibration.leveling import R_N_T, dcm_to_ref

    c_bp = dcm_to_ref(mounting_truth_rad[0], mounting_truth_rad[1])  # C_b^p
    l_p = np.array([0.0, 0.0, pole_length_m])
    ground_t = np.array([0.0, 0.0, 0.0])
    raw, prism, tips, l_ns, c_bns = [], [], [], [], []
    for (tilt, az), yaw in zip(positions, yaw_rad, strict=True):
        c_pn = pole_attitude(tilt, az, yaw)
        c_bn = c_pn @ c_bp
        f_b = c_bn.T @ np.array([0.0, 0.0, -g_m_s2])
        f_raw = simulate_raw(imu_truth_p9, f_b[None, :])[0]
        raw.append(f_raw + sigma_sample_m_s2 * rng.standard_normal((n_samples, 3)))
        l_n = c_pn @ l_p
        tip = ground_t + np.array([*(sigma_glide_m * rng.standard_normal(2)), 0.0])
        prism_true = tip - R_N_T @ l_n
        noise = np.array([sigma_prism_m, sigma_prism_m, sigma_prism_up_m])
        prism.append(prism_true + noise * rng.standard_normal(3))
        tips.append(tip)
        l_ns.append(l_n)
        c_bns.append(c_bn)
    return {
        "raw": np.array(raw), "prism_t": np.array(prism), "tip_t": np.array(tips),
        "ground_t": ground_t, "l_n": np.array(l_ns), "c_bn": np.array(c_bns),
    }
