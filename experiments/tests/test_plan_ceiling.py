"""experiments/plan_ceiling.py: the expert's own plans through a checkpoint's decoders."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import plan_ceiling

CHECKPOINTS = Path(__file__).resolve().parents[2] / "baselines" / "checkpoints"


def test_a_short_route_is_held_at_its_last_observation_and_a_long_one_cut():
    obs = np.arange(6, dtype=np.float32).reshape(3, 2)
    np.testing.assert_array_equal(plan_ceiling.held(obs, 5)[3:], [[4, 5], [4, 5]])
    np.testing.assert_array_equal(plan_ceiling.held(obs, 2), obs[:2])


def test_an_observation_space_model_has_one_decoder_and_a_latent_one_two():
    plain = plan_ceiling.ceiling(CHECKPOINTS / "memorymaze2d-9x9-tf-odometry-x0.pt", "MemoryMaze2D-9x9-v2", 3)
    assert list(plain.success) == ["inverse dynamics"] and plain.reconstruction_mse is None
    assert plain.plan_length == 32 and set(plain.success["inverse dynamics"]) <= {0.0, 1.0}
    latent = plan_ceiling.ceiling(
        CHECKPOINTS / "memorymaze2d-9x9-longhorizon-latent-ssm-x0.pt", "MemoryMaze2D-9x9-LongHorizon-v2", 2
    )
    assert list(latent.success) == ["inverse dynamics", "autoencoder + inverse dynamics"]
    assert latent.plan_length == 128 and latent.reconstruction_mse.shape == (2,)
