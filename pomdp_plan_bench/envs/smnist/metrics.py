"""Plan-level scores for SMNIST, vectorized over a leading batch axis.

* pixel MSE of a plan against the target y = x1 + x2 (784 values in [0, 2]);
* PSNR = 10 log10(peak^2 / MSE) with peak = :data:`PSNR_PEAK` = 2.0, the range of the targets
  (so a plan of all zeros against an all-2 target has PSNR 0 dB; a perfect plan has +inf);
* pair identification: the plan is strictly nearer (MSE) to its own superposition than to each of
  K distractor superpositions (K = 99 other pairs of the same split, drawn from the episode seed).
  A blurry average of likely digits can have a low MSE yet sit as close to other pairs'
  superpositions as to its own; this score does not reward it. Chance level is 1 / (K + 1).
"""

from __future__ import annotations

import numpy as np

PSNR_PEAK = 2.0


def pixel_mse(plans: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """(..., 784) plans and targets -> (...) mean squared error per plan (float64)."""
    diff = np.asarray(plans, dtype=np.float64) - np.asarray(targets, dtype=np.float64)
    return np.mean(diff * diff, axis=-1)


def psnr(plans: np.ndarray, targets: np.ndarray, peak: float = PSNR_PEAK) -> np.ndarray:
    """(..., 784) -> (...) PSNR in dB with the given peak value; +inf where the plan is exact."""
    mse = pixel_mse(plans, targets)
    with np.errstate(divide="ignore"):
        return 10.0 * np.log10(peak * peak / mse)


def pair_identified(plans: np.ndarray, targets: np.ndarray, distractors: np.ndarray) -> np.ndarray:
    """(..., 784) plans and targets, (..., K, 784) distractors -> (...) bool: own target strictly nearest."""
    own = pixel_mse(plans, targets)  # (...)
    others = pixel_mse(np.asarray(plans)[..., None, :], distractors)  # (..., K)
    return own < others.min(axis=-1)


def pair_identification_accuracy(plans: np.ndarray, targets: np.ndarray, distractors: np.ndarray) -> float:
    """(N, 784), (N, 784), (N, K, 784) -> fraction of plans that identify their own pair."""
    return float(np.mean(pair_identified(plans, targets, distractors)))


def mean_superposition(images: np.ndarray) -> np.ndarray:
    """(N, 28, 28) uint8 digits -> (784,) float32: the expected x1 + x2 over random pairs (2 x mean digit).

    The best plan a memoryless agent can emit under MSE; the reference the tests and scoring use.
    """
    return (2.0 * images.reshape(images.shape[0], -1).mean(axis=0) / 255.0).astype(np.float32)
