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
