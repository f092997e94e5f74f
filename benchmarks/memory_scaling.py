"""Memory scaling of the POMDiffuser family on CPU (the paper's Figure 6 study).

For context lengths L it measures, per model:
  - train step: wall time of one forward + backward of `model.loss(batch)` (memory + denoiser; no
    inverse dynamics), the fastest of --reps runs after one warm-up (the minimum, as timeit does:
    on a shared machine other processes only ever add time);
  - activation memory: bytes of the tensors autograd saves for the backward pass of that step,
    counted once per storage (a `saved_tensors_hooks` pack hook). This is the part of the peak
    training memory that grows with L; it is deterministic, unlike RSS on a shared machine. (The
    SDPA attention kernels keep O(L) softmax statistics, not the L x L matrix, so attention memory
    can look linear while its time is quadratic.);
  - belief update: latency of folding one more step into the memory. GRU / SSM: `belief_step`
    after a prefill (O(1) in L); Transformer memory: re-encoding the last N steps (no KV cache);
    homogeneous: none (it re-reads the whole context at every denoising step);
  - plan: latency of `plan(...)` with DDIM (--plan-steps), batch 1.

Expected: GRU and SSM train steps near-linear in L (SSM time(4096)/time(512) <= 9), the Transformer
memory and the homogeneous model super-linear. Prints a table and the ratios, saves a plot to --out.

    python benchmarks/memory_scaling.py            # L in 256..4096, a few minutes on 2 cores
    python benchmarks/memory_scaling.py --quick    # L up to 2048, one repetition
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import torch

from pomdiffuser import (
    ActionSpec,
    DiffusionConfig,
    GRUMemoryConfig,
    HomogeneousDiffuser,
    HomogeneousDiffuserConfig,
    POMDiffuser,
    POMDiffuserConfig,
    SSMMemoryConfig,
    TorchBatch,
    TransformerDenoiserConfig,
    TransformerMemoryConfig,
)
from pomdp_plan_bench.fileio import atomic_path

OBS_DIM, N_ACTIONS, HORIZON, D_MODEL = 27, 4, 32, 32  # a MemoryMaze-2D-like observation (3x3 RGB)


def build_models(max_len: int) -> dict[str, torch.nn.Module]:
    action = ActionSpec(True, N_ACTIONS)
    planner = TransformerDenoiserConfig(d_model=D_MODEL, num_layers=2, num_heads=4)
    base = POMDiffuserConfig(
        obs_dim=OBS_DIM,
        action=action,
        horizon=HORIZON,
        memory=None,
        planner=planner,
        diffusion=DiffusionConfig(num_steps=20, clip_sample=3.0),
        inverse_dynamics=None,
    )
    mems = {
        "GRU": GRUMemoryConfig(d_model=D_MODEL, num_layers=1),
        "SSM": SSMMemoryConfig(d_model=D_MODEL, num_layers=2, d_state=8, backend="fused"),  # the CPU default
        "SSM (sequential)": SSMMemoryConfig(d_model=D_MODEL, num_layers=2, d_state=8, backend="sequential"),
        "SSM (parallel scan)": SSMMemoryConfig(d_model=D_MODEL, num_layers=2, d_state=8, backend="parallel"),
        "Transformer": TransformerMemoryConfig(d_model=D_MODEL, num_layers=2, num_heads=4, max_len=max_len),
    }
    models: dict[str, torch.nn.Module] = {k: POMDiffuser(dataclasses.replace(base, memory=m)) for k, m in mems.items()}
    models["Homogeneous"] = HomogeneousDiffuser(
        HomogeneousDiffuserConfig(
            OBS_DIM,
            action,
            HORIZON,
            d_model=D_MODEL,
            num_layers=2,
            num_heads=4,
            diffusion=DiffusionConfig(num_steps=20, clip_sample=3.0),
            inverse_dynamics=None,
        )
    )
    return models


def make_batch(b: int, length: int, device: torch.device) -> TorchBatch:
    g = torch.Generator().manual_seed(0)
    return TorchBatch(
        context_obs=torch.randn(b, length, OBS_DIM, generator=g),
        context_actions=torch.randint(0, N_ACTIONS, (b, length), generator=g),
        plan_obs=torch.randn(b, HORIZON, OBS_DIM, generator=g),
        plan_actions=torch.randint(0, N_ACTIONS, (b, HORIZON), generator=g),
        goal=torch.zeros(b, 0),
        mask=torch.ones(b, length, dtype=torch.bool),
    ).to(device)


def train_step(model: torch.nn.Module, batch: TorchBatch) -> tuple[float, int]:
    """(seconds, saved-activation bytes) of one forward + backward."""
    seen: dict[tuple[int, int], int] = {}

    def pack(t: torch.Tensor) -> torch.Tensor:
        st = t.untyped_storage()
        seen[(st.data_ptr(), st.device.index or 0)] = st.nbytes()
        return t

    model.zero_grad(set_to_none=True)
    t0 = time.perf_counter()
    with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
        loss = model.loss(batch)
    loss.backward()
    return time.perf_counter() - t0, sum(seen.values())


@torch.no_grad()
def belief_latency(name: str, model: torch.nn.Module, batch: TorchBatch, n: int = 20) -> float | None:
    """Seconds to fold one more step into the memory."""
    current = batch.plan_obs[:1, 0]
    ctx, acts, mask = batch.context_obs[:1], batch.context_actions[:1], batch.mask[:1]
    if isinstance(model, HomogeneousDiffuser):
        return None
    if model.memory.can_step:
        _, state = model.belief_prefill(ctx, acts, mask, current)
        t0 = time.perf_counter()
        times = []
        for i in range(n):
            t0 = time.perf_counter()
            _, state = model.belief_step(batch.plan_obs[:1, i % HORIZON], acts[:, -1], state)
            times.append(time.perf_counter() - t0)
        return min(times)
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        model.encode_memory(ctx, acts, mask, current)
        times.append(time.perf_counter() - t0)
    return min(times)


@torch.no_grad()
def plan_latency(model: torch.nn.Module, batch: TorchBatch, steps: int) -> float:
    one = batch[:1]
    t0 = time.perf_counter()
    model.plan_batch(one, steps=steps, generator=torch.Generator().manual_seed(0))
    return time.perf_counter() - t0


def ratio(xs: dict[int, float], hi: int, lo: int) -> str:
    if hi in xs and lo in xs and xs[lo]:
        return f"{xs[hi] / xs[lo]:6.1f}"
    return "     -"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="L up to 2048, one repetition, fewer plan steps")
    p.add_argument("--lengths", type=int, nargs="*", default=None)
    p.add_argument("--batch", type=int, default=2)
    p.add_argument("--reps", type=int, default=None)
    p.add_argument("--plan-steps", type=int, default=None)
    p.add_argument("--threads", type=int, default=1, help="torch threads (1 keeps timings stable on a shared machine)")
    p.add_argument("--device", default="cpu")
    p.add_argument("--only", nargs="*", default=None, help="model names to run (e.g. SSM GRU); default all")
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "out" / "memory_scaling.png")
    args = p.parse_args()
    lengths = args.lengths or ([256, 512, 1024, 2048] if args.quick else [256, 512, 1024, 2048, 4096])
    reps = args.reps or (1 if args.quick else 3)
    plan_steps = args.plan_steps or (5 if args.quick else 10)
    torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    torch.manual_seed(0)
    models = {k: m.to(device) for k, m in build_models(max(lengths)).items() if args.only is None or k in args.only}
    print(
        f"device={device} threads={args.threads} batch={args.batch} H={HORIZON} D={OBS_DIM} d_model={D_MODEL} reps={reps}"
    )
    results: dict[str, dict[str, dict[int, float]]] = {
        k: {"train": {}, "mem": {}, "belief": {}, "plan": {}} for k in models
    }
    header = f"{'model':<20} {'L':>5} {'train step s':>12} {'act MB':>8} {'belief ms':>10} {'plan s':>8}"
    print(header)
    print("-" * len(header))
    for name, model in models.items():
        for length in lengths:
            batch = make_batch(args.batch, length, device)
            model.train()
            train_step(model, batch)  # warm-up
            runs = [train_step(model, batch) for _ in range(reps)]
            t = min(r[0] for r in runs)
            mem = runs[0][1] / 2**20
            model.eval()
            bel = belief_latency(name, model, batch)
            pl = plan_latency(model, batch, plan_steps)
            r = results[name]
            r["train"][length], r["mem"][length], r["plan"][length] = t, mem, pl
            if bel is not None:
                r["belief"][length] = bel
            bel_s = f"{bel * 1e3:10.2f}" if bel is not None else f"{'-':>10}"
            print(f"{name:<20} {length:>5} {t:12.3f} {mem:8.1f} {bel_s} {pl:8.3f}", flush=True)
    lo, hi = (512, max(lengths)) if 512 in lengths else (min(lengths), max(lengths))
    print(
        f"\nratios time(L={hi}) / time(L={lo})  (L ratio {hi / lo:.0f}; linear = {hi / lo:.0f}, quadratic = {(hi / lo) ** 2:.0f})"
    )
    print(f"{'model':<20} {'train':>6} {'act mem':>8} {'belief':>7} {'plan':>6}")
    for name, r in results.items():
        print(
            f"{name:<20} {ratio(r['train'], hi, lo)} {ratio(r['mem'], hi, lo):>8} {ratio(r['belief'], hi, lo):>7} {ratio(r['plan'], hi, lo)}"
        )
    plot(results, args.out)


def plot(results: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # A 2x2 grid at the docs' text width (7 in at 100 dpi), so its text shows at full size there.
    fig, axes = plt.subplots(2, 2, figsize=(7.0, 6.4))
    panels = [
        ("train", "train step (s)"),
        ("mem", "saved activations (MB)"),
        ("belief", "belief update (s)"),
        ("plan", "plan sampling (s)"),
    ]
    for ax, (key, label) in zip(axes.ravel(), panels):
        for i, (name, r) in enumerate(results.items()):
            if r[key]:
                xs = sorted(r[key])
                ax.plot(xs, [r[key][x] for x in xs], marker="o", color=f"C{i}", label=name)
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("context length L", fontsize=10)
        ax.set_title(label, fontsize=11)
        ax.tick_params(labelsize=9)
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=9, frameon=False)
    fig.subplots_adjust(bottom=0.2)
    fig.tight_layout(rect=(0, 0.1, 1, 1))  # room for the shared legend below
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out, keep_suffix=True) as tmp:
        fig.savefig(tmp, dpi=100, format=out.suffix.lstrip(".") or "png")
    print(f"plot saved to {out}")


if __name__ == "__main__":
    main()
