"""The memory, planner and model-kind tables: one of one's own is one module plus one registration call."""

from __future__ import annotations

import ast
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch
from torch import nn

sys.path.insert(0, str(Path(__file__).resolve().parent))
from training_fixtures import minari_session_root, tiny_config, tiny_run  # noqa: F401

from pomdiffuser import (
    MEMORIES,
    PLANNERS,
    ActionSpec,
    GRUMemoryConfig,
    POMDiffuser,
    POMDiffuserConfig,
    TorchBatch,
    build_memory,
    load_checkpoint,
    register_memory,
    register_planner,
)
from pomdiffuser.batch import prev_action_valid
from pomdiffuser.checkpoint_classes import config_classes, model_classes
from pomdiffuser.inverse_dynamics import InverseDynamicsConfig
from pomdiffuser.layers import ObsActionEmbedding, masked_mean
from pomdiffuser.memory.base import Memory, MemoryTokens
from pomdiffuser.model_base import PlanningModel, SampledPlan
from pomdiffuser.training import (
    MODEL_KINDS,
    BuildInputs,
    ModelConfig,
    build_model,
    parse_config,
    register_model_kind,
    train,
)
from pomdp_plan_bench.errors import InvalidModelConfig, InvalidTrainConfig

MINIMAL_TOML = 'name = "x"\n[data]\ndataset = "memorymaze2d-9x9-mini"\ncontext_length = 4\nhorizon = 4\n'


@dataclass(frozen=True)
class ToyMemoryConfig:
    d_model: int = 8


class ToyMemory(Memory):
    """One token: the running mean of the embedded (o_t, a_{t-1}) steps, about the least the interface allows."""

    def __init__(self, obs_dim: int, action: ActionSpec, config: ToyMemoryConfig) -> None:
        super().__init__()
        self.d_model = config.d_model
        self.embed = ObsActionEmbedding(obs_dim, action, config.d_model)

    def sequence(self, obs: torch.Tensor, prev_actions: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, None]:
        x = self.embed(obs, prev_actions, prev_action_valid(mask)) * mask[..., None]  # (B, L, E)
        return x.cumsum(1) / mask.cumsum(1).clamp_min(1)[..., None], None

    def forward(self, obs: torch.Tensor, prev_actions: torch.Tensor, mask: torch.Tensor) -> MemoryTokens:
        last = self.sequence(obs, prev_actions, mask)[0][:, -1:]  # (B, 1, E)
        return MemoryTokens(last, torch.ones(last.shape[:2], dtype=torch.bool, device=last.device))


@dataclass(frozen=True)
class ToyPlannerConfig:
    pass


