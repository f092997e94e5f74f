"""The planners end to end on tiny synthetic data: losses fall, plans follow the memory, checkpoints round-trip."""

import dataclasses

import pytest
import torch

from pomdiffuser import (
    ActionSpec,
    AutoencoderConfig,
    AutoregressiveConfig,
    AutoregressiveTransformer,
    DiffusionConfig,
    GRUMemoryConfig,
    HomogeneousDiffuser,
    HomogeneousDiffuserConfig,
    InverseDynamics,
    InverseDynamicsConfig,
    NullDiffuser,
    POMDiffuser,
    POMDiffuserConfig,
    SSMMemoryConfig,
    TorchBatch,
    TransformerDenoiser,
    TransformerDenoiserConfig,
    TransformerMemoryConfig,
    UNet1DConfig,
    load_checkpoint,
    save_checkpoint,
)
from pomdp_plan_bench.errors import InvalidModelConfig

D, H, L, G = 2, 8, 6, 2
SMALL_ID = InverseDynamicsConfig(d_model=16, num_layers=1, num_heads=2)
SMALL_PLANNER = TransformerDenoiserConfig(d_model=32, num_layers=2, num_heads=4)


def random_batch(b=4, discrete=True, seed=0, pad=2) -> TorchBatch:
    g = torch.Generator().manual_seed(seed)
    acts = (
        (lambda n: torch.randint(0, 4, (b, n), generator=g))
        if discrete
        else (lambda n: torch.randn(b, n, 2, generator=g))
    )
    mask = torch.ones(b, L, dtype=torch.bool)
    mask[0, :pad] = False
    return TorchBatch(
        torch.randn(b, L, D, generator=g),
        acts(L),
        torch.randn(b, H, D, generator=g),
        acts(H),
        torch.randn(b, G, generator=g),
        mask,
    )


def cue_batch(repeat: int = 16) -> TorchBatch:
    """Two windows: the first context observation is a cue (+1 or -1); the plan walks right or up.

    The cue is 6 steps back, so a planner has to remember it: the current observation is (0, 0) in both.
    """
    ctx = torch.zeros(2, L, D)
    ctx[0, 0, 0], ctx[1, 0, 0] = 1.0, -1.0
    steps = torch.arange(H).float()[:, None] * 0.25
    plan = torch.stack([steps * torch.tensor([1.0, 0.0]), steps * torch.tensor([0.0, 1.0])])
    acts = torch.tensor([0, 1])[:, None].expand(2, H)
    rep = lambda x: x.repeat(repeat, *([1] * (x.dim() - 1)))
    return TorchBatch(
        rep(ctx),
        rep(torch.zeros(2, L, dtype=torch.long)),
        rep(plan),
        rep(acts),
        rep(torch.zeros(2, G)),
        rep(torch.ones(2, L, dtype=torch.bool)),
    )


def pomdiffuser_config(memory, planner=SMALL_PLANNER, discrete=True, **kw) -> POMDiffuserConfig:
    action = ActionSpec(True, 4) if discrete else ActionSpec(False, 2)
    return POMDiffuserConfig(
        obs_dim=D,
        action=action,
        horizon=H,
        goal_dim=G,
        memory=memory,
        planner=planner,
        diffusion=DiffusionConfig(num_steps=20),
        inverse_dynamics=SMALL_ID,
        token_dim=16,
        **kw,
    )


MEMORIES = {
    "gru": GRUMemoryConfig(d_model=16),
    "ssm": SSMMemoryConfig(d_model=16, num_layers=1, d_state=4),
    "transformer": TransformerMemoryConfig(d_model=16, num_layers=1, num_heads=2, max_len=16),
}


def all_models(discrete: bool = True):
    action = ActionSpec(True, 4) if discrete else ActionSpec(False, 2)
    models = {f"pomdiffuser-{k}": POMDiffuser(pomdiffuser_config(m, discrete=discrete)) for k, m in MEMORIES.items()}
    models["pomdiffuser-unet"] = POMDiffuser(
        pomdiffuser_config(MEMORIES["ssm"], UNet1DConfig(dim=8, dim_mults=(1, 2)), discrete)
    )
    models["latent"] = POMDiffuser(
        pomdiffuser_config(
            MEMORIES["ssm"], discrete=discrete, autoencoder=AutoencoderConfig(hidden=16, latent_dim=4, num_down=1)
        )
    )
    models["null"] = NullDiffuser(pomdiffuser_config(MEMORIES["ssm"], discrete=discrete))
    models["homogeneous"] = HomogeneousDiffuser(
        HomogeneousDiffuserConfig(
            D, action, H, goal_dim=G, d_model=16, num_heads=2, diffusion=DiffusionConfig(20), inverse_dynamics=SMALL_ID
        )
    )
    models["autoregressive"] = AutoregressiveTransformer(
        AutoregressiveConfig(D, action, H, goal_dim=G, d_model=16, num_heads=2, inverse_dynamics=SMALL_ID)
    )
    if not discrete:
        models["autoregressive-actions"] = AutoregressiveTransformer(
            AutoregressiveConfig(
                D, action, H, goal_dim=G, d_model=16, num_heads=2, inverse_dynamics=None, plan_actions=True
            )
        )
    return models


