"""Every memory encoder: shapes, causality, left padding that changes nothing, O(1) belief updates."""

import pytest
import torch

from pomdiffuser.layers import ActionSpec
from pomdiffuser.memory.gru import GRUMemory, GRUMemoryConfig
from pomdiffuser.memory.ssm import SSMMemory, SSMMemoryConfig
from pomdiffuser.memory.transformer import TransformerMemory, TransformerMemoryConfig
from pomdp_plan_bench.errors import InvalidModelConfig

D = 5
E = 16


def make(kind: str, action: ActionSpec, backend: str = "sequential"):
    if kind == "gru":
        return GRUMemory(D, action, GRUMemoryConfig(d_model=E, num_layers=2))
    if kind == "ssm":
        mem = SSMMemory(D, action, SSMMemoryConfig(d_model=E, num_layers=2, d_state=4, backend=backend))
        for mixer in mem.mixers:
            mixer.chunk = 8  # several chunks of the parallel scan in a short window
        return mem
    return TransformerMemory(D, action, TransformerMemoryConfig(d_model=E, num_layers=2, num_heads=2, max_len=64))


KINDS = ["gru", "ssm", "ssm-parallel", "transformer"]


def build(kind: str, discrete: bool = True):
    torch.manual_seed(0)
    action = ActionSpec(True, 4) if discrete else ActionSpec(False, 2)
    mem = make(kind.split("-")[0], action, backend="parallel" if kind.endswith("parallel") else "sequential")
    return mem.eval(), action


