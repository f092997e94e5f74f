"""Episode generation for SMNIST, apart from the env's dynamics: a pure function of a seeded Generator.

An episode is two distinct digits x1, x2 of one split. The agent observes the pixels of x1 then
of x2 (eq. 11 of the paper), each flattened row-major, at the input resolution; then it must emit
the 784 pixels of the 28x28 superposition y = x1 + x2.

Upscaling (the 3.5k and 6.2k tasks): bilinear interpolation with half-pixel centres and clamped
edges, i.e. exactly ``torch.nn.functional.interpolate(mode="bilinear", align_corners=False)`` (and
OpenCV's INTER_LINEAR). Each output pixel is a convex combination of input pixels, so upscaled
values stay in [0, 1]. The target is always computed from the original 28x28 digits.

Pixel subset (the paper's RNN variant, appendix B.1): the observed stream is restricted to a
fixed set of pixel indices of the upscaled image, drawn uniformly without replacement from a seed
of its own (not the episode's), sorted so the stream keeps the raster order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

INPUT_SIDE = 28
PLAN_LENGTH = INPUT_SIDE * INPUT_SIDE  # 784 plan steps: the 28x28 superposition
DEFAULT_SUBSET_SEED = 0
N_DISTRACTORS = 99


@dataclass(frozen=True)
class Episode:
    """One SMNIST episode: the pair, what the agent observes, and what it must produce."""

    indices: np.ndarray  # (2,) int64: x1, x2 as indices into the split
    labels: np.ndarray  # (2,) int64: their digit classes
    stream: np.ndarray  # (L,) float32 in [0, 1]: the observed pixels, x1's then x2's
    target: np.ndarray  # (784,) float32 in [0, 2]: y = x1 + x2 at 28x28, row-major
    distractor_pairs: np.ndarray  # (K, 2) int64: other pairs of the split for pair identification


def bilinear_matrix(out_side: int, in_side: int = INPUT_SIDE) -> np.ndarray:
    """(out_side, in_side) float64 M with upscaled = M @ image @ M.T (half-pixel centres, clamped edges)."""
    src = (np.arange(out_side) + 0.5) * (in_side / out_side) - 0.5
    src = np.clip(src, 0.0, None)  # torch clamps negative source coordinates to the first pixel
    i0 = np.minimum(np.floor(src).astype(np.int64), in_side - 1)
    i1 = np.minimum(i0 + 1, in_side - 1)
    w1 = src - i0
    m = np.zeros((out_side, in_side))
    rows = np.arange(out_side)
    np.add.at(m, (rows, i0), 1.0 - w1)
    np.add.at(m, (rows, i1), w1)
    return m


def _taps(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Each row's two input indices (ascending) and weights; a one-tap row gets a second tap of weight 0."""
    rows = matrix.shape[0]
    first, second = np.zeros(rows, np.int64), np.zeros(rows, np.int64)
    w_first, w_second = np.zeros(rows), np.zeros(rows)
    for i, row in enumerate(matrix):
        nz = np.flatnonzero(row)
        if not 1 <= len(nz) <= 2:
            raise ValueError(f"bilinear matrix row {i} has {len(nz)} taps; expected 1 or 2.")
        first[i], w_first[i] = nz[0], row[nz[0]]
        second[i], w_second[i] = nz[-1], (row[nz[-1]] if len(nz) == 2 else 0.0)
    return first, second, w_first, w_second


def upscale(images: np.ndarray, side: int, matrix: np.ndarray | None = None) -> np.ndarray:
    """(..., 28, 28) float images in [0, 1] -> (..., side, side) float32, bilinear: M @ image @ M.T.

    Computed tap by tap in float64 (two products and one sum per output value and pass), not by a
    matrix product: a BLAS kernel may fuse the multiply-add or reorder it, which moves the float32
    result of a value lying near a rounding boundary by one unit on some CPUs and not others, and
    the dataset cards' checksums must not depend on the machine.
    """
    if side == images.shape[-1]:
        return images.astype(np.float32, copy=False)
    m = bilinear_matrix(side, images.shape[-1]) if matrix is None else matrix
    first, second, w_first, w_second = _taps(m)
    x = np.asarray(images, dtype=np.float64)
    rows = x[..., first, :] * w_first[:, None] + x[..., second, :] * w_second[:, None]  # M @ x
    out = rows[..., first] * w_first + rows[..., second] * w_second  # (M @ x) @ M.T
    return np.clip(out, 0.0, 1.0).astype(np.float32)  # clip only removes rounding noise


def subset_indices(side: int, size: int, seed: int = DEFAULT_SUBSET_SEED) -> np.ndarray:
    """(size,) sorted int64 pixel indices of a side x side image, drawn uniformly without replacement."""
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(side * side, size=size, replace=False)).astype(np.int64)


def draw_pair(rng: np.random.Generator, n_images: int) -> np.ndarray:
    """(2,) int64: two distinct image indices, uniformly over ordered pairs."""
    i = int(rng.integers(n_images))
    j = int(rng.integers(n_images - 1))
    return np.array([i, j + (j >= i)], dtype=np.int64)


def draw_distractor_pairs(
    rng: np.random.Generator, n_images: int, own: np.ndarray, k: int = N_DISTRACTORS
) -> np.ndarray:
    """(k, 2) int64 pairs of distinct images, none equal to `own` as an unordered pair."""
    first = rng.integers(n_images, size=k)
    second = rng.integers(n_images - 1, size=k)
    pairs = np.stack([first, second + (second >= first)], axis=1).astype(np.int64)
    own_set = {int(own[0]), int(own[1])}
    for r in range(k):  # a collision has probability ~2/N^2 a draw: redraw just those rows
        while {int(pairs[r, 0]), int(pairs[r, 1])} == own_set:
            pairs[r] = draw_pair(rng, n_images)
    return pairs


def superpose(images: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """(N, 28, 28) uint8 images and (K, 2) pairs -> (K, 784) float32 superpositions in [0, 2]."""
    flat = images.reshape(images.shape[0], -1)
    return (flat[pairs[:, 0]].astype(np.float32) + flat[pairs[:, 1]]) / np.float32(255.0)


def generate_episode(
    rng: np.random.Generator,
    images: np.ndarray,
    labels: np.ndarray,
    side: int,
    subset: np.ndarray | None = None,
    matrix: np.ndarray | None = None,
    n_distractors: int = N_DISTRACTORS,
) -> Episode:
    """Draw a pair of `images` (N, 28, 28) uint8 and build its observed stream at `side` x `side`.

    `subset` (optional, sorted pixel indices of the upscaled image) restricts what is observed;
    `matrix` is bilinear_matrix(side), passed in so an env computes it once.
    """
    n = images.shape[0]
    if n < 3:
        raise ValueError(f"SMNIST needs at least 3 digits in a split (a pair and a distractor), got {n}.")
    pair = draw_pair(rng, n)
    distractors = draw_distractor_pairs(rng, n, pair, n_distractors)
    digits = images[pair].astype(np.float32) / np.float32(255.0)  # (2, 28, 28) in [0, 1]
    inputs = upscale(digits, side, matrix).reshape(2, side * side)  # (2, side*side)
    if subset is not None:
        inputs = inputs[:, subset]
    return Episode(
        indices=pair,
        labels=labels[pair].astype(np.int64),
        stream=np.ascontiguousarray(inputs.reshape(-1), dtype=np.float32),
        target=superpose(images, pair[None])[0],  # the same arithmetic as the distractors'
        distractor_pairs=distractors,
    )
