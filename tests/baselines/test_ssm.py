"""The selective SSM: its scan backends agree, and prefill-then-step equals one full forward."""

import warnings

import pytest
import torch

from pomdiffuser.layers import ActionSpec
from pomdiffuser.memory import compiled_scan
from pomdiffuser.memory.selective_scan import selective_scan
from pomdiffuser.memory.ssm import (
    SelectiveSSM,
    SSMMemory,
    SSMMemoryConfig,
    scan_parallel,
    scan_sequential,
)
from pomdp_plan_bench.errors import InvalidModelConfig


@pytest.mark.parametrize("d_conv", [0, 4])
def test_forward_equals_step_by_step_and_prefill_then_step(d_conv):
    torch.manual_seed(0)
    m = SelectiveSSM(8, d_state=4, d_conv=d_conv, backend="sequential")
    x = torch.randn(2, 30, 8)
    y, final = m(x)
    s = m.initial_state(2, "cpu")
    ys = []
    for t in range(30):
        out, s = m.step(x[:, t], s)
        ys.append(out)
    torch.testing.assert_close(torch.stack(ys, 1), y, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(s.ssm, final.ssm, atol=1e-5, rtol=1e-5)
    y_pre, s = m(x[:, :17])
    tail = []
    for t in range(17, 30):
        out, s = m.step(x[:, t], s)
        tail.append(out)
    torch.testing.assert_close(torch.cat([y_pre, torch.stack(tail, 1)], 1), y, atol=1e-5, rtol=1e-5)
    # and a second parallel forward may continue from a state as well
    y_a, s_a = m(x[:, :11])
    y_b, _ = m(x[:, 11:], state=s_a)
    torch.testing.assert_close(torch.cat([y_a, y_b], 1), y, atol=1e-5, rtol=1e-5)


def test_parallel_scan_equals_sequential_values_and_gradients():
    torch.manual_seed(1)
    log_a = (-torch.rand(2, 150, 3, 4) * 2).requires_grad_()
    b = torch.randn(2, 150, 3, 4, requires_grad=True)
    h0 = torch.randn(2, 3, 4)
    hs1, h1 = scan_sequential(log_a, b, h0)
    g1 = torch.autograd.grad(hs1.square().sum(), (log_a, b))
    hs2, h2 = scan_parallel(log_a, b, h0, chunk=32)  # 150 is not a multiple of 32: the padded tail
    g2 = torch.autograd.grad(hs2.square().sum(), (log_a, b))
    torch.testing.assert_close(hs2, hs1, atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(h2, h1, atol=1e-4, rtol=1e-4)
    for a, c in zip(g1, g2):
        torch.testing.assert_close(c, a, atol=1e-3, rtol=1e-3)


@pytest.mark.parametrize("chunk", [64, 4])  # one chunk; three, the last one short
def test_fused_scan_gradients_are_exact(chunk):
    torch.manual_seed(4)
    b, length, d, n = 2, 9, 3, 4
    args = [
        torch.randn(b, length, d),
        torch.rand(b, length, d),
        -torch.rand(d, n),
        torch.randn(b, length, n),
        torch.randn(b, length, n),
        torch.randn(b, d, n),
    ]
    args = [x.double().requires_grad_() for x in args]
    assert torch.autograd.gradcheck(lambda *x: selective_scan(*x, chunk=chunk), args)
    # and it is the recurrence the other backends scan
    u, delta, a, bm, c, h0 = args
    hs, h = scan_sequential(delta[..., None] * a, delta[..., None] * bm[:, :, None, :] * u[..., None], h0)
    y, h_fused = selective_scan(*args, chunk=chunk)
    torch.testing.assert_close(y, torch.einsum("bldn,bln->bld", hs, c))
    torch.testing.assert_close(h_fused, h)


@pytest.mark.parametrize("other", ["parallel", "fused"])
def test_ssm_backends_agree_in_the_block_with_mask(other):
    torch.manual_seed(2)
    m = SelectiveSSM(8, d_state=4, backend="sequential")
    x = torch.randn(3, 70, 8, requires_grad=True)
    mask = torch.ones(3, 70, dtype=torch.bool)
    mask[0, :20] = False
    y1, s1 = m(x, mask)
    gx1, *g1 = torch.autograd.grad(y1[mask].square().sum(), [x, *m.parameters()])
    m.backend = other
    y2, s2 = m(x, mask)
    gx2, *g2 = torch.autograd.grad(y2[mask].square().sum(), [x, *m.parameters()])
    torch.testing.assert_close(y2[mask], y1[mask], atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(s2.ssm, s1.ssm, atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(gx2, gx1, atol=1e-4, rtol=1e-4)
    for a, c in zip(g1, g2):
        torch.testing.assert_close(c, a, atol=1e-3, rtol=1e-3)


def test_ssm_memory_prefill_then_step_equals_sequence():
    torch.manual_seed(3)
    mem = SSMMemory(5, ActionSpec(True, 3), SSMMemoryConfig(d_model=16, num_layers=2, d_state=4))
    obs = torch.randn(2, 12, 5)
    acts = torch.randint(0, 3, (2, 12))
    mask = torch.ones(2, 12, dtype=torch.bool)
    full, _ = mem.sequence(obs, acts, mask)
    tokens, state = mem.prefill(obs[:, :8], acts[:, :8], mask[:, :8])
    torch.testing.assert_close(tokens.tokens[:, 0], full[:, 7], atol=1e-5, rtol=1e-5)
    for t in range(8, 12):
        tokens, state = mem.step(obs[:, t], acts[:, t], state)
        torch.testing.assert_close(tokens.tokens[:, 0], full[:, t], atol=1e-5, rtol=1e-5)


def test_state_tokens_hand_the_planner_the_whole_state():
    torch.manual_seed(5)
    cfg = SSMMemoryConfig(d_model=16, num_layers=2, d_state=4, state_tokens=True)
    mem = SSMMemory(5, ActionSpec(True, 3), cfg)
    obs, acts = torch.randn(2, 12, 5), torch.randint(0, 3, (2, 12))
    mask = torch.ones(2, 12, dtype=torch.bool)
    tokens = mem(obs, acts, mask)
    assert tokens.tokens.shape == (2, 1 + 4, 16) and tokens.mask.all()
    # prefill then step equals the tokens of the longer context, state tokens included
    _, state = mem.prefill(obs[:, :8], acts[:, :8], mask[:, :8])
    for t in range(8, 12):
        stepped, state = mem.step(obs[:, t], acts[:, t], state)
    torch.testing.assert_close(stepped.tokens, tokens.tokens, atol=1e-5, rtol=1e-5)
    # the state tokens change with an early observation the last output token may forget
    changed = obs.clone()
    changed[:, 0] += 3.0
    assert not torch.allclose(mem(changed, acts, mask).tokens[:, 1:], tokens.tokens[:, 1:])


def reference_selective_scan_fn(
    u, delta, A, B, C, D=None, z=None, delta_bias=None, delta_softplus=False, return_last_state=False
):
    """mamba-ssm's selective_scan_fn interface (channels-first), computed on CPU, for the adapter test."""
    h = torch.zeros(u.shape[0], u.shape[1], A.shape[1])
    ys = []
    for t in range(u.shape[2]):
        h = torch.exp(delta[:, :, t, None] * A) * h + (delta[:, :, t] * u[:, :, t])[:, :, None] * B[:, None, :, t]
        ys.append((h * C[:, None, :, t]).sum(-1))
    y = torch.stack(ys, dim=2)
    return (y, h) if return_last_state else y


def test_mamba_backend_adapts_the_kernel_layout(monkeypatch):
    import sys
    import types

    fake = types.ModuleType("mamba_ssm.ops.selective_scan_interface")
    fake.selective_scan_fn = reference_selective_scan_fn
    for name in ("mamba_ssm", "mamba_ssm.ops"):
        monkeypatch.setitem(sys.modules, name, types.ModuleType(name))
    monkeypatch.setitem(sys.modules, "mamba_ssm.ops.selective_scan_interface", fake)
    torch.manual_seed(6)
    m = SelectiveSSM(8, d_state=4, backend="sequential")
    x = torch.randn(2, 20, 8)
    y_ref, s_ref = m(x)
    m.backend = "mamba"
    monkeypatch.setattr(SelectiveSSM, "_resolve_backend", lambda self, device: "mamba")  # as on a GPU
    y, s = m(x)
    torch.testing.assert_close(y, y_ref, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(s.ssm, s_ref.ssm, atol=1e-5, rtol=1e-5)
    y_b, _ = m(x[:, 11:], state=m(x[:, :11])[1])  # continuing from a state: the fused scan
    torch.testing.assert_close(y_b, y_ref[:, 11:], atol=1e-5, rtol=1e-5)


def test_mamba_backend_off_a_gpu_runs_the_same_recurrence():
    torch.manual_seed(7)
    m = SelectiveSSM(8, d_state=4, backend="mamba")
    x = torch.randn(2, 15, 8)
    y, _ = m(x)  # CPU: fused, no mamba-ssm needed
    m.backend = "sequential"
    torch.testing.assert_close(y, m(x)[0], atol=1e-5, rtol=1e-5)


def test_mamba_backend_without_the_package_names_it(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "mamba_ssm", None)
    m = SelectiveSSM(8, d_state=4, backend="mamba")
    monkeypatch.setattr(SelectiveSSM, "_resolve_backend", lambda self, device: "mamba")
    with pytest.raises(InvalidModelConfig, match="pip install mamba-ssm"):
        m(torch.randn(1, 5, 8))


def _block_grads(backend: str, x: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, ...]:
    torch.manual_seed(2)
    m = SelectiveSSM(8, d_state=4, backend=backend, chunk=16)
    y, s = m(x, mask)
    grads = torch.autograd.grad(y[mask].square().sum() + s.ssm.sum(), [x, *m.parameters()])
    return (y, s.ssm, *grads)


@pytest.mark.slow
def test_compiled_backend_equals_fused_with_gradients():
    x = torch.randn(3, 21, 8, requires_grad=True)  # 21 steps: two full blocks of 8 and a short one
    mask = torch.ones(3, 21, dtype=torch.bool)
    mask[0, :5] = False
    compiled_scan.COMPILED.broken = None
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # a silent fallback to "fused" would pass unseen
        got = _block_grads("compiled", x, mask)
    for a, b in zip(got, _block_grads("fused", x, mask)):
        torch.testing.assert_close(a, b, atol=1e-4, rtol=1e-4)


def test_compiled_backend_samples_without_compiling(monkeypatch):
    monkeypatch.setattr(compiled_scan.COMPILED, "get", lambda: pytest.fail("a scan without gradients compiled"))
    x = torch.randn(2, 11, 8)
    mask = torch.ones(2, 11, dtype=torch.bool)
    with torch.no_grad():
        torch.manual_seed(2)
        y, _ = SelectiveSSM(8, d_state=4, backend="compiled")(x, mask)
        torch.manual_seed(2)
        ref, _ = SelectiveSSM(8, d_state=4, backend="fused")(x, mask)
    torch.testing.assert_close(y, ref)


def test_compiled_backend_falls_back_to_fused_when_compiling_fails(monkeypatch):
    def no_compiler():
        raise RuntimeError("InvalidCxxCompiler: No working C++ compiler found")

    monkeypatch.setattr(compiled_scan.COMPILED, "get", no_compiler)
    monkeypatch.setattr(compiled_scan.COMPILED, "broken", None)
    x = torch.randn(3, 11, 8, requires_grad=True)
    mask = torch.ones(3, 11, dtype=torch.bool)
    with pytest.warns(RuntimeWarning, match="backend = 'fused'"):
        got = _block_grads("compiled", x, mask)
    assert "C++ compiler" in compiled_scan.COMPILED.broken
    for a, b in zip(got, _block_grads("fused", x, mask)):
        torch.testing.assert_close(a, b)


def test_an_outer_compile_runs_the_scan_as_it_is_once_sealed():
    from pomdiffuser.layers import seal_for_compile

    inside = []
    eager = selective_scan.fn

    def spy(*args, **kwargs):
        inside.append(torch.compiler.is_compiling())
        return eager(*args, **kwargs)

    seal_for_compile()
    target = selective_scan.target
    assert target is not eager and target._torchdynamo_disable  # sealed: dynamo skips it
    selective_scan.target = torch.compiler.disable(spy)
    try:
        m = SelectiveSSM(8, d_state=4, backend="fused")
        x = torch.randn(2, 5, 8)
        got, _ = torch.compile(m, backend="eager")(x)
    finally:
        selective_scan.target = target
    assert inside == [False]  # called once, outside dynamo's trace
    torch.testing.assert_close(got, m(x)[0])


def test_auto_trains_with_the_compiled_scan_in_a_long_cpu_run_with_a_compiler(monkeypatch):
    from pomdiffuser.memory import ssm

    def blocks():
        auto = SSMMemory(5, ActionSpec(discrete=True, n=4), SSMMemoryConfig(d_model=8, num_layers=2, d_state=4))
        fused = SSMMemory(5, ActionSpec(True, 4), SSMMemoryConfig(d_model=8, num_layers=1, d_state=4, backend="fused"))
        return torch.nn.ModuleList([auto, fused])

    cpu, steps = torch.device("cpu"), ssm.COMPILED_SCAN_MIN_STEPS
    monkeypatch.setattr(ssm, "cxx_available", lambda: True)
    model = blocks()
    assert ssm.prefer_compiled_scan(model, cpu, steps) == 2  # the two "auto" blocks; "fused" stays
    chosen = [m._resolve_backend(cpu) for m in model.modules() if isinstance(m, SelectiveSSM)]
    assert chosen == ["compiled", "compiled", "fused"]
    assert [m._resolve_backend(torch.device("cuda")) for m in model.modules() if isinstance(m, SelectiveSSM)][0] != (
        "compiled"
    )
    assert ssm.prefer_compiled_scan(blocks(), cpu, steps - 1) == 0  # too short a run to pay for compiling
    assert ssm.prefer_compiled_scan(blocks(), torch.device("cuda"), steps) == 0
    monkeypatch.setattr(ssm, "cxx_available", lambda: False)
    assert ssm.prefer_compiled_scan(blocks(), cpu, steps) == 0
