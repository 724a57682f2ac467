"""Adjustment sensitivity algorithm: which extra poses most reduce chosen variances.

C-eq 21-22 and C-Algorithm A1. The expected VCM of the parameters for a set of poses is
Sigma_xx = (A' (B Sigma_ll B')^-1 A)^-1 at approximate parameters; each condition of C-eq 12
has its own observations, so adding a pose adds one rank-one term to the normal matrix.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from rtsins_fusion.calibration.accel_models import (
    G_VIENNA_M_S2,
    MODELS,
    PARAM_NAMES,
    design_matrices,
    simulate_raw,
)


@dataclass
class DesignStep:
    """One greedy step: the pose added, its score and the target sigmas afterwards."""

    added: str
    score: float  # mean relative variance reduction over the targets (C-eq 22)
    sigmas_after: dict[str, float]


@dataclass
class DesignResult:
    """Outcome of Algorithm A1."""

    base: list[str]
    steps: list[DesignStep]
    sigmas_before: dict[str, float]
    first_improvement: np.ndarray  # (n_candidates, u): I_i^k of the first iteration
    candidate_names: list[str]
    param_names: tuple[str, ...]
    stop_reason: str

    @property
    def final_poses(self) -> list[str]:
        """Base poses plus the added ones (repeats allowed: measured again)."""
        return self.base + [s.added for s in self.steps]


def _rows(model: str, p9: np.ndarray, ups: np.ndarray, sigma_ll: np.ndarray, g_m_s2: float):
    raw = simulate_raw(p9, g_m_s2 * ups)
    a, b = design_matrices(model, p9, raw, g_m_s2)
    q = np.array([b[i, 3 * i : 3 * i + 3] @ sigma_ll @ b[i, 3 * i : 3 * i + 3]
                  for i in range(len(ups))])
    return a, q


def improvement_matrix(n0: np.ndarray, a_c: np.ndarray, q_c: np.ndarray) -> np.ndarray:
    """I_i^k = 1 - Sigma_i(k,k) / Sigma_0(k,k) for every candidate i (C-eq 22)."""
    s0 = np.diag(np.linalg.inv(n0))
    out = np.empty((a_c.shape[0], n0.shape[0]))
    for i in range(a_c.shape[0]):
        si = np.diag(np.linalg.inv(n0 + np.outer(a_c[i], a_c[i]) / q_c[i]))
        out[i] = 1.0 - si / s0
    return out


def adjustment_sensitivity(
    base: Mapping[str, np.ndarray],
    candidates: Mapping[str, np.ndarray],
    p9: np.ndarray,
    sigma_ll_m2_s4: np.ndarray,
    targets: Sequence[str] = ("alpha_zx", "alpha_zy"),
    model: str = "I2",
    max_added: int = 8,
    min_score: float = 0.0,
    g_m_s2: float = G_VIENNA_M_S2,
) -> DesignResult:
    """Greedy pose design by C-Algorithm A1.

    Parameters
    ----------
    base : the starting scheme L0 (name -> up vector in the sensor frame)
    candidates : the candidate set Lc (may include L0: a repeat is a second measurement)
    p9 : approximate calibration parameters (C-eq 5)
    sigma_ll_m2_s4 : 3x3 covariance of one pose mean
    targets : parameter names whose variances are to be reduced
    max_added, min_score : exit criteria (number of added poses, minimal mean improvement)
    """
    names = PARAM_NAMES[: MODELS[model]]
    unknown = [t for t in targets if t not in names]
    if unknown:
        raise ValueError(f"targets {unknown} are not parameters of {model} ({names})")
    k_idx = [names.index(t) for t in targets]
    a0, q0 = _rows(model, p9, np.array(list(base.values())), sigma_ll_m2_s4, g_m_s2)
    a_c, q_c = _rows(model, p9, np.array(list(candidates.values())), sigma_ll_m2_s4, g_m_s2)
    cand_names = list(candidates)
    n_mat = a0.T @ (a0 / q0[:, None])
    sig0 = np.sqrt(np.diag(np.linalg.inv(n_mat)))
    first = improvement_matrix(n_mat, a_c, q_c)
    steps: list[DesignStep] = []
    stop = f"reached {max_added} added poses"
    imp = first
    for _ in range(max_added):
        score = imp[:, k_idx].mean(axis=1)
        best = int(np.argmax(score))
        if score[best] <= min_score:
            stop = f"best improvement {score[best]:.4f} <= {min_score}"
            break
        n_mat = n_mat + np.outer(a_c[best], a_c[best]) / q_c[best]
        sig = np.sqrt(np.diag(np.linalg.inv(n_mat)))
        steps.append(DesignStep(cand_names[best], float(score[best]),
                                {t: float(sig[k]) for t, k in zip(targets, k_idx, strict=True)}))
        imp = improvement_matrix(n_mat, a_c, q_c)
    return DesignResult(
        base=list(base), steps=steps,
        sigmas_before={t: float(sig0[k]) for t, k in zip(targets, k_idx, strict=True)},
        first_improvement=first, candidate_names=cand_names, param_names=names,
        stop_reason=stop,
    )
