"""Belief probing (paper section 5.6, appendix C): how much of the maze layout does the memory hold?

The trained model is frozen. Its memory encodes a burn-in context (L steps and the current
observation, exactly as when it plans) into a belief; a small decoder is trained to predict the
maze's wall grid from that belief alone, on windows of the training dataset, and is evaluated on
the test split's maps (plan-mode resets, the context the scored agent gets). Reported:

* ``probe_mse``: the decoder's wall-grid MSE on the test maps (interior cells; the outer ring is
  always wall and tells nothing), and on the full grid;
* ``mean_layout_mse``: the baseline that predicts the mean training layout for every map;
* ``untrained_mse``: the same probe on a freshly initialized model of the same config (what the
  architecture alone passes through, without learning).

A belief is the recurrent memory's tokens concatenated (SSM / GRU: one token, or with the SSM's
`state_tokens` the output and the state tokens), else the tokens mean-pooled over valid ones (the
Transformer memory's variable number; for the null Diffuser the current-observation token).
Layouts are regenerated from the map seeds (`pomdp_plan_bench.envs.maze.splits`): episode i of a
card is `reset(seed=card.seed + i)` on map `seed % 5000` of the card's split.
Decoders (`decoder=`): "transformer" is the paper's (appendix C): one query per maze cell, starting
from zero tokens plus a learned cell embedding, cross-attends to the belief's tokens; "mlp" maps the
belief vector above to the wall grid.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium
import numpy as np
import torch
from torch import nn

from pomdiffuser.agent import load_agent_checkpoint
from pomdiffuser.model_base import PlanningModel
from pomdiffuser.torch_data import WindowDataset
from pomdiffuser.training.config import config_from_mapping
from pomdiffuser.training.data import ObsLayout, load_training_data
from pomdp_plan_bench.envs.maze.splits import map_index_for_seed, split_map, split_size
from pomdp_plan_bench.errors import AgentError, InvalidArgument, InvalidTrainConfig, PomdpBenchError
from pomdp_plan_bench.fileio import atomic_write_text


@dataclass(frozen=True)
class ProbeResult:
    """Layout-prediction errors on the test maps (lower is better)."""

    checkpoint: str
    model: str  # the model class
    probe_mse: float  # interior cells
    mean_layout_mse: float
    untrained_mse: float | None
    probe_mse_full: float  # all cells, the constant outer wall ring included
    mean_layout_mse_full: float
    train_pairs: int
    test_maps: int
    steps: int
    belief_dim: int
    decoder: str = "mlp"

    def summary(self) -> str:
        lines = [
            f"belief probing of {self.checkpoint} ({self.model}, belief dim {self.belief_dim}); "
            f"{self.train_pairs} training pairs, {self.test_maps} test maps, {self.decoder} decoder, {self.steps} steps",
            f"{'wall-grid MSE on test maps':<34}{'interior':>10}{'full grid':>11}",
            f"{'probe (trained memory)':<34}{self.probe_mse:>10.4f}{self.probe_mse_full:>11.4f}",
            f"{'mean training layout (baseline)':<34}{self.mean_layout_mse:>10.4f}{self.mean_layout_mse_full:>11.4f}",
        ]
        if self.untrained_mse is not None:
            lines.append(f"{'probe (untrained memory, control)':<34}{self.untrained_mse:>10.4f}{'':>11}")
        return "\n".join(lines)


@dataclass(frozen=True)
class Beliefs:
    """N beliefs as memory tokens (N, M, E) with their validity (N, M), and as one vector each (N, V)."""

    tokens: torch.Tensor
    mask: torch.Tensor
    vectors: torch.Tensor

    def __getitem__(self, rows: torch.Tensor) -> Beliefs:
        return Beliefs(self.tokens[rows], self.mask[rows], self.vectors[rows])


class LayoutProbe(nn.Module):
    """belief vector (B, V) -> wall probabilities (B, size*size)."""

    def __init__(self, belief_dim: int, cells: int, hidden: int = 256) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.LayerNorm(belief_dim),
            nn.Linear(belief_dim, hidden),
            nn.GELU(),
            nn.Linear(hidden, hidden),
            nn.GELU(),
            nn.Linear(hidden, cells),
        )

    def forward(self, b: Beliefs) -> torch.Tensor:
        return torch.sigmoid(self.net(b.vectors))


class TransformerLayoutProbe(nn.Module):
    """belief tokens (B, M, E) -> wall probabilities (B, size*size): a Transformer decoder whose
    queries are zero tokens plus a learned embedding of their cell (appendix C)."""

    def __init__(self, token_dim: int, cells: int, d_model: int = 64, num_layers: int = 2, num_heads: int = 4) -> None:
        super().__init__()
        self.cell = nn.Parameter(torch.randn(cells, d_model) * 0.02)
        self.memory = nn.Sequential(nn.LayerNorm(token_dim), nn.Linear(token_dim, d_model))
        layer = nn.TransformerDecoderLayer(
            d_model,
            num_heads,
            dim_feedforward=4 * d_model,
            dropout=0.0,
            activation="gelu",
            batch_first=True,
            norm_first=True,
        )
        self.decoder = nn.TransformerDecoder(layer, num_layers)
        self.out = nn.Sequential(nn.LayerNorm(d_model), nn.Linear(d_model, 1))

    def forward(self, b: Beliefs) -> torch.Tensor:
        queries = self.cell[None].expand(b.tokens.shape[0], -1, -1)  # zero tokens + cell embeddings
        z = self.decoder(queries, self.memory(b.tokens), memory_key_padding_mask=~b.mask)
        return torch.sigmoid(self.out(z)[..., 0])


PROBE_DECODERS = ("transformer", "mlp")


@torch.no_grad()
def beliefs(
    model: PlanningModel,
    ctx_obs: np.ndarray,
    ctx_act: np.ndarray,
    mask: np.ndarray,
    current: np.ndarray,
    batch: int = 256,
) -> Beliefs:
    """The memory tokens of N contexts (raw observations, as the model plans from them), and their vectors."""
    if not hasattr(model, "encode_memory"):
        raise InvalidTrainConfig(
            f"{type(model).__name__} has no separate memory to probe; probing needs a "
            "POMDiffuser or null-Diffuser checkpoint."
        )
    tokens, masks = [], []
    dev = model.device
    for i in range(0, len(ctx_obs), batch):
        sl = slice(i, i + batch)
        tok = model.encode_memory(
            torch.from_numpy(ctx_obs[sl]).to(dev),
            torch.from_numpy(ctx_act[sl]).to(dev),
            torch.from_numpy(mask[sl]).to(dev),
            torch.from_numpy(current[sl]).to(dev),
        )
        tokens.append(tok.tokens.cpu())
        masks.append(tok.mask.cpu())
    t, m = torch.cat(tokens), torch.cat(masks)
    if model.memory is not None and model.memory.can_step:  # a state's fixed number of tokens: keep them all
        vectors = t.flatten(1)
    else:
        w = m.float()[..., None]
        vectors = (t * w).sum(1) / w.sum(1).clamp_min(1)
    return Beliefs(t, m, vectors)


def _train_pairs(cfg, layout: ObsLayout, n: int, seed: int, size: int) -> tuple[tuple, np.ndarray]:
    """n training windows (context, current obs) and the wall grids of their maps."""
    data = load_training_data(cfg.data)
    if data.card is None:
        raise InvalidTrainConfig(f"probing needs the dataset card of {cfg.data.dataset} to know each episode's map.")
    split = data.card.env_kwargs.get("split", "train")
    ds = WindowDataset(
        data.arrays,
        cfg.data.context_length,
        cfg.data.horizon,
        n,
        seed=seed,
        goal=cfg.data.goal,
        min_context=cfg.data.context_length,
    )  # full contexts, as at test time
    episode, p = ds.sampler.window_starts(n)
    wb = ds.sampler.gather(episode, p)
    walls = (
        np.stack(
            [split_map(split, size, map_index_for_seed(split, data.card.episode_seed(int(e)))).walls for e in episode]
        )
        .reshape(n, -1)
        .astype(np.float32)
    )
    return (wb.context_obs, wb.context_actions, wb.mask, wb.plan_obs[:, 0]), walls


def _test_pairs(env_id: str, layout: ObsLayout, context_length: int, maps: int, size: int) -> tuple[tuple, np.ndarray]:
    """The contexts the scored agent gets on test maps 0..maps-1, and those maps' wall grids."""
    env = gymnasium.make(env_id, split="test", mode="plan")
    obs_l, act_l, mask_l, cur_l, walls = [], [], [], [], []
    try:
        for i in range(maps):
            obs, info = env.reset(seed=i)
            ctx = info["context"]
            flat = layout.flatten(ctx.observations)[-context_length:]
            acts = np.asarray(ctx.actions)[-context_length:]
            pad = context_length - len(acts)
            o = np.zeros((context_length, layout.obs_dim), np.float32)
            a = np.zeros(context_length, np.int64)
            m = np.zeros(context_length, bool)
            o[pad:], a[pad:], m[pad:] = flat, acts, True
            obs_l.append(o)
            act_l.append(a)
            mask_l.append(m)
            cur_l.append(layout.flatten({k: np.asarray(v)[None] for k, v in obs.items()})[0])
            walls.append(split_map("test", size, map_index_for_seed("test", i)).walls.reshape(-1))
    finally:
        env.close()
    return (np.stack(obs_l), np.stack(act_l), np.stack(mask_l), np.stack(cur_l)), np.stack(walls).astype(np.float32)