@pytest.mark.parametrize("plan_actions", [False, True])
def test_the_cached_autoregressive_rollout_equals_rereading_the_window(plan_actions):
    torch.manual_seed(0)
    cfg = AutoregressiveConfig(
        D,
        ActionSpec(False, 2),
        H,
        goal_dim=G,
        d_model=16,
        num_layers=2,
        num_heads=2,
        inverse_dynamics=None if plan_actions else SMALL_ID,
        plan_actions=plan_actions,
    )
    model = AutoregressiveTransformer(cfg).eval()
    if plan_actions:
        model.set_action_stats(torch.tensor([[-1.0, 0.0], [1.0, 4.0]]))
    batch = random_batch(discrete=False)  # its contexts are left-padded
    plan = model.plan_batch(batch)
    # the same rollout re-reading the whole window at every step, as teacher forcing reads it
    ctx = (model.normalize(batch.context_obs), batch.context_actions, batch.mask)
    obs, acts = model.normalize(batch.plan_obs[:, :1]), None
    with torch.no_grad():
        for i in range(H):
            y = model._outputs(*ctx, obs, acts, batch.goal)[:, -1]
            if plan_actions:
                a = model.action_out(y)[:, None]
                acts = a if acts is None else torch.cat([acts, a], dim=1)
            if i < H - 1:
                obs = torch.cat([obs, model.out(y)[:, None]], dim=1)
    torch.testing.assert_close(plan.obs, model.unnormalize(obs), atol=1e-5, rtol=1e-5)
    if plan_actions:
        raw = (acts * model.action_std + model.action_mean).clamp(min=model.action_low, max=model.action_high)
        torch.testing.assert_close(plan.actions, raw, atol=1e-5, rtol=1e-5)


def test_the_autoregressive_plan_actions_needs_box_actions_and_no_inverse_dynamics():
    with pytest.raises(InvalidModelConfig, match="needs Box actions and no inverse dynamics"):
        AutoregressiveTransformer(
            AutoregressiveConfig(D, ActionSpec(True, 4), H, inverse_dynamics=None, plan_actions=True)
        )
    with pytest.raises(InvalidModelConfig, match=r"remove \[model.inverse_dynamics\]"):
        AutoregressiveTransformer(AutoregressiveConfig(D, ActionSpec(False, 2), H, plan_actions=True))


@pytest.mark.parametrize("discrete", [True, False])
def test_every_model_has_loss_and_plan_with_the_right_shapes(discrete):
    torch.manual_seed(0)
    batch = random_batch(discrete=discrete)
    for name, model in all_models(discrete).items():
        loss = model.loss(batch)
        assert loss.dim() == 0 and torch.isfinite(loss), name
        loss.backward()
        plan = model.plan_batch(batch, steps=4, generator=torch.Generator().manual_seed(0))
        assert plan.obs.shape == (4, H, D) and plan.obs.dtype == torch.float32, name
        assert plan.actions.shape == ((4, H) if discrete else (4, H, 2)), name
        assert plan.actions.dtype == (torch.int64 if discrete else torch.float32), name
        if name != "latent":  # observation-space plans start at the current observation
            torch.testing.assert_close(plan.obs[:, 0], batch.plan_obs[:, 0], atol=1e-5, rtol=1e-5)


def test_checkpoint_round_trip_gives_identical_outputs(tmp_path):
    torch.manual_seed(0)
    batch = random_batch()
    for name, model in all_models().items():
        model.set_normalizer(torch.tensor([0.5, -1.0]), torch.tensor([2.0, 0.5]))
        save_checkpoint(model, tmp_path / f"{name}.pt")
        loaded = load_checkpoint(tmp_path / f"{name}.pt", "cpu")
        assert type(loaded) is type(model) and loaded.config == model.config, name
        for (k, v), (k2, v2) in zip(model.state_dict().items(), loaded.state_dict().items()):
            assert k == k2 and torch.equal(v, v2), (name, k)
        model.eval(), loaded.eval()
        p1 = model.plan_batch(batch, steps=3, generator=torch.Generator().manual_seed(5))
        p2 = loaded.plan_batch(batch, steps=3, generator=torch.Generator().manual_seed(5))
        assert torch.equal(p1.obs, p2.obs) and torch.equal(p1.actions, p2.actions), name
    assert not list(tmp_path.glob("*.tmp"))


