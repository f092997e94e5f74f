"""`pomdp-bench quickstart`: the whole pipeline on a laptop CPU, in one call.

1. build the `memorymaze2d-9x9-mini` dataset (64 training maps x 1,000 steps; seconds),
2. train SSM-POMDiffuser on it within a time budget (`minutes`, default 10),
3. score the reference agents (random, memoryless, context-oracle, oracle) and the trained model
   on the test split of MemoryMaze2D-9x9-v2 (test maps 0..episodes-1),
4. print the leaderboard and save it (Markdown, CSV, PNG figure) under `out`.

`tiny=True` shrinks every stage (a 16-wide model, 30 steps, 3 episodes) for tests.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pomdiffuser.training.config import ConfigFile, ExperimentConfig, parse_config_file

ENV_ID = "MemoryMaze2D-9x9-v2"
REFERENCES: tuple[str, ...] = ("random", "memoryless", "context-oracle", "oracle")
AGENT = "pomdiffuser.agent:load"
LABEL = "SSM-POMDiffuser"  # the trained model's name on the leaderboard

# The embedded default: what `pomdp-bench quickstart` trains (baselines/configs/ holds the paper-scale
# and CPU-scale experiments; this one fits 10 minutes of a laptop CPU on the mini dataset).
QUICKSTART_TOML = """
name = "quickstart"

[data]
dataset = "memorymaze2d-9x9-mini"
context_length = 100
horizon = 32
goal = "dataset"
stop_at_goal = true
plan_starts = "context_goal"  # a fresh goal whose cell the context visited, as in plan mode

[model]
kind = "pomdiffuser"
memory = "ssm"
planner = "transformer"

[model.memory_args]
d_model = 64
num_layers = 2
d_state = 8
state_tokens = true

[model.planner_args]
d_model = 64
num_layers = 2

[model.diffusion]
num_steps = 50
objective = "x0"

[model.inverse_dynamics]
d_model = 64
num_layers = 2

[train]
steps = 2000
batch_size = 32
lr = 1e-3
warmup_steps = 100
ema_decay = 0.995

[plan]
method = "ddim"
steps = 10

[run]
log_every = 25
checkpoint_every = 250
max_minutes = 10
"""

# --tiny: the same pipeline in seconds (a smoke test, not a result).
TINY_OVERRIDES: dict[str, dict[str, Any]] = {
    "data": {"context_length": 16, "horizon": 8},
    "model": {
        "memory_args": {"d_model": 16, "num_layers": 1, "d_state": 4},
        "planner_args": {"d_model": 32, "num_layers": 1, "num_heads": 2},  # >= the 27 planned values
        "diffusion": {"num_steps": 5},
        "inverse_dynamics": {"d_model": 16, "num_layers": 1, "num_heads": 2},
    },
    "train": {"steps": 30, "batch_size": 8, "warmup_steps": 5},
    "plan": {"steps": 3},
    "run": {"log_every": 10, "checkpoint_every": 30},
}


@dataclass(frozen=True)
class QuickstartResult:
    """What the quickstart wrote."""

    out_dir: Path
    checkpoint: Path
    results: list[Path]  # one score JSON per agent
    leaderboard: str  # the Markdown table
    markdown: Path
    figure: Path
    train_step: int


def quickstart_config(
    out: str | Path, minutes: float | None = None, steps: int | None = None, tiny: bool = False
) -> ConfigFile:
    """The embedded config with the run's budget and folder."""
    config = parse_config_file(QUICKSTART_TOML, "the quickstart config")
    if tiny:
        config = config.with_overrides(**{k: dict(v) for k, v in TINY_OVERRIDES.items()})
    run: dict[str, object] = {"out_dir": str(Path(out) / "train")}
    train: dict[str, object] = {}
    if minutes is not None:
        run["max_minutes"] = float(minutes)
    if steps is not None:
        train["steps"] = int(steps)
        train["warmup_steps"] = min(config.experiment.train.warmup_steps, max(0, int(steps) // 10))
    return config.with_overrides(train=train, run=run)


def quickstart(
    out: str | Path = "runs/quickstart",
    minutes: float = 10.0,
    steps: int | None = None,
    episodes: int = 100,
    tiny: bool = False,
    progress: bool = True,
) -> QuickstartResult:
    """Run the four stages (see the module docstring); return where everything went."""
    from pomdiffuser.training.loop import train
    from pomdp_plan_bench.scoring.harness import ScoreConfig, format_table, score_to_file
    from pomdp_plan_bench.scoring.leaderboard import write_leaderboard

    out = Path(out)
    if tiny:
        episodes = min(episodes, 3)
    config = quickstart_config(out, minutes=minutes, steps=steps, tiny=tiny)
    cfg = config.experiment
    result = train(cfg, config.run, progress=progress)  # builds the mini dataset on first use
    dataset_id = _dataset_id(cfg)
    paths = []
    for agent in (*REFERENCES, AGENT):
        path = out / "results" / f"{agent.replace(':', '_').replace('.', '_')}.json"
        sc = ScoreConfig(
            env_id=ENV_ID,
            agent=agent,
            checkpoint=str(result.checkpoint) if agent == AGENT else None,
            episodes=episodes,
            seed=0,
            dataset_id=dataset_id,
            label=LABEL if agent == AGENT else None,
        )
        scored = score_to_file(sc, path)
        if progress:
            print(format_table(scored))
        paths.append(path)
    markdown, figure = out / "leaderboard.md", out / "leaderboard.png"
    md = write_leaderboard(
        paths,
        markdown=markdown,
        csv_path=out / "leaderboard.csv",
        figure=figure,
        title=f"Quickstart: SSM-POMDiffuser on {ENV_ID} ({episodes} test maps, {result.step} training steps)",
    )
    return QuickstartResult(
        out_dir=out,
        checkpoint=result.checkpoint,
        results=paths,
        leaderboard=md,
        markdown=markdown,
        figure=figure,
        train_step=result.step,
    )


def _dataset_id(cfg: ExperimentConfig) -> str:
    from pomdiffuser.training.data import resolve_card

    card = resolve_card(cfg.data)
    return card.dataset_id if card is not None else cfg.data.dataset
