"""SMNIST plan metrics and episode generation (pure numpy, no env)."""

import numpy as np
import pytest

from pomdp_plan_bench.envs.smnist import metrics
from pomdp_plan_bench.envs.smnist.pairs import (
    bilinear_matrix,
    draw_distractor_pairs,
    draw_pair,
    generate_episode,
    subset_indices,
    superpose,
    upscale,
)


def test_mse_and_psnr_values():
    target = np.full(784, 2.0, dtype=np.float32)
    zeros = np.zeros(784, dtype=np.float32)
    assert metrics.pixel_mse(zeros, target) == pytest.approx(4.0)
    assert metrics.psnr(zeros, target) == pytest.approx(0.0)  # peak 2.0: the full-range error is 0 dB
    assert metrics.psnr(target, target) == np.inf
    half = np.full(784, 1.8, dtype=np.float32)  # MSE 0.04 -> 10 log10(4 / 0.04) = 20 dB
    assert metrics.psnr(half, target) == pytest.approx(20.0, abs=1e-4)
    batch = np.stack([zeros, half, target])
    np.testing.assert_allclose(metrics.pixel_mse(batch, target), [4.0, 0.04, 0.0], atol=1e-6)


def test_pair_identification_vectorized():
    rng = np.random.default_rng(0)
    targets = rng.random((5, 784)) * 2
    distractors = rng.random((5, 99, 784)) * 2
    assert metrics.pair_identified(targets, targets, distractors).all()
    # A plan equal to one distractor is nearer to it than to its own target.
    plans = distractors[:, 7].copy()
    assert not metrics.pair_identified(plans, targets, distractors).any()
    # A tie (own target among the distractors) does not count.
    distractors[:, 3] = targets
    assert not metrics.pair_identified(targets, targets, distractors).any()
    assert metrics.pair_identification_accuracy(targets, targets, distractors) == 0.0
    assert metrics.pair_identified(targets[0], targets[0], distractors[0, :3]).shape == ()


def test_mean_superposition_is_twice_the_mean_digit():
    images = np.stack([np.zeros((28, 28)), np.full((28, 28), 255)]).astype(np.uint8)
    np.testing.assert_allclose(metrics.mean_superposition(images), np.ones(784))


def test_bilinear_matches_half_pixel_weights():
    # 2x upscaling with half-pixel centres: out[0] = in[0], out[1] = .75 in[0] + .25 in[1], out[2] = .25 in[0] + .75 in[1]
    m = bilinear_matrix(56)
    np.testing.assert_allclose(m[:3, :2], [[1.0, 0.0], [0.75, 0.25], [0.25, 0.75]])
    np.testing.assert_allclose(m[-1, -1], 1.0)
    for side in (42, 56, 100):
        np.testing.assert_allclose(bilinear_matrix(side).sum(axis=1), 1.0)


def test_bilinear_matches_torch():
    torch = pytest.importorskip("torch")
    x = np.random.default_rng(0).random((2, 28, 28)).astype(np.float32)
    for side in (42, 56):
        ref = torch.nn.functional.interpolate(
            torch.from_numpy(x)[:, None], size=(side, side), mode="bilinear", align_corners=False
        )[:, 0].numpy()
        np.testing.assert_allclose(upscale(x, side), ref, atol=1e-5)


def _upscale_by_python_floats(image: np.ndarray, side: int) -> np.ndarray:
    """The bilinear upscale in plain Python floats (IEEE double, one rounding per operation, never fused)."""
    m = bilinear_matrix(side)
    taps = [[(k, float(m[i, k])) for k in np.flatnonzero(m[i])] for i in range(side)]
    x = image.astype(np.float64).tolist()
    rows = [[_sum_two([w * x[k][c] for k, w in taps[i]]) for c in range(28)] for i in range(side)]
    out = [[_sum_two([w * rows[r][k] for k, w in taps[j]]) for j in range(side)] for r in range(side)]
    return np.clip(np.array(out), 0.0, 1.0).astype(np.float32)


def _sum_two(terms: list[float]) -> float:
    return terms[0] + terms[1] if len(terms) == 2 else terms[0] + 0.0


def test_upscale_is_plain_double_arithmetic_bit_for_bit():
    # The 3.5k and 6.2k dataset checksums must not depend on the CPU: a BLAS product may fuse
    # multiply-adds on one machine and not another (1,129 of the 6.35 M upscaled train values at
    # 42x42 differed on this suite's build machine), so upscale must equal unfused double arithmetic.
    raw = np.random.default_rng(0).integers(0, 256, (3, 28, 28), dtype=np.uint8)
    digits = raw.astype(np.float32) / np.float32(255.0)
    for side in (42, 56):
        up = upscale(digits, side)
        for d in range(len(digits)):
            np.testing.assert_array_equal(up[d], _upscale_by_python_floats(digits[d], side))


def test_subset_indices_sorted_unique_seeded():
    a = subset_indices(56, 784, seed=0)
    assert a.shape == (784,) and np.all(np.diff(a) > 0) and a.min() >= 0 and a.max() < 56 * 56
    np.testing.assert_array_equal(a, subset_indices(56, 784, seed=0))
    assert not np.array_equal(a, subset_indices(56, 784, seed=1))


def test_pairs_are_distinct_and_distractors_exclude_own():
    rng = np.random.default_rng(0)
    for _ in range(200):
        pair = draw_pair(rng, 3)
        assert pair[0] != pair[1]
        d = draw_distractor_pairs(rng, 3, pair, k=20)  # 3 images: collisions are common, all redrawn
        assert d.shape == (20, 2) and np.all(d[:, 0] != d[:, 1])
        assert not np.any((np.sort(d, axis=1) == np.sort(pair)).all(axis=1))


def test_generate_episode_stream_and_target():
    rng = np.random.default_rng(0)
    images = rng.integers(0, 256, (10, 28, 28)).astype(np.uint8)
    labels = np.arange(10)
    ep = generate_episode(np.random.default_rng(5), images, labels, 28)
    i, j = ep.indices
    np.testing.assert_allclose(ep.stream, np.concatenate([images[i].ravel(), images[j].ravel()]) / 255.0, atol=1e-7)
    np.testing.assert_allclose(ep.target, (images[i].astype(float) + images[j]).ravel() / 255.0, atol=1e-6)
    np.testing.assert_array_equal(ep.labels, labels[ep.indices])
    np.testing.assert_array_equal(superpose(images, ep.indices[None])[0], ep.target)
    big = generate_episode(np.random.default_rng(5), images, labels, 42, subset=subset_indices(42, 100))
    assert big.stream.shape == (200,) and 0.0 <= big.stream.min() and big.stream.max() <= 1.0
    np.testing.assert_array_equal(big.indices, ep.indices)  # the pair depends on the seed only