def inputs(action: ActionSpec, b: int = 3, l: int = 20, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(b, l, D, generator=g)
    acts = (
        torch.randint(0, action.n, (b, l), generator=g) if action.discrete else torch.randn(b, l, action.n, generator=g)
    )
    return obs, acts, torch.ones(b, l, dtype=torch.bool)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("discrete", [True, False])
def test_shapes_and_dtypes(kind, discrete):
    mem, action = build(kind, discrete)
    obs, acts, mask = inputs(action)
    out, _ = mem.sequence(obs, acts, mask)
    assert out.shape == (3, 20, E) and out.dtype == torch.float32
    tokens = mem(obs, acts, mask)
    m = 20 if kind == "transformer" else 1
    assert tokens.tokens.shape == (3, m, E) and tokens.mask.shape == (3, m) and tokens.mask.dtype == torch.bool
    assert torch.isfinite(tokens.tokens).all()


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("padded", [False, True])
def test_causal_outputs_ignore_later_inputs(kind, padded):
    mem, action = build(kind)
    obs, acts, mask = inputs(action)
    if padded:  # the masked code path as well as the unpadded one
        mask[0, :3] = False
    out, _ = mem.sequence(obs, acts, mask)
    t = 11
    obs2, acts2 = obs.clone(), acts.clone()
    obs2[:, t + 1 :] += 3.0
    acts2[:, t + 1 :] = (acts2[:, t + 1 :] + 1) % action.n
    out2, _ = mem.sequence(obs2, acts2, mask)
    torch.testing.assert_close(
        out2[:, : t + 1][mask[:, : t + 1]], out[:, : t + 1][mask[:, : t + 1]], atol=1e-5, rtol=1e-5
    )
    assert (out2[:, t + 1 :] - out[:, t + 1 :]).abs().max() > 1e-3  # and they do read the inputs


@pytest.mark.parametrize("kind", KINDS)
def test_left_padding_changes_nothing(kind):
    mem, action = build(kind)
    obs, acts, _ = inputs(action, b=1, l=12)
    pad = 7
    junk_obs = torch.randn(1, pad, D) * 10  # padded steps hold junk, not zeros: the mask must do the work
    junk_act = torch.randint(0, action.n, (1, pad))
    padded_obs = torch.cat([junk_obs, obs], 1)
    padded_acts = torch.cat([junk_act, acts], 1)
    mask = torch.cat([torch.zeros(1, pad, dtype=torch.bool), torch.ones(1, 12, dtype=torch.bool)], 1)
    out, _ = mem.sequence(obs, acts, torch.ones(1, 12, dtype=torch.bool))
    out_p, _ = mem.sequence(padded_obs, padded_acts, mask)
    torch.testing.assert_close(out_p[:, pad:], out, atol=1e-5, rtol=1e-5)
    tok = mem(obs, acts, torch.ones(1, 12, dtype=torch.bool))
    tok_p = mem(padded_obs, padded_acts, mask)
    real = tok_p.tokens[tok_p.mask]
    torch.testing.assert_close(real, tok.tokens[tok.mask], atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize("kind", ["gru", "ssm"])
@pytest.mark.parametrize("discrete", [True, False])
def test_recurrent_prefill_then_step_equals_sequence(kind, discrete):
    mem, action = build(kind, discrete)
    obs, acts, mask = inputs(action, b=2, l=15)
    full, _ = mem.sequence(obs, acts, mask)
    tok, state = mem.prefill(obs[:, :9], acts[:, :9], mask[:, :9])
    torch.testing.assert_close(tok.tokens[:, 0], full[:, 8], atol=1e-5, rtol=1e-5)
    for t in range(9, 15):
        tok, state = mem.step(obs[:, t], acts[:, t], state)
        torch.testing.assert_close(tok.tokens[:, 0], full[:, t], atol=1e-5, rtol=1e-5)
    # from scratch: the first step has no previous action
    state = mem.initial_state(2, "cpu")
    tok, state = mem.step(obs[:, 0], None, state)
    torch.testing.assert_close(tok.tokens[:, 0], full[:, 0], atol=1e-5, rtol=1e-5)


@pytest.mark.parametrize(
    ("kind", "can_step", "per_step"), [("gru", True, False), ("ssm", True, False), ("transformer", False, True)]
)
def test_each_memory_declares_what_it_can_do(kind, can_step, per_step):
    # the model reads these capabilities, never the memory's type or config (docs/architecture.md)
    mem, _ = build(kind)
    assert (mem.can_step, mem.tokens_per_step) == (can_step, per_step)


def test_transformer_memory_keeps_the_last_n_steps():
    torch.manual_seed(0)
    action = ActionSpec(True, 4)
    mem = TransformerMemory(D, action, TransformerMemoryConfig(d_model=E, num_layers=1, num_heads=2, max_len=6)).eval()
    obs, acts, mask = inputs(action, b=2, l=20)
    tok = mem(obs, acts, mask)
    assert tok.tokens.shape == (2, 6, E)
    obs2 = obs.clone()
    obs2[:, :14] = 0.0  # steps older than the last N (and the action of step 14's predecessor) are dropped
    torch.testing.assert_close(mem(obs2, acts, mask).tokens, tok.tokens)


@pytest.mark.parametrize("causal", [True, False])
def test_transformer_memory_suffix_path_equals_the_block_mask(causal, monkeypatch):
    import pomdiffuser.memory.transformer as transformer

    torch.manual_seed(0)
    action = ActionSpec(False, 2)
    config = TransformerMemoryConfig(d_model=E, num_layers=2, num_heads=2, max_len=64, causal=causal)
    mem = TransformerMemory(D, action, config)
    obs, acts = torch.randn(3, 20, D), torch.randn(3, 20, 2)
    mask = torch.arange(20)[None] >= torch.tensor([[0], [5], [13]])  # left padding of 0, 5 and 13 steps
    assert transformer.valid_suffix_starts(mask) == [0, 5, 13]
    monkeypatch.setattr(transformer, "SUFFIX_MIN_LENGTH", 1)  # a 20-step window takes the suffix path
    fast, _ = mem.sequence(obs, acts, mask)
    grad_fast = torch.autograd.grad(fast[mask].square().sum(), list(mem.parameters()))
    monkeypatch.setattr(transformer, "valid_suffix_starts", lambda m: None)  # the (B*heads, L, L) mask
    slow, _ = mem.sequence(obs, acts, mask)
    grad_slow = torch.autograd.grad(slow[mask].square().sum(), list(mem.parameters()))
    torch.testing.assert_close(fast[mask], slow[mask], atol=1e-5, rtol=1e-5)
    for a, b in zip(grad_fast, grad_slow, strict=True):
        torch.testing.assert_close(a, b, atol=1e-4, rtol=1e-4)


def test_short_windows_keep_the_block_mask(monkeypatch):
    import pomdiffuser.memory.transformer as transformer

    mem = TransformerMemory(D, ActionSpec(False, 2), TransformerMemoryConfig(d_model=E, num_layers=1, num_heads=2))
    calls = []
    monkeypatch.setattr(mem, "_encode_suffixes", lambda x, starts: calls.append(starts) or torch.zeros_like(x))
    for l in (transformer.SUFFIX_MIN_LENGTH - 1, transformer.SUFFIX_MIN_LENGTH):
        mask = torch.arange(l)[None] >= torch.tensor([[0], [3]])  # the second row left-padded by 3 steps
        mem.sequence(torch.randn(2, l, D), torch.randn(2, l, 2), mask)
    assert calls == [[0, 3]]  # only the window of SUFFIX_MIN_LENGTH steps


def test_a_mask_with_a_hole_is_not_a_suffix():
    from pomdiffuser.memory.transformer import valid_suffix_starts

    mask = torch.ones(2, 6, dtype=torch.bool)
    mask[1, 2] = False
    assert valid_suffix_starts(mask) is None


def test_prefill_is_refused_by_the_transformer_memory():
    mem, action = build("transformer")
    obs, acts, mask = inputs(action)
    with pytest.raises(TypeError, match="cannot step"):
        mem.prefill(obs, acts, mask)


def test_gru_loop_equals_torch_nn_gru():
    mem, action = build("gru")
    obs, acts, mask = inputs(action)
    out, h = mem.sequence(obs, acts, mask)
    x = mem.embed(obs, acts, torch.cat([torch.zeros(3, 1, dtype=torch.bool), mask[:, :-1]], 1))
    ref_out, ref_h = mem.gru(x)  # PyTorch's own GRU on the same weights
    torch.testing.assert_close(out, mem.norm(ref_out), atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(h, ref_h, atol=1e-5, rtol=1e-5)


def test_odometry_positions_are_dead_reckoned_relative_to_the_present():
    from pomdiffuser.memory.transformer import dead_reckoning

    moves = torch.tensor([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])  # the maze's up, down, left, right
    # a padded step, then a start, right, down, down: relative to the end the start is 2 up and 1 left
    actions = torch.tensor([[2, 0, 3, 1, 1]])
    valid = torch.tensor([[False, False, True, True, True]])
    pos = dead_reckoning(actions, valid, moves)
    torch.testing.assert_close(pos[0, 1:], torch.tensor([[-2.0, -1.0], [-2.0, 0.0], [-1.0, 0.0], [0.0, 0.0]]))


def test_a_transformer_memory_with_odometry_sees_where_a_step_was():
    import pytest

    from pomdiffuser.layers import ActionSpec
    from pomdiffuser.memory.transformer import TransformerMemory, TransformerMemoryConfig
    from pomdp_plan_bench.errors import InvalidModelConfig

    odometry = [[-1, 0], [1, 0], [0, -1], [0, 1]]
    cfg = TransformerMemoryConfig(d_model=16, num_layers=1, num_heads=2, odometry=odometry)
    mem = TransformerMemory(3, ActionSpec(True, 4), cfg)
    obs, mask = torch.zeros(2, 5, 3), torch.ones(2, 5, dtype=torch.bool)
    # the same observations and actions; only the position embedding changes the first token, which
    # has no previous action: it lies 4 steps left of the present in one path, 4 steps up in the other
    a = torch.tensor([[0, 3, 3, 3, 3], [0, 1, 1, 1, 1]])
    pos = mem.position_embedding(a, torch.tensor([[False, True, True, True, True]] * 2))
    assert pos.shape == (2, 5, 16) and not torch.allclose(pos[0, 0], pos[1, 0])
    torch.testing.assert_close(pos[0, -1], pos[1, -1])  # the present is at 0 in both
    assert mem(obs, a, mask).tokens.shape == (2, 5, 16)
    with pytest.raises(InvalidModelConfig, match="odometry"):
        TransformerMemory(3, ActionSpec(True, 3), cfg)


def test_an_ssm_memory_with_odometry_carries_the_position_in_its_state():
    from pomdiffuser.memory.odometry import position_from_start
    from pomdp_plan_bench.errors import InvalidModelConfig

    moves = [[-1, 0], [1, 0], [0, -1], [0, 1]]
    # positions from the start are causal: right, down, down after a padded step and a start
    actions = torch.tensor([[2, 0, 3, 1, 1]])
    valid = torch.tensor([[False, False, True, True, True]])
    pos = position_from_start(actions, valid, torch.tensor(moves, dtype=torch.float32))
    torch.testing.assert_close(pos[0], torch.tensor([[0.0, 0.0], [0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [2.0, 1.0]]))

    torch.manual_seed(0)
    cfg = SSMMemoryConfig(d_model=E, num_layers=2, d_state=4, backend="sequential", state_tokens=True, odometry=moves)
    mem = SSMMemory(D, ActionSpec(True, 4), cfg).eval()
    obs, acts, mask = inputs(ActionSpec(True, 4), b=2, l=15)
    full, last = mem.sequence(obs, acts, mask)
    expected_last = torch.tensor(moves, dtype=torch.float32)[acts[:, 1:]].sum(
        1
    )  # acts[:, t] moves into step t; step 0 has none
    torch.testing.assert_close(last.position, expected_last)
    tok, state = mem.prefill(obs[:, :9], acts[:, :9], mask[:, :9])
    for t in range(9, 15):
        tok, state = mem.step(obs[:, t], acts[:, t], state)
        torch.testing.assert_close(tok.tokens[:, 0], full[:, t], atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(state.position, last.position)
    # the same views along two paths that end in different places give different beliefs
    other = acts.clone()
    other[:, 1:] = 3 - other[:, 1:]
    assert not torch.allclose(mem(obs, other, mask).tokens, mem(obs, acts, mask).tokens)
    with pytest.raises(InvalidModelConfig, match="odometry"):
        SSMMemory(D, ActionSpec(False, 2), cfg)


@pytest.mark.parametrize("kind", ["gru", "ssm"])
def test_step_tokens_hand_the_planner_every_step_and_refuse_stepping(kind):
    torch.manual_seed(0)
    action = ActionSpec(True, 4)
    if kind == "gru":
        mem = GRUMemory(D, action, GRUMemoryConfig(d_model=E, step_tokens=True)).eval()
    else:
        mem = SSMMemory(D, action, SSMMemoryConfig(d_model=E, d_state=4, step_tokens=True)).eval()
    obs, acts, mask = inputs(action)
    mask[0, :3] = False  # left padding of the first row
    tokens = mem(obs, acts, mask)
    out, _ = mem.sequence(obs, acts, mask)
    assert torch.equal(tokens.tokens, out) and torch.equal(tokens.mask, mask)
    assert tokens.ago.tolist() == list(range(19, -1, -1))  # the last token is the present
    assert mem.tokens_per_step and not mem.can_step  # what the model reads, not the config
    with pytest.raises(TypeError, match="step_tokens = true"):
        mem.prefill(obs, acts, mask)
    with pytest.raises(TypeError, match="step_tokens = true"):
        mem.step(obs[:, 0], None, None)


def test_ssm_step_tokens_do_not_combine_with_tokens_of_the_last_state():
    with pytest.raises(InvalidModelConfig, match="does not combine with state_tokens"):
        SSMMemoryConfig(step_tokens=True, state_tokens=True)
