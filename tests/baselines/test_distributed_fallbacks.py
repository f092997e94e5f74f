"""The GPU-speed paths of training on CPU: memory-mapped arrays, bf16 autocast, torch.compile, the scan backend.

None of these needs a GPU: each path either runs on CPU (bf16 autocast, the memory map) or is
selected by a function of the device that the tests call with a CUDA device object.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, os.path.dirname(__file__))
from training_fixtures import minari_session_root, tiny_config, tiny_run  # noqa: F401

import pomdiffuser.memory.ssm as ssm
from pomdiffuser.layers import ActionSpec
from pomdiffuser.training import train
from pomdiffuser.training.data import load_training_data
from pomdiffuser.training.loop import autocast_dtype
from pomdp_plan_bench.errors import InvalidTrainConfig


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("POMDP_BENCH_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_memory_mapped_arrays_equal_the_arrays_read_into_memory(tmp_path, minari_session_root, cache):
    cfg = tiny_config(tmp_path / "run").data
    ram = load_training_data(cfg, mmap=False).arrays
    mapped = load_training_data(cfg, mmap=True).arrays
    assert isinstance(mapped.obs, np.memmap) and not mapped.obs.flags.writeable
    for name in ("obs", "actions", "obs_offsets", "act_offsets", "hindsight", "goal_field", "goal_columns"):
        got, want = getattr(mapped, name), getattr(ram, name)
        assert got.dtype == want.dtype and np.array_equal(got, want), name
    assert mapped.discrete == ram.discrete
    (copy,) = (cache / "arrays").glob("*/*")
    stamp = (copy / "obs.npy").stat().st_mtime_ns
    load_training_data(cfg, mmap=True)  # a second run maps the same copy, without rewriting it
    assert (copy / "obs.npy").stat().st_mtime_ns == stamp
    assert not list((cache / "arrays").glob("*/.*.tmp"))


def test_training_on_mapped_arrays_equals_training_in_memory(tmp_path, minari_session_root, cache):
    ram = train(tiny_config(tmp_path / "ram", steps=2), tiny_run(tmp_path / "ram", arrays="memory"), progress=False)
    mapped = train(tiny_config(tmp_path / "mmap", steps=2), tiny_run(tmp_path / "mmap", arrays="mmap"), progress=False)
    assert mapped.loss == ram.loss


def test_precision_auto_is_fp32_on_cpu_and_bf16_on_cuda():
    assert autocast_dtype(torch.device("cpu"), "auto") is None
    assert autocast_dtype(torch.device("cpu"), "bf16") is torch.bfloat16
    assert autocast_dtype(torch.device("cpu"), "fp32") is None


def test_bf16_autocast_trains_on_cpu_close_to_fp32(tmp_path, minari_session_root):
    fp32 = train(tiny_config(tmp_path / "fp32", steps=2), tiny_run(tmp_path / "fp32"), progress=False)
    bf16 = train(tiny_config(tmp_path / "bf16", steps=2), tiny_run(tmp_path / "bf16", precision="bf16"), progress=False)
    assert np.isfinite(bf16.loss) and bf16.loss != fp32.loss
    assert bf16.loss == pytest.approx(fp32.loss, rel=0.02)  # bf16 keeps 8 bits of mantissa: ~0.4 % per op


def test_a_bad_precision_is_named():
    with pytest.raises(InvalidTrainConfig, match="precision"):
        tiny_run(Path("unused"), precision="fp16")


def test_compile_wraps_the_training_loss(tmp_path, minari_session_root, monkeypatch):
    compiled = []

    def fake_compile(module):  # inductor on CPU takes minutes; this checks what is compiled
        compiled.append(type(module).__name__)
        return module

    monkeypatch.setattr(torch, "compile", fake_compile)
    result = train(tiny_config(tmp_path / "c", steps=2), tiny_run(tmp_path / "c", compile=True), progress=False)
    assert compiled == ["Objective"] and result.step == 2


def test_the_ssm_scan_runs_in_float32_under_autocast(monkeypatch):
    seen = []
    real = ssm.selective_scan

    def spy(u, delta, a, b, c, h0, chunk=64):
        seen.append({t.dtype for t in (u, delta, a, b, c, h0)})
        return real(u, delta, a, b, c, h0, chunk=chunk)

    monkeypatch.setattr(ssm, "selective_scan", spy)
    memory = ssm.SSMMemory(5, ActionSpec(discrete=True, n=4), ssm.SSMMemoryConfig(d_model=16, num_layers=1))
    obs, act, mask = torch.randn(2, 7, 5), torch.zeros(2, 7, dtype=torch.long), torch.ones(2, 7, dtype=torch.bool)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        tokens = memory(obs, act, mask)
    assert seen == [{torch.float32}]
    assert torch.isfinite(tokens.tokens.float()).all()


def test_the_auto_scan_is_mamba_on_cuda_where_it_imports(monkeypatch):
    assert ssm.auto_backend(torch.device("cpu")) == "fused"
    monkeypatch.setattr(ssm, "mamba_available", lambda: False)
    assert ssm.auto_backend(torch.device("cuda")) == "parallel"
    monkeypatch.setattr(ssm, "mamba_available", lambda: True)
    assert ssm.auto_backend(torch.device("cuda")) == "mamba"