def test_null_diffuser_ignores_the_context():
    torch.manual_seed(0)
    model = NullDiffuser(pomdiffuser_config(MEMORIES["ssm"])).eval()
    assert model.memory is None
    a, b = random_batch(seed=0), random_batch(seed=1)
    b = dataclasses.replace(b, plan_obs=a.plan_obs, goal=a.goal)
    pa = model.plan_batch(a, steps=3, generator=torch.Generator().manual_seed(0))
    pb = model.plan_batch(b, steps=3, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(pa.obs, pb.obs)


def test_padded_context_does_not_change_the_homogeneous_plan():
    torch.manual_seed(0)
    model = all_models()["homogeneous"].eval()
    batch = random_batch(pad=3)
    junk = batch.context_obs.clone()
    junk[0, :3] = 100.0
    gen = lambda: torch.Generator().manual_seed(0)
    p1 = model.plan_batch(batch, steps=3, generator=gen())
    p2 = model.plan_batch(dataclasses.replace(batch, context_obs=junk), steps=3, generator=gen())
    torch.testing.assert_close(p1.obs, p2.obs, atol=1e-5, rtol=1e-5)


def train(model, batch, steps, lr=3e-3, loss_fn=None):
    """Adam with a cosine learning-rate decay; returns the losses."""
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    losses = []
    for _ in range(steps):
        loss = (loss_fn or model.loss)(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        losses.append(loss.item())
    return losses


@pytest.mark.parametrize("name", ["pomdiffuser-ssm", "homogeneous", "autoregressive"])
def test_loss_falls_on_a_tiny_dataset(name):
    torch.manual_seed(0)
    model = all_models()[name]
    losses = train(model, cue_batch(4), 60)
    first, last = sum(losses[:10]) / 10, sum(losses[-10:]) / 10
    assert last < 0.6 * first, (first, last)


# The SSM as the maze configs ship it, with state tokens: the last output token alone passed this
# test for 2 of 6 seeds, the state tokens for 6 of 6 (seeds 0-5, measured).
OVERFIT_MEMORIES = {**MEMORIES, "ssm": SSMMemoryConfig(d_model=16, num_layers=2, d_state=8, state_tokens=True)}


@pytest.mark.parametrize("memory", ["ssm", "gru", "transformer"])
def test_pomdiffuser_overfits_plans_that_need_memory(memory):
    torch.manual_seed(0)
    cfg = dataclasses.replace(
        pomdiffuser_config(OVERFIT_MEMORIES[memory]),
        goal_dim=0,
        diffusion=DiffusionConfig(num_steps=20, clip_sample=2.0),
    )
    model = POMDiffuser(cfg)
    batch = cue_batch(16)
    train(model, batch, 500, lr=1e-2)
    model.eval()
    eight = batch[:8]  # 4 of each cue
    plan = model.plan_batch(eight, steps=10, generator=torch.Generator().manual_seed(0))
    own = (plan.obs - eight.plan_obs).abs().mean(dim=(1, 2))
    other = (plan.obs - eight.plan_obs.roll(1, 0)).abs().mean(dim=(1, 2))  # the plan of the other cue
    assert (own < other).all(), f"{memory}: a plan follows the wrong cue: {own.tolist()} vs {other.tolist()}"
    assert own.median() < 0.1 and own.mean() < 0.15, f"{memory}: plan errors {own.tolist()}"
    good = own < 0.1  # inverse dynamics reads the right actions off the plans that are right
    assert torch.equal(plan.actions[good, :-1], eight.plan_actions[good, :-1])


def test_inverse_dynamics_learns_a_toy_mapping():
    torch.manual_seed(0)
    moves = torch.tensor([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])

    def walks(n, seed):
        g = torch.Generator().manual_seed(seed)
        a = torch.randint(0, 4, (n, H), generator=g)
        obs = torch.cat([torch.zeros(n, 1, 2), moves[a].cumsum(1)], 1)[:, :H]  # o_0..o_{H-1}; a_j moves o_j to o_{j+1}
        return obs, a

    model = InverseDynamics(2, ActionSpec(True, 4), InverseDynamicsConfig(d_model=32, num_layers=2, num_heads=4))
    obs, acts = walks(256, 0)
    train(model, None, 150, loss_fn=lambda _: model.loss(obs, acts))
    obs, acts = walks(256, 1)
    pred = model.predict(obs)
    acc = (pred[:, :-1] == acts[:, :-1]).float().mean()  # the last action needs o_H, which a plan does not hold
    assert acc > 0.95, acc


def test_latent_planning_autoencoder_trains_and_checks_the_horizon():
    torch.manual_seed(0)
    cfg = pomdiffuser_config(MEMORIES["ssm"], autoencoder=AutoencoderConfig(hidden=16, latent_dim=4, num_down=2))
    model = POMDiffuser(cfg)
    assert model.plan_len == H // 4 and model.plan_dim == 4
    batch = cue_batch(4)
    losses = train(model, batch, 80, loss_fn=model.autoencoder_loss)
    assert losses[-1] < 0.3 * losses[0]
    scale = model.fit_latent_scale(batch.plan_obs)
    assert scale > 0
    before = [p.detach().clone() for p in model.autoencoder.parameters()]
    model.zero_grad(set_to_none=True)
    model.loss(batch).backward()  # stage 2: the frozen autoencoder gets no gradient
    assert all(p.grad is None for p in model.autoencoder.parameters())
    assert all(torch.equal(a, p) for a, p in zip(before, model.autoencoder.parameters()))
    with pytest.raises(InvalidModelConfig, match="multiple of"):
        POMDiffuser(dataclasses.replace(cfg, horizon=7))


def test_loss_terms_are_reproducible_under_a_generator():
    torch.manual_seed(0)
    batch = random_batch()
    for name, model in all_models().items():
        a = model.loss_terms(batch, generator=torch.Generator().manual_seed(3))
        b = model.loss_terms(batch, generator=torch.Generator().manual_seed(3))
        assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a), name


def test_a_denoiser_narrower_than_the_plan_step_is_refused():
    with pytest.raises(InvalidModelConfig, match="narrower than the plan step"):
        POMDiffuser(
            dataclasses.replace(
                pomdiffuser_config(MEMORIES["ssm"]), obs_dim=40, planner=TransformerDenoiserConfig(d_model=32)
            )
        )
    with pytest.raises(InvalidModelConfig, match="divisible"):
        POMDiffuser(pomdiffuser_config(MEMORIES["ssm"], planner=TransformerDenoiserConfig(d_model=30, num_heads=4)))
    # static columns are not planned, so they do not count against the width
    POMDiffuser(
        dataclasses.replace(
            pomdiffuser_config(MEMORIES["ssm"]),
            obs_dim=40,
            static_columns=tuple(range(10)),
            planner=TransformerDenoiserConfig(d_model=32),
        )
    )


def _three_column_batch() -> TorchBatch:
    """4 windows of a 3-column observation whose column 1 is far from the others' scale."""
    g = torch.Generator().manual_seed(0)
    return TorchBatch(
        torch.randn(4, L, 3, generator=g),
        torch.zeros(4, L, dtype=torch.long),
        torch.randn(4, H, 3, generator=g) * 30 + 50,
        torch.zeros(4, H, dtype=torch.long),
        torch.randn(4, G, generator=g),
        torch.ones(4, L, dtype=torch.bool),
    )


def test_static_columns_are_copied_from_the_current_observation_not_diffused():
    torch.manual_seed(0)
    cfg = dataclasses.replace(pomdiffuser_config(MEMORIES["gru"]), obs_dim=3, static_columns=(1,))
    model = POMDiffuser(cfg).eval()
    model.set_normalizer(torch.tensor([1.0, 50.0, -2.0]), torch.tensor([2.0, 30.0, 0.5]))
    assert model.plan_dim == 2
    batch = _three_column_batch()
    assert torch.isfinite(model.loss(batch))
    plan = model.plan_batch(batch, method="ddpm", generator=torch.Generator().manual_seed(0))
    current = batch.plan_obs[:, 0]
    torch.testing.assert_close(plan.obs[:, :, 1], current[:, None, 1].expand(4, H), atol=1e-4, rtol=0)
    torch.testing.assert_close(plan.obs[:, 0], current, atol=1e-4, rtol=0)  # step 0 is inpainted
    with pytest.raises(InvalidModelConfig, match="static_columns"):
        POMDiffuser(dataclasses.replace(cfg, static_columns=(3,)))


def test_a_latent_plan_encodes_only_the_planned_columns_and_copies_the_static_ones():
    # the maze's goal view is constant through a plan: an autoencoder spending latents on it would
    # squeeze the views (experiments/plan_ceiling.py measures how much that costs)
    torch.manual_seed(0)
    autoencoder = AutoencoderConfig(hidden=16, latent_dim=4, num_down=1)
    cfg = dataclasses.replace(
        pomdiffuser_config(MEMORIES["gru"]), obs_dim=3, static_columns=(1,), autoencoder=autoencoder
    )
    model = POMDiffuser(cfg).eval()
    model.set_normalizer(torch.tensor([1.0, 50.0, -2.0]), torch.tensor([2.0, 30.0, 0.5]))
    assert model.autoencoder.encoder[0].in_channels == 2  # the two planned columns
    batch = _three_column_batch()
    assert torch.isfinite(model.autoencoder_loss(batch))
    model.fit_latent_scale(batch.plan_obs)
    assert torch.isfinite(model.loss(batch))
    plan = model.plan_batch(batch, method="ddpm", generator=torch.Generator().manual_seed(0))
    current = batch.plan_obs[:, 0]
    torch.testing.assert_close(plan.obs[:, :, 1], current[:, None, 1].expand(4, H), atol=1e-4, rtol=0)


def test_the_homogeneous_diffuser_copies_static_columns_and_keeps_them_out_of_the_loss():
    torch.manual_seed(0)
    cfg = HomogeneousDiffuserConfig(
        3,
        ActionSpec(True, 4),
        H,
        goal_dim=G,
        d_model=16,
        num_heads=2,
        diffusion=DiffusionConfig(20),
        inverse_dynamics=None,
        static_columns=(1,),
    )
    model = HomogeneousDiffuser(cfg).eval()
    model.set_normalizer(torch.tensor([1.0, 50.0, -2.0]), torch.tensor([2.0, 30.0, 0.5]))
    g = torch.Generator().manual_seed(0)
    batch = TorchBatch(
        torch.randn(4, L, 3, generator=g),
        torch.zeros(4, L, dtype=torch.long),
        torch.randn(4, H, 3, generator=g) * 30 + 50,
        torch.zeros(4, H, dtype=torch.long),
        torch.randn(4, G, generator=g),
        torch.ones(4, L, dtype=torch.bool),
    )
    current = batch.plan_obs[:, 0]
    plan = model.plan_batch(batch, method="ddpm", generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(plan.obs[:, :, 1], current[:, None, 1].expand(4, H), atol=1e-4, rtol=0)
    torch.testing.assert_close(plan.obs[:, 0], current, atol=1e-4, rtol=0)
    # the planned steps' static column is neither diffused nor fit: changing it changes no loss
    junk = batch.plan_obs.clone()
    junk[:, 1:, 1] += 1000.0
    gen = lambda: torch.Generator().manual_seed(1)
    torch.testing.assert_close(
        model.loss_terms(batch, gen())["diffusion"],
        model.loss_terms(dataclasses.replace(batch, plan_obs=junk), gen())["diffusion"],
    )
    with pytest.raises(InvalidModelConfig, match="static_columns"):
        HomogeneousDiffuser(dataclasses.replace(cfg, static_columns=(0, 1, 2)))


@pytest.mark.parametrize("name", ["null", "homogeneous", "autoregressive"])
def test_the_model_normalizes_the_raw_goal_itself(name):
    # Callers pass the raw goal (as the agent does); the model standardizes it with its own buffers.
    torch.manual_seed(0)
    model = all_models()[name].eval()
    batch = random_batch()
    mean, std = torch.tensor([100.0, -3.0]), torch.tensor([50.0, 0.1])
    raw = dataclasses.replace(batch, goal=batch.goal * std + mean)
    gen = lambda: torch.Generator().manual_seed(0)
    before = model.plan_batch(batch, steps=3, generator=gen())
    model.set_goal_normalizer(mean, std)
    after = model.plan_batch(raw, steps=3, generator=gen())
    torch.testing.assert_close(after.obs, before.obs, atol=1e-4, rtol=1e-4)


def goal_batch(repeat: int = 8) -> TorchBatch:
    """Two windows from the same current observation: goal (+1, 0) walks right, goal (0, +1) walks up."""
    steps = torch.arange(H).float()[:, None] * 0.25
    plan = torch.stack([steps * torch.tensor([1.0, 0.0]), steps * torch.tensor([0.0, 1.0])])
    rep = lambda x: x.repeat(repeat, *([1] * (x.dim() - 1)))
    return TorchBatch(
        rep(torch.zeros(2, L, D)),
        rep(torch.zeros(2, L, dtype=torch.long)),
        rep(plan),
        rep(torch.tensor([0, 1])[:, None].expand(2, H)),
        rep(torch.eye(2) * torch.tensor([40.0, 7.0]) + 3.0),
        rep(torch.ones(2, L, dtype=torch.bool)),
    )


def test_an_overfit_null_diffuser_reproduces_its_plans_with_ddpm_and_ddim():
    # The sampling path end to end: normalized training, raw-goal planning, DDPM and DDIM, unnormalized plans.
    # x̂_0 is clamped to the data range (set_obs_range), as Diffuser clamps to its [-1, 1]: clamped only
    # to the default ±5σ, the same model's DDIM plans were off by a median 0.45 (DDPM: 0.03; measured).
    torch.manual_seed(0)
    cfg = dataclasses.replace(pomdiffuser_config(MEMORIES["ssm"]), diffusion=DiffusionConfig(num_steps=20))
    model = NullDiffuser(cfg)
    model.set_normalizer(torch.tensor([0.8, 0.8]), torch.tensor([0.5, 0.5]))
    model.set_obs_range(torch.zeros(D), torch.full((D,), 1.75))  # the plans' extremes
    model.set_goal_normalizer(torch.tensor([23.0, 6.5]), torch.tensor([20.0, 3.5]))  # the raw goals are far from 0
    batch = goal_batch()
    train(model, batch, 400, lr=1e-2)
    model.eval()
    for method, steps, median in (("ddpm", None, 0.06), ("ddim", 10, 0.1), ("ddim", 20, 0.1)):
        plan = model.plan_batch(batch, method=method, steps=steps, generator=torch.Generator().manual_seed(0))
        err = (plan.obs - batch.plan_obs).abs().amax(dim=(1, 2))  # (16,) the worst step of each plan
        assert err.median() < median, f"{method} {steps}: plan errors {err.tolist()}"
        if method == "ddpm":
            # every plan, not only the median; the worst one's error moves with the CPU's float
            # kernels after 400 steps at lr 1e-2 (0.30 on an AMD EPYC, below 0.3 on the Intel before)
            assert (err < 0.4).all(), f"{method}: plan errors {err.tolist()}"


@pytest.mark.parametrize("name", ["pomdiffuser-ssm", "homogeneous"])
def test_plans_stay_in_the_observation_range(name):
    torch.manual_seed(0)
    model = all_models()[name].eval()  # untrained: its x̂_0 are far outside any range
    model.set_normalizer(torch.tensor([0.5, -1.0]), torch.tensor([2.0, 0.5]))
    low, high = torch.tensor([-0.5, -2.0]), torch.tensor([1.5, 0.0])
    model.set_obs_range(low, high)
    batch = random_batch()
    batch = dataclasses.replace(batch, plan_obs=torch.maximum(torch.minimum(batch.plan_obs, high), low))
    for method in ("ddpm", "ddim"):
        plan = model.plan_batch(batch, method=method, steps=5, generator=torch.Generator().manual_seed(0))
        assert (plan.obs >= low - 1e-5).all() and (plan.obs <= high + 1e-5).all(), method


@pytest.mark.parametrize("discrete", [True, False])
def test_inverse_dynamics_ignores_actions_where_plan_mask_is_false(discrete):
    torch.manual_seed(0)
    model = POMDiffuser(pomdiffuser_config(SSMMemoryConfig(d_model=16, num_layers=1, d_state=4), discrete=discrete))
    batch = random_batch(discrete=discrete)
    plan_mask = torch.ones(4, H, dtype=torch.bool)
    plan_mask[:, 5:] = False  # e.g. after the goal is reached (the sampler's stop_at_goal)
    masked = dataclasses.replace(batch, plan_mask=plan_mask)
    junk = batch.plan_actions.clone()
    junk[:, 5:] = (junk[:, 5:] + 1) % 4 if discrete else junk[:, 5:] + 10.0
    a = model.inverse_dynamics_terms(masked)["inverse_dynamics"]
    b = model.inverse_dynamics_terms(dataclasses.replace(masked, plan_actions=junk))["inverse_dynamics"]
    torch.testing.assert_close(a, b)
    assert not torch.allclose(model.inverse_dynamics_terms(batch)["inverse_dynamics"], a)


def test_the_x0_objective_overfits_plans_that_need_memory():
    torch.manual_seed(0)
    cfg = dataclasses.replace(
        pomdiffuser_config(OVERFIT_MEMORIES["transformer"]),
        goal_dim=0,
        diffusion=DiffusionConfig(num_steps=20, clip_sample=2.0, objective="x0"),
    )
    model = POMDiffuser(cfg)
    batch = cue_batch(16)
    train(model, batch, 300, lr=1e-2)
    model.eval()
    eight = batch[:8]
    plan = model.plan_batch(eight, steps=10, generator=torch.Generator().manual_seed(0))
    own = (plan.obs - eight.plan_obs).abs().mean(dim=(1, 2))
    other = (plan.obs - eight.plan_obs.roll(1, 0)).abs().mean(dim=(1, 2))
    assert (own < other).all() and own.max() < 0.1, own.tolist()


def blind_plan_batch(repeat: int = 16) -> TorchBatch:
    """SMNIST in miniature: the plan's observations are the same in both windows (they show nothing
    of what the agent emits); the actions (+1 or -1 at every step) are set by a cue 6 steps back."""
    ctx = torch.zeros(2, L, D)
    ctx[0, 0, 0], ctx[1, 0, 0] = 1.0, -1.0
    plan = (torch.arange(H).float()[:, None] * 0.25).expand(H, D)[None].expand(2, H, D)  # the step count only
    acts = torch.tensor([1.0, -1.0])[:, None, None].expand(2, H, 2)
    rep = lambda x: x.repeat(repeat, *([1] * (x.dim() - 1)))
    return TorchBatch(
        rep(ctx),
        rep(torch.zeros(2, L, 2)),
        rep(plan.contiguous()),
        rep(acts.contiguous()),
        rep(torch.zeros(2, 0)),
        rep(torch.ones(2, L, dtype=torch.bool)),
    )


def plan_actions_config(**kw) -> POMDiffuserConfig:
    return dataclasses.replace(
        pomdiffuser_config(OVERFIT_MEMORIES["transformer"], discrete=False, **kw),
        goal_dim=0,
        diffusion=DiffusionConfig(num_steps=20, clip_sample=2.0, objective="x0"),
    )


def test_planned_actions_carry_what_the_plan_observations_do_not():
    batch = blind_plan_batch(16)
    eight = batch[:8]
    results = {}
    for plan_actions in (False, True):
        torch.manual_seed(0)
        cfg = plan_actions_config(plan_actions=plan_actions)
        model = POMDiffuser(dataclasses.replace(cfg, inverse_dynamics=None if plan_actions else SMALL_ID))
        if plan_actions:
            model.set_action_stats(batch.plan_actions.reshape(-1, 2))
        train(model, batch, 300, lr=1e-2)
        model.eval()
        plan = model.plan_batch(eight, steps=10, generator=torch.Generator().manual_seed(0))
        assert plan.actions.shape == (8, H, 2)
        results[plan_actions] = (plan.actions - eight.plan_actions).abs().mean().item()
    # inverse dynamics sees two identical observation plans, so it can only answer the mean action (0)
    assert results[False] > 0.5, results
    assert results[True] < 0.1, results


def test_planned_actions_are_standardized_kept_in_range_and_round_trip(tmp_path):
    torch.manual_seed(0)
    model = POMDiffuser(dataclasses.replace(plan_actions_config(plan_actions=True), inverse_dynamics=None))
    batch = blind_plan_batch(2)
    model.set_action_stats(batch.plan_actions.reshape(-1, 2) * 3 + 5)  # actions in [2, 8]
    model.eval()
    plan = model.plan_batch(batch[:4], steps=5, generator=torch.Generator().manual_seed(0))
    assert bool(((plan.actions >= 2 - 1e-5) & (plan.actions <= 8 + 1e-5)).all())  # the training range
    torch.testing.assert_close(plan.obs[:, 0], batch.plan_obs[:4, 0])  # the current observation is inpainted
    save_checkpoint(model, tmp_path / "m.pt")
    again = load_checkpoint(tmp_path / "m.pt")
    torch.testing.assert_close(again.action_mean, model.action_mean)
    replay = again.plan_batch(batch[:4], steps=5, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(replay.actions, plan.actions)


@pytest.mark.parametrize(
    "change, words",
    [
        ({"action": ActionSpec(True, 4)}, "needs Box actions"),
        ({"inverse_dynamics": SMALL_ID}, r"remove \[model.inverse_dynamics\]"),
        ({"autoencoder": AutoencoderConfig(hidden=16, latent_dim=4, num_down=1)}, "observation-space plan"),
    ],
)
def test_plan_actions_refuses_what_it_cannot_plan(change, words):
    cfg = dataclasses.replace(plan_actions_config(plan_actions=True), inverse_dynamics=None)
    with pytest.raises(InvalidModelConfig, match=words):
        POMDiffuser(dataclasses.replace(cfg, **change))


def test_a_time_period_gives_plan_steps_and_context_steps_of_one_phase_the_same_code():
    # SMNIST's pixel index: plan step k and the context step `ago` steps back share a code when k + ago = 0 mod P
    cfg = pomdiffuser_config(
        TransformerMemoryConfig(d_model=16, num_layers=1, num_heads=2, max_len=L + 1),
        planner=dataclasses.replace(SMALL_PLANNER, time_period=4),
    )
    model = POMDiffuser(cfg)
    b = random_batch()
    tokens = model.with_goal(model.encode_memory(b.context_obs, b.context_actions, b.mask, b.plan_obs[:, 0]), b.goal)
    assert tokens.ago.tolist() == [6, 5, 4, 3, 2, 1, 0, -1]  # six context steps, the present, the goal token
    plan, memory = model.planner.time_codes(H, tokens.ago)
    for k in range(H):
        for m, ago in enumerate(tokens.ago.tolist()[:-1]):
            same = torch.equal(plan[k], memory[m])
            assert same == ((k + ago) % 4 == 0), (k, ago)
    assert torch.count_nonzero(memory[-1]) == 0  # the goal token has no step
    assert torch.isfinite(model.loss(b)).all()
    with pytest.raises(InvalidModelConfig, match="time_period needs a memory with one token per step"):
        POMDiffuser(
            pomdiffuser_config(SSMMemoryConfig(d_model=16), planner=dataclasses.replace(SMALL_PLANNER, time_period=4))
        )


@pytest.mark.parametrize(
    "memory", [GRUMemoryConfig(d_model=16, step_tokens=True), SSMMemoryConfig(d_model=16, d_state=4, step_tokens=True)]
)
def test_a_recurrent_memory_with_step_tokens_plans_under_the_last_period_mask(memory):
    planner = dataclasses.replace(SMALL_PLANNER, time_period=4, time_mask=True, time_mask_last=True)
    model = POMDiffuser(pomdiffuser_config(memory, planner=planner))
    b = random_batch()
    tokens = model.with_goal(model.encode_memory(b.context_obs, b.context_actions, b.mask, b.plan_obs[:, 0]), b.goal)
    assert tokens.ago.tolist() == [6, 5, 4, 3, 2, 1, 0, -1]
    loss = model.loss(b)
    loss.backward()
    assert torch.isfinite(loss) and all(p.grad is not None for p in model.memory.parameters())


@pytest.mark.parametrize("last", [False, True])
@pytest.mark.parametrize("padded", [False, True])
def test_a_time_mask_lets_each_plan_step_see_only_the_memory_tokens_of_its_phase(padded, last):
    torch.manual_seed(0)
    # one layer: with two, the second layer's self-attention passes what other plan steps read
    cfg = dataclasses.replace(SMALL_PLANNER, num_layers=1, time_period=4, time_mask=True, time_mask_last=last)
    planner = TransformerDenoiser(3, 16, cfg).eval()
    ago = torch.tensor([9, 8, 7, 6, 5, 4, 3, 2, 1, 0, -1])  # ten steps, then a token of no step (the goal)
    memory = torch.randn(2, 11, 16)
    valid = torch.ones(2, 11, dtype=torch.bool)
    if padded:
        valid[1, :2] = False  # left padding of the second row
    x, k = torch.randn(2, 5, 3), torch.tensor([3, 7])
    base = planner(x, k, memory, valid, memory_ago=ago)
    assert torch.isfinite(base).all()
    for m, a in enumerate(ago.tolist()):
        changed = memory.clone()
        changed[:, m] += 5.0
        moved = (planner(x, k, changed, valid, memory_ago=ago) - base).abs().amax(-1)  # (B, H)
        for step in range(5):
            sees = a < 0 or (step + a == 4 if last else (step + a) % 4 == 0)
            for row in range(2):
                expect = sees and bool(valid[row, m])
                assert bool(moved[row, step] > 1e-6) == expect, (m, a, step, row)


def test_a_plan_step_with_no_token_of_its_phase_sees_every_token_and_a_mask_needs_a_period():
    planner = TransformerDenoiser(3, 16, dataclasses.replace(SMALL_PLANNER, time_period=8, time_mask=True))
    blocked = planner.phase_mask(3, torch.tensor([1, 0]), torch.ones(1, 2, dtype=torch.bool))
    # step 0 sees the present (ago 0) only; steps 1 and 2 have no token of their phase, so they see both
    assert (~blocked[0]).tolist() == [[False, True], [True, True], [True, True]]
    with pytest.raises(InvalidModelConfig, match="time_mask = true needs time_period"):
        TransformerDenoiser(3, 16, dataclasses.replace(SMALL_PLANNER, time_mask=True))
    with pytest.raises(InvalidModelConfig, match="time_mask_last = true needs time_mask = true"):
        TransformerDenoiser(3, 16, dataclasses.replace(SMALL_PLANNER, time_period=8, time_mask_last=True))
    last = TransformerDenoiser(
        3, 16, dataclasses.replace(SMALL_PLANNER, time_period=2, time_mask=True, time_mask_last=True)
    )
    blocked = last.phase_mask(4, torch.tensor([4, 3, 2, 1, 0]), torch.ones(1, 5, dtype=torch.bool))
    # plan step k sees only the token two steps before it, ago 2 - k (not ago 0 or 4, also of step
    # 0's phase); for step 3 that would be a plan step, so it sees every token
    one_hot = [[i == j for i in range(5)] for j in (2, 3, 4)]
    assert (~blocked[0]).tolist() == [*one_hot, [True] * 5]