def fit_probe(
    h_train: Beliefs, y_train: torch.Tensor, steps: int, seed: int, decoder: str, batch: int = 256
) -> nn.Module:
    gen = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    cells = y_train.shape[1]
    if decoder == "transformer":
        probe = TransformerLayoutProbe(h_train.tokens.shape[-1], cells)
    else:
        probe = LayoutProbe(h_train.vectors.shape[1], cells)
    opt = torch.optim.AdamW(probe.parameters(), lr=1e-3, weight_decay=1e-4)
    n = len(y_train)
    for _ in range(steps):
        idx = torch.randint(0, n, (min(batch, n),), generator=gen)
        loss = (probe(h_train[idx]) - y_train[idx]).pow(2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    return probe.eval()


def probe(
    checkpoint: str | Path,
    steps: int = 2000,
    train_windows: int = 4096,
    test_maps: int = 100,
    seed: int = 0,
    control: bool = True,
    out: str | Path | None = None,
    device: str = "cpu",
    decoder: str = "transformer",
) -> ProbeResult:
    """Freeze the checkpoint's memory, fit a layout decoder on its beliefs, score it on the test maps."""
    if decoder not in PROBE_DECODERS:
        raise InvalidTrainConfig(f"probe decoder {decoder!r} is unknown; expected one of {PROBE_DECODERS}.")
    n_test = split_size("test")
    for name, value, low, high in (
        ("test_maps", test_maps, 1, n_test),
        ("train_windows", train_windows, 1, None),
        ("steps", steps, 1, None),
    ):
        if isinstance(value, bool) or not isinstance(value, int) or value < low or (high is not None and value > high):
            bound = f"in [{low}, {high}]" if high is not None else f">= {low}"
            why = f" (the test split has {n_test} maps; more would repeat them)" if high is not None else ""
            raise InvalidArgument(f"probe: {name}={value!r} must be an int {bound}{why}.")
    try:
        model, blob = load_agent_checkpoint(checkpoint, device)
    except PomdpBenchError:
        raise
    except Exception as e:  # noqa: BLE001 — a file that is not a checkpoint: torch raises pickle, zip or runtime errors
        raise AgentError(
            f"{checkpoint} is not a checkpoint written by `pomdp-bench train` (reading it raised {type(e).__name__}); "
            "pass a runs/NAME/model.pt."
        ) from None
    model.eval().requires_grad_(False)
    cfg = config_from_mapping(blob["experiment"], str(checkpoint))
    layout = ObsLayout.from_dict(blob["layout"])
    env_id = blob.get("env_id")
    if not env_id or not str(env_id).startswith("MemoryMaze2D"):
        raise InvalidTrainConfig(
            f"belief probing predicts maze layouts; {checkpoint} was trained on {env_id!r} data, "
            "not a MemoryMaze2D dataset."
        )
    size = int(gymnasium.spec(env_id).kwargs.get("size", 9))
    train_x, y_train = _train_pairs(cfg, layout, train_windows, seed, size)
    test_x, y_test = _test_pairs(env_id, layout, cfg.data.context_length, test_maps, size)
    y_tr, y_te = torch.from_numpy(y_train), torch.from_numpy(y_test)
    interior = torch.zeros(size, size, dtype=torch.bool)
    interior[1:-1, 1:-1] = True
    interior = interior.reshape(-1)

    def mse(pred: torch.Tensor, cells: torch.Tensor | None = None) -> float:
        err = (pred - y_te).pow(2)
        return float(err[:, cells].mean() if cells is not None else err.mean())

    def probe_of(m: PlanningModel) -> torch.Tensor:
        h_tr, h_te = beliefs(m, *train_x), beliefs(m, *test_x)
        fitted = fit_probe(h_tr, y_tr, steps, seed, decoder)
        with torch.no_grad():
            return fitted(h_te)

    pred = probe_of(model)
    mean_pred = y_tr.mean(0, keepdim=True).expand_as(y_te)
    untrained = None
    if control:
        torch.manual_seed(seed)
        fresh = type(model)(model.config).to(model.device)
        fresh.load_state_dict(
            {k: v for k, v in model.state_dict().items() if k in ("obs_mean", "obs_std")}, strict=False
        )
        untrained = mse(probe_of(fresh.eval().requires_grad_(False)), interior)
    result = ProbeResult(
        checkpoint=str(checkpoint),
        model=type(model).__name__,
        probe_mse=mse(pred, interior),
        mean_layout_mse=mse(mean_pred, interior),
        untrained_mse=untrained,
        probe_mse_full=mse(pred),
        mean_layout_mse_full=mse(mean_pred),
        train_pairs=train_windows,
        test_maps=test_maps,
        steps=steps,
        belief_dim=int(beliefs(model, *(x[:1] for x in test_x)).vectors.shape[1]),
        decoder=decoder,
    )
    if out is not None:
        path = Path(out)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, json.dumps(asdict(result), indent=2))
    return result


__all__ = [
    "Beliefs",
    "LayoutProbe",
    "PROBE_DECODERS",
    "ProbeResult",
    "TransformerLayoutProbe",
    "beliefs",
    "fit_probe",
    "probe",
]