class ToyPlanner(nn.Module):
    """A linear map of the noisy plan and the mean memory token (it ignores the diffusion step)."""

    def __init__(self, plan_dim: int, memory_dim: int, config: ToyPlannerConfig) -> None:
        super().__init__()
        self.out = nn.Linear(plan_dim + memory_dim, plan_dim)

    def forward(self, x: torch.Tensor, k: torch.Tensor, tokens: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        h = masked_mean(tokens, mask)[:, None].expand(-1, x.shape[1], -1)
        return self.out(torch.cat([x, h], dim=-1))


@dataclass(frozen=True)
class ToyModelConfig:
    obs_dim: int
    action: ActionSpec
    horizon: int
    goal_dim: int = 0
    inverse_dynamics: InverseDynamicsConfig | None = None
    inverse_dynamics_weight: float = 1.0


class ToyModel(PlanningModel):
    """Every plan step is one linear map of the current observation: a model kind with no diffusion at all."""

    def __init__(self, config: ToyModelConfig) -> None:
        super().__init__()
        self.config = config
        self._init_common(config.obs_dim, config.action, config.inverse_dynamics, config.goal_dim)
        self.next_obs = nn.Linear(config.obs_dim, config.obs_dim)

    def loss_terms(self, batch: TorchBatch, generator: torch.Generator | None = None) -> dict[str, torch.Tensor]:
        guess = self.next_obs(self.normalize(batch.plan_obs[:, :1]))  # (B, 1, D), broadcast over the plan
        return {"mse": ((guess - self.normalize(batch.plan_obs)) ** 2).mean(), **self.inverse_dynamics_terms(batch)}

    def plan(self, context_obs, context_actions, mask, current_obs, goal=None, **sampling) -> SampledPlan:
        x = self.next_obs(self.normalize(current_obs))[:, None].expand(-1, self.config.horizon, -1)
        obs = self.unnormalize(x)
        return SampledPlan(obs=obs, actions=self.actions_for(obs))


def build_toy_model(cfg: ModelConfig, inputs: BuildInputs) -> PlanningModel:
    return ToyModel(
        ToyModelConfig(
            inputs.obs_dim,
            inputs.action,
            inputs.horizon,
            inputs.goal_dim,
            inputs.inverse_dynamics,
            cfg.inverse_dynamics_weight,
        )
    )


@pytest.fixture
def toy_kind():
    yield register_model_kind("toy", ToyModelConfig, ToyModel, build_toy_model)
    MODEL_KINDS.unregister("toy")


@pytest.fixture
def toy_memory():
    yield register_memory("toy", ToyMemoryConfig, ToyMemory)
    MEMORIES.unregister("toy")


@pytest.fixture
def toy_planner():
    yield register_planner("toy", ToyPlannerConfig, ToyPlanner)
    PLANNERS.unregister("toy")


def test_a_registered_memory_trains_and_loads_from_a_config_that_names_it(tmp_path, minari_session_root, toy_memory):
    cfg = tiny_config(tmp_path / "toy", steps=1, memory="toy").with_overrides(model={"memory_args": {"d_model": 8}})
    result = train(cfg, tiny_run(tmp_path / "toy"), progress=False)
    assert result.step == 1 and math.isfinite(result.loss)
    model = load_checkpoint(result.checkpoint)
    assert isinstance(model, POMDiffuser) and isinstance(model.memory, ToyMemory)
    assert model.config.memory == ToyMemoryConfig(d_model=8)


def test_a_registered_planner_builds_and_takes_a_step(toy_planner):
    cfg = parse_config(MINIMAL_TOML + '[model]\nmemory = "gru"\nplanner = "toy"\n')
    model = build_model(cfg.model, obs_dim=3, action=ActionSpec(True, 4), goal_dim=0, horizon=4)
    assert isinstance(model.planner, ToyPlanner)
    g = torch.Generator().manual_seed(0)
    batch = TorchBatch(
        torch.randn(2, 5, 3, generator=g),
        torch.randint(0, 4, (2, 5), generator=g),
        torch.randn(2, 4, 3, generator=g),
        torch.randint(0, 4, (2, 4), generator=g),
        torch.zeros(2, 0),
        torch.ones(2, 5, dtype=torch.bool),
    )
    before = model.planner.out.weight.detach().clone()
    optimizer = torch.optim.SGD(model.parameters(), lr=0.1)
    model.loss(batch).backward()
    optimizer.step()
    assert not torch.equal(before, model.planner.out.weight)


@pytest.mark.parametrize(
    ("key", "allowed"), [("memory", "('ssm', 'gru', 'transformer')"), ("planner", "('transformer', 'unet')")]
)
def test_an_unknown_memory_or_planner_names_the_table_the_key_and_the_allowed_values(key, allowed):
    with pytest.raises(InvalidTrainConfig) as e:
        parse_config(MINIMAL_TOML + f'[model]\n{key} = "nope"\n')
    for part in ("[model]", f"{key} = 'nope'", allowed):
        assert part in str(e.value)


def test_a_registered_memory_is_an_allowed_value(toy_memory):
    assert parse_config(MINIMAL_TOML + '[model]\nmemory = "toy"\n').model.memory == "toy"
    with pytest.raises(InvalidTrainConfig, match=r"'transformer', 'toy'\)"):
        parse_config(MINIMAL_TOML + '[model]\nmemory = "nope"\n')
    assert config_classes()["ToyMemoryConfig"] is ToyMemoryConfig


def test_an_unregistered_memory_is_gone_from_the_table():
    register_memory("toy", ToyMemoryConfig, ToyMemory)
    MEMORIES.unregister("toy")
    assert "toy" not in MEMORIES and "ToyMemoryConfig" not in config_classes()
    with pytest.raises(InvalidTrainConfig, match="memory = 'toy'"):
        parse_config(MINIMAL_TOML + '[model]\nmemory = "toy"\n')


def test_a_taken_name_or_config_class_name_is_refused(toy_memory):
    assert register_memory("toy", ToyMemoryConfig, ToyMemory) == toy_memory  # the same declaration again
    with pytest.raises(InvalidModelConfig, match="'ssm' is taken by SSMMemory"):
        register_memory("ssm", ToyMemoryConfig, ToyMemory)
    with pytest.raises(InvalidModelConfig, match="config class named ToyMemoryConfig"):
        register_memory("toy2", ToyMemoryConfig, ToyMemory)
    with pytest.raises(InvalidModelConfig, match="needs a dataclass"):
        register_memory("toy3", dict, ToyMemory)
    assert tuple(MEMORIES) == ("ssm", "gru", "transformer", "toy")


def test_a_config_of_no_registered_memory_is_refused_naming_the_registration_call():
    with pytest.raises(InvalidModelConfig, match=r"GRUMemoryConfig \('gru'\).*register_memory"):
        build_memory(3, ActionSpec(True, 4), ToyMemoryConfig())
    assert isinstance(build_memory(3, ActionSpec(True, 4), GRUMemoryConfig(d_model=8)), Memory)


def test_a_config_class_named_like_another_is_refused_when_loading():
    fake = type("DiffusionConfig", (), {"__annotations__": {}})
    register_memory("clash", dataclass(frozen=True)(fake), ToyMemory)
    try:
        with pytest.raises(InvalidModelConfig, match="two config classes are named DiffusionConfig"):
            config_classes()
    finally:
        MEMORIES.unregister("clash")


def test_every_model_class_of_the_package_is_in_the_checkpoint_table():
    def subclasses(cls: type) -> set[type]:
        return {s for c in cls.__subclasses__() for s in {c, *subclasses(c)}}

    ours = {c for c in subclasses(PlanningModel) if c.__module__.startswith("pomdiffuser.")}
    assert ours == set(model_classes().values()), "add a row for the new model to training.build.MODEL_KINDS"
    assert POMDiffuserConfig in config_classes().values()


def _listed_kinds() -> tuple[str, ...]:
    """The kinds the `[model] kind` error lists as allowed."""
    with pytest.raises(InvalidTrainConfig) as e:
        parse_config(MINIMAL_TOML + '[model]\nkind = "nope"\n')
    listed = str(e.value).partition("expected one of ")[2].rstrip(".")
    return ast.literal_eval(listed)


def test_the_kind_table_and_the_config_validation_agree(toy_kind):
    assert _listed_kinds() == tuple(MODEL_KINDS) == ("pomdiffuser", "null", "homogeneous", "autoregressive", "toy")
    for name, kind in MODEL_KINDS.items():
        cfg = parse_config(MINIMAL_TOML + f'[model]\nkind = "{name}"\n')
        model = build_model(cfg.model, obs_dim=3, action=ActionSpec(True, 4), goal_dim=0, horizon=4)
        assert type(model) is kind.model and isinstance(model.config, kind.config), name
    MODEL_KINDS.unregister("toy")
    assert _listed_kinds() == tuple(MODEL_KINDS) == ("pomdiffuser", "null", "homogeneous", "autoregressive")


def test_a_registered_model_kind_builds_trains_and_loads(tmp_path, minari_session_root, toy_kind):
    cfg = tiny_config(tmp_path / "toy-kind", steps=1, kind="toy")
    model = build_model(cfg.model, obs_dim=3, action=ActionSpec(True, 4), goal_dim=0, horizon=4)
    assert isinstance(model, ToyModel) and model.config.horizon == 4
    result = train(cfg, tiny_run(tmp_path / "toy-kind"), progress=False)
    assert result.step == 1 and math.isfinite(result.loss)
    loaded = load_checkpoint(result.checkpoint)
    assert isinstance(loaded, ToyModel) and loaded.config.horizon == cfg.data.horizon
    assert config_classes()["ToyModelConfig"] is ToyModelConfig


def test_a_registered_kind_takes_only_the_options_it_declares(toy_kind):
    with pytest.raises(InvalidTrainConfig, match=r"latent planning needs kind 'pomdiffuser' or 'null', not 'toy'"):
        parse_config(MINIMAL_TOML + '[model]\nkind = "toy"\n[model.autoencoder]\nsteps = 1\n')
    latent = register_model_kind("toy-latent", ToyModelConfig, ToyModel, build_toy_model, latent_planning=True)
    try:
        text = MINIMAL_TOML + '[model]\nkind = "toy-latent"\n[model.autoencoder]\nsteps = 1\n'
        assert parse_config(text).model.kind == "toy-latent"
        with pytest.raises(InvalidTrainConfig, match=r"'pomdiffuser' or 'null' or 'toy-latent', not 'homogeneous'"):
            parse_config(MINIMAL_TOML + '[model]\nkind = "homogeneous"\n[model.autoencoder]\nsteps = 1\n')
    finally:
        MODEL_KINDS.unregister(latent.name)


def test_a_taken_kind_name_or_model_class_name_is_refused(toy_kind):
    assert register_model_kind("toy", ToyModelConfig, ToyModel, build_toy_model) == toy_kind
    with pytest.raises(InvalidModelConfig, match="'null' is taken by NullDiffuser"):
        register_model_kind("null", ToyModelConfig, ToyModel, build_toy_model)
    clash = type("ToyModel", (ToyModel,), {})
    with pytest.raises(InvalidModelConfig, match="already has a model class named ToyModel"):
        register_model_kind("toy2", ToyModelConfig, clash, build_toy_model)
    with pytest.raises(InvalidModelConfig, match="needs a dataclass"):
        register_model_kind("toy3", dict, ToyModel, build_toy_model)
    with pytest.raises(InvalidModelConfig, match="needs a PlanningModel subclass"):
        register_model_kind("toy4", ToyModelConfig, nn.Linear, build_toy_model)
    assert tuple(MODEL_KINDS) == ("pomdiffuser", "null", "homogeneous", "autoregressive", "toy")
