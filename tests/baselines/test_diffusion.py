"""The hand-written scheduler against closed forms: cosine ᾱ, DDPM posterior, DDIM, q_sample statistics."""

import math

import pytest
import torch

from pomdiffuser.diffusion import DiffusionConfig, GaussianDiffusion
from pomdp_plan_bench.errors import InvalidModelConfig


def test_cosine_alphas_cumprod_matches_nichol_dhariwal_closed_form():
    k_total, s = 100, 0.008
    d = GaussianDiffusion(DiffusionConfig(num_steps=k_total, schedule="cosine"))
    f = lambda t: math.cos((t / k_total + s) / (1 + s) * math.pi / 2) ** 2
    expected = torch.tensor([f(t) / f(0) for t in range(1, k_total + 1)])
    # the last few steps differ only where β is clipped at 0.999
    unclipped = torch.tensor([1 - f(t) / f(t - 1) < 0.999 for t in range(1, k_total + 1)])
    assert unclipped[:-1].all()
    torch.testing.assert_close(d.alphas_cumprod[unclipped], expected[unclipped].float(), atol=1e-6, rtol=1e-5)
    assert (d.betas <= 0.999 + 1e-6).all() and (d.betas > 0).all()
    assert d.alphas_cumprod[0] > 0.999 and d.alphas_cumprod[-1] < 1e-3


def test_ddim_eta_one_is_the_ddpm_posterior():
    torch.manual_seed(0)
    d = GaussianDiffusion(DiffusionConfig(num_steps=50))
    x, eps = torch.randn(4, 6, 3), torch.randn(4, 6, 3)
    for k in (49, 20, 1):
        ac, ac_prev = d.alphas_cumprod[k], d.alphas_cumprod[k - 1]
        sigma2 = (1 - ac_prev) / (1 - ac) * (1 - ac / ac_prev)
        torch.testing.assert_close(sigma2, d.posterior_variance[k], atol=1e-7, rtol=1e-5)
        zero = torch.zeros_like(x)
        mean_ddim = d.ddim_step(eps, x, k, k - 1, zero, eta=1.0)
        mean_ddpm = d.ddpm_step(eps, x, k, zero)
        torch.testing.assert_close(mean_ddim, mean_ddpm, atol=1e-5, rtol=1e-5)
        noise = torch.randn_like(x)
        torch.testing.assert_close(
            d.ddim_step(eps, x, k, k - 1, noise, eta=1.0) - mean_ddim,
            d.posterior_variance[k].sqrt() * noise,
            atol=1e-5,
            rtol=1e-5,
        )


def test_posterior_mean_is_the_closed_form():
    d = GaussianDiffusion(DiffusionConfig(num_steps=30, schedule="linear"))
    x0, xk = torch.randn(2, 4, 2), torch.randn(2, 4, 2)
    k = torch.tensor([5, 17])
    mean, var = d.posterior(x0, xk, k)
    torch.testing.assert_close(var.flatten(), d.posterior_variance[k])
    for i in range(2):
        j = int(k[i])
        a, ac, ac_prev = 1 - d.betas[j], d.alphas_cumprod[j], d.alphas_cumprod[j - 1]
        expected = (ac_prev.sqrt() * d.betas[j] * x0[i] + a.sqrt() * (1 - ac_prev) * xk[i]) / (1 - ac)
        torch.testing.assert_close(mean[i], expected, atol=1e-5, rtol=1e-5)


def test_q_sample_statistics():
    d = GaussianDiffusion(DiffusionConfig(num_steps=100))
    g = torch.Generator().manual_seed(0)
    x0 = torch.full((20000, 1, 1), 2.0)
    k = torch.full((20000,), 40)
    xk = d.q_sample(x0, k, torch.randn(x0.shape, generator=g))
    ac = d.alphas_cumprod[40]
    assert abs(xk.mean() - 2.0 * ac.sqrt()) < 0.02
    assert abs(xk.var() - (1 - ac)) < 0.02


def eps_fn(x, k):
    return 0.3 * x + 0.01 * k[:, None, None].float()


