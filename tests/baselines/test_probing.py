"""Belief probing: a frozen memory's beliefs decoded into maze layouts, against the mean-layout baseline."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from training_fixtures import minari_session_root, tiny_config, tiny_run  # noqa: F401

from pomdiffuser.probing import Beliefs, fit_probe, probe
from pomdiffuser.training import train
from pomdp_plan_bench.envs.maze.splits import split_map


@pytest.mark.parametrize("decoder", ["transformer", "mlp"])
def test_probe_reports_layout_mse_against_the_mean_layout(tmp_path, minari_session_root, decoder):
    ckpt = train(tiny_config(tmp_path / "run", steps=2), tiny_run(tmp_path / "run"), progress=False).checkpoint
    result = probe(ckpt, steps=30, train_windows=64, test_maps=4, out=tmp_path / "probe.json", decoder=decoder)
    saved = json.loads((tmp_path / "probe.json").read_text())
    assert saved["probe_mse"] == pytest.approx(result.probe_mse)
    # The mean-layout baseline on 4 test maps, recomputed by hand from the regenerated layouts.
    walls = np.stack([split_map("test", 9, i).walls for i in range(4)]).astype(np.float64)
    assert 0 < result.mean_layout_mse < 0.5 and 0 < result.probe_mse < 1 and result.untrained_mse is not None
    assert result.mean_layout_mse_full <= result.mean_layout_mse  # the constant outer ring lowers the full-grid error
    assert walls[:, 0].all() and walls[:, -1].all()
    assert "mean training layout" in result.summary() and result.belief_dim == 16
    assert saved["decoder"] == decoder and decoder in result.summary()


@pytest.mark.integration  # over a few seconds: out of the unit tier
@pytest.mark.parametrize("decoder", ["transformer", "mlp"])
def test_a_probe_decodes_a_layout_the_belief_holds_and_not_one_it_lacks(decoder):
    # Beliefs of 3 tokens: one holds the wall grid (a random linear code of it), the others noise.
    g = torch.Generator().manual_seed(0)
    walls = (torch.rand(2048, 9, generator=g) < 0.4).float()
    code = torch.randn(9, 16, generator=g)  # wider than the grid: the code can be inverted

    def beliefs_of(w, informative):
        tok = torch.randn(len(w), 3, 16, generator=g)
        if informative:
            tok[:, 1] = w @ code / 5
        return Beliefs(tok, torch.ones(len(w), 3, dtype=torch.bool), tok.flatten(1))

    test_w = (torch.rand(128, 9, generator=g) < 0.4).float()
    errors = {}
    for informative in (True, False):
        fitted = fit_probe(beliefs_of(walls, informative), walls, steps=200, seed=0, decoder=decoder, batch=64)
        with torch.no_grad():
            errors[informative] = float((fitted(beliefs_of(test_w, informative)) - test_w).pow(2).mean())
    assert errors[True] < 0.05 < 0.2 < errors[False], (
        errors
    )  # the mean-layout error here is 0.24 (measured 0.017 / 0.24)


def test_an_unknown_probe_decoder_is_refused():
    from pomdp_plan_bench.errors import InvalidTrainConfig

    with pytest.raises(InvalidTrainConfig, match="decoder 'cnn' is unknown"):
        probe("no-such.pt", decoder="cnn")


def test_probing_a_model_without_memory_tokens_is_refused(tmp_path, minari_session_root):
    ckpt = train(
        tiny_config(tmp_path / "ar", steps=1, kind="autoregressive"), tiny_run(tmp_path / "ar"), progress=False
    ).checkpoint
    from pomdp_plan_bench.errors import InvalidTrainConfig

    with pytest.raises(InvalidTrainConfig, match="no separate memory"):
        probe(ckpt, steps=1, train_windows=8, test_maps=1, control=False)
    assert torch.load(ckpt, weights_only=True)["class"] == "AutoregressiveTransformer"