def test_ddim_sampling_is_deterministic_under_a_seed():
    d = GaussianDiffusion(DiffusionConfig(num_steps=40))
    run = lambda seed, **kw: d.sample(
        eps_fn, (2, 5, 3), device="cpu", steps=10, generator=torch.Generator().manual_seed(seed), **kw
    )
    torch.testing.assert_close(run(1), run(1), atol=0, rtol=0)
    assert not torch.equal(run(1), run(2))
    torch.testing.assert_close(run(3, method="ddpm"), run(3, method="ddpm"), atol=0, rtol=0)
    # η = 0 adds no noise after x_K; η = 1 does, and temperature 0 switches it off again
    assert not torch.equal(run(1, eta=1.0), run(1))
    x = torch.randn((2, 5, 3), generator=torch.Generator().manual_seed(1))  # the sampler's x_K
    ks = d.timesteps(10)
    for i, k in enumerate(ks):
        k_prev = ks[i + 1] if i + 1 < len(ks) else -1
        x = d.ddim_step(eps_fn(x, torch.full((2,), k)), x, k, k_prev, torch.zeros_like(x), eta=1.0)
    torch.testing.assert_close(run(1, eta=1.0, temperature=0.0), x, atol=1e-6, rtol=1e-6)


def test_inpainting_keeps_known_values():
    d = GaussianDiffusion(DiffusionConfig(num_steps=20))
    mask = torch.zeros(2, 5, dtype=torch.bool)
    mask[:, 0] = True
    values = torch.randn(2, 5, 3)
    x = d.sample(
        eps_fn, (2, 5, 3), device="cpu", steps=5, known=(mask, values), generator=torch.Generator().manual_seed(0)
    )
    torch.testing.assert_close(x[:, 0], values[:, 0])


def test_timesteps_and_bad_options():
    d = GaussianDiffusion(DiffusionConfig(num_steps=100))
    assert d.timesteps(100) == list(range(99, -1, -1))
    ks = d.timesteps(10)
    assert ks[0] == 99 and ks[-1] == 0 and len(ks) == 10
    with pytest.raises(InvalidModelConfig, match="sampling steps"):
        d.timesteps(0)
    with pytest.raises(InvalidModelConfig, match="method"):
        d.sample(eps_fn, (1, 2, 1), device="cpu", method="euler")
    with pytest.raises(InvalidModelConfig, match="schedule"):
        GaussianDiffusion(DiffusionConfig(schedule="sigmoid"))


def point_oracle(d: GaussianDiffusion, point: torch.Tensor):
    """The exact ε of a data distribution that is the single point `point`: ε = (x_k - sqrt(ᾱ_k) x_0) / sqrt(1 - ᾱ_k)."""

    def eps(x, k):
        ac = d.alphas_cumprod[k].reshape(-1, *([1] * (x.dim() - 1)))
        return (x - ac.sqrt() * point) / (1 - ac).sqrt()

    return eps


@pytest.mark.parametrize("schedule", ["cosine", "linear"])
@pytest.mark.parametrize("method,steps", [("ddpm", None), ("ddpm", 7), ("ddim", None), ("ddim", 3), ("ddim", 1)])
def test_sampling_with_the_exact_eps_of_a_point_returns_that_point(schedule, method, steps):
    # Every step's x̂_0 is then the point itself, so any error in the posterior, the DDIM update,
    # the timestep sub-sequence or the noise handling shows up as a miss.
    d = GaussianDiffusion(DiffusionConfig(num_steps=50, schedule=schedule, clip_sample=5.0))
    point = (torch.rand(1, 6, 3, generator=torch.Generator().manual_seed(0)) * 2 - 1) * 2  # inside the clip
    for eta in (0.0, 1.0):
        x = d.sample(
            point_oracle(d, point),
            (4, 6, 3),
            device="cpu",
            method=method,
            steps=steps,
            eta=eta,
            generator=torch.Generator().manual_seed(1),
        )
        torch.testing.assert_close(x, point.expand(4, 6, 3), atol=1e-4, rtol=0)


def test_inpainted_steps_are_the_given_values_and_the_rest_follows_the_oracle():
    d = GaussianDiffusion(DiffusionConfig(num_steps=30))
    point = torch.randn(1, 5, 2, generator=torch.Generator().manual_seed(0)).clamp(-2, 2)
    mask = torch.zeros(3, 5, dtype=torch.bool)
    mask[:, 0] = True
    mask[1, 3] = True
    values = torch.randn(3, 5, 2, generator=torch.Generator().manual_seed(2)) * 3  # not the point: kept anyway
    for method, steps in (("ddpm", None), ("ddpm", 5), ("ddim", 4)):
        x = d.sample(
            point_oracle(d, point),
            (3, 5, 2),
            device="cpu",
            method=method,
            steps=steps,
            known=(mask, values),
            generator=torch.Generator().manual_seed(3),
        )
        assert torch.equal(x[mask], values[mask]), method
        torch.testing.assert_close(x[~mask], point.expand(3, 5, 2)[~mask], atol=1e-4, rtol=0)


def test_x0_range_bounds_every_estimate_and_so_the_sample():
    d = GaussianDiffusion(DiffusionConfig(num_steps=20))
    point = torch.tensor([[[0.5, -3.0, 4.0]]]).expand(1, 4, 3)
    low, high = torch.tensor([-1.0, -1.0, -1.0]), torch.tensor([1.0, 1.0, 2.0])
    for method, steps in (("ddpm", None), ("ddim", 5)):
        x = d.sample(
            point_oracle(d, point),
            (2, 4, 3),
            device="cpu",
            method=method,
            steps=steps,
            x0_range=(low, high),
            generator=torch.Generator().manual_seed(0),
        )
        # the last step returns x̂_0 itself, which the range clamps: the in-range value is kept exactly
        torch.testing.assert_close(x, torch.tensor([0.5, -1.0, 2.0]).expand(2, 4, 3), atol=1e-5, rtol=0)


def exact_output(d: GaussianDiffusion, point: torch.Tensor):
    """The exact network output, under d's objective, for a data distribution that is the single point `point`."""

    def out(x, k):
        ac = d.alphas_cumprod[k].reshape(-1, *([1] * (x.dim() - 1)))
        eps = (x - ac.sqrt() * point) / (1 - ac).sqrt()
        return d.target(point.expand_as(x), k, eps)

    return out


@pytest.mark.parametrize("objective", ["eps", "x0", "v"])
def test_every_objective_splits_its_own_target_back_into_x0_and_eps(objective):
    d = GaussianDiffusion(DiffusionConfig(num_steps=50, objective=objective))
    g = torch.Generator().manual_seed(0)
    x0, noise = torch.randn(6, 4, 3, generator=g), torch.randn(6, 4, 3, generator=g)
    k = torch.tensor([0, 1, 10, 25, 48, 49])
    xk = d.q_sample(x0, k, noise)
    x0_hat, eps_hat = d.split_output(d.target(x0, k, noise), xk, k)
    # k = 49 has ᾱ ~ 1e-6: recovering x0 from ε divides by sqrt(ᾱ), so float32 keeps ~1e-2 there
    torch.testing.assert_close(x0_hat[:-1], x0[:-1], atol=2e-3, rtol=0)
    torch.testing.assert_close(eps_hat[1:], noise[1:], atol=2e-3, rtol=0)


@pytest.mark.parametrize("objective", ["x0", "v"])
@pytest.mark.parametrize("method,steps", [("ddpm", None), ("ddpm", 7), ("ddim", 3), ("ddim", 1)])
def test_sampling_with_the_exact_output_of_a_point_returns_that_point_for_x0_and_v(objective, method, steps):
    d = GaussianDiffusion(DiffusionConfig(num_steps=50, objective=objective, clip_sample=5.0))
    point = (torch.rand(1, 6, 3, generator=torch.Generator().manual_seed(0)) * 2 - 1) * 2
    for eta in (0.0, 1.0):
        x = d.sample(
            exact_output(d, point),
            (4, 6, 3),
            device="cpu",
            method=method,
            steps=steps,
            eta=eta,
            generator=torch.Generator().manual_seed(1),
        )
        torch.testing.assert_close(x, point.expand(4, 6, 3), atol=1e-4, rtol=0)


def test_ddpm_and_ddim_read_the_same_x0_from_one_output_whatever_the_objective():
    g = torch.Generator().manual_seed(0)
    x, out = torch.randn(3, 5, 2, generator=g), torch.randn(3, 5, 2, generator=g)
    for objective in ("eps", "x0", "v"):
        d = GaussianDiffusion(DiffusionConfig(num_steps=30, objective=objective, clip_sample=None))
        for k in (29, 12, 1):
            kk = torch.full((3,), k)
            x0 = d.predict_x0(x, kk, out)
            zero = torch.zeros_like(x)
            # DDIM with η = 1 over one step is the DDPM posterior: both built on the same x̂_0
            torch.testing.assert_close(
                d.ddim_step(out, x, k, k - 1, zero, eta=1.0), d.ddpm_step(out, x, k, zero), atol=1e-4, rtol=1e-4
            )
            torch.testing.assert_close(d.posterior(x0, x, kk)[0], d.ddpm_step(out, x, k, zero), atol=1e-5, rtol=1e-5)


def test_the_x0_loss_is_zero_for_the_clean_plan_and_an_unknown_objective_is_refused():
    d = GaussianDiffusion(DiffusionConfig(num_steps=20, objective="x0"))
    x0 = torch.randn(4, 5, 3)
    assert float(d.training_loss(lambda x, k: x0, x0, generator=torch.Generator().manual_seed(0))) == 0.0
    with pytest.raises(InvalidModelConfig, match="objective"):
        GaussianDiffusion(DiffusionConfig(objective="score"))
