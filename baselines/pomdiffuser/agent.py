"""A trained checkpoint as a scoring agent:

    pomdp-bench score MemoryMaze2D-9x9-v2 --agent pomdiffuser.agent:load --checkpoint runs/NAME/model.pt

The agent flattens the burn-in context and the current observation into the training layout (the
`ObsLayout` stored in the checkpoint), keeps the last L context steps (left-padding shorter ones),
samples a plan with the checkpoint's [plan] settings (the best of N with [plan.selection]), and returns its H actions (inverse
dynamics) with the predicted observations (the maze scores their "view" as Maze MSE).
Planning is seeded per episode through `reset(seed)`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from pomdiffuser import plan_selection as sel
from pomdiffuser.checkpoint_classes import load_checkpoint
from pomdiffuser.model_base import PlanningModel, SampledPlan
from pomdiffuser.plan_critic import PlanCritic, plan_features
from pomdiffuser.selection_config import PLAIN, SelectionConfig
from pomdiffuser.training.config import PlanConfig, config_from_mapping
from pomdiffuser.training.distributed import resolve_device
from pomdiffuser.training.obs_layout import ObsLayout
from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.errors import AgentError
from pomdp_plan_bench.fileio import atomic_path
from pomdp_plan_bench.scoring.protocol import Plan, TaskSpec


class PomdiffuserAgent:
    """Plans with a trained PlanningModel; see the module docstring."""

    def __init__(
        self,
        model: PlanningModel,
        layout: ObsLayout,
        context_length: int,
        plan: PlanConfig,
        horizon: int | None = None,
        device: torch.device | str = "cpu",
        seed: int = 0,
    ) -> None:
        self.model = model.eval()  # it normalizes observations and the goal itself
        self.layout, self.L, self.sampling, self.horizon = layout, context_length, plan, horizon
        self.selection: SelectionConfig = plan.selection if plan.selection is not None else PLAIN
        self.device = torch.device(device)
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        self.action_bounds: tuple[np.ndarray, np.ndarray] | None = None
        spec = model.config.action
        choice = self.selection
        if choice.select != "first" and (not spec.discrete or len(choice.odometry) != spec.n):
            raise AgentError(
                f"[plan.selection] select = {choice.select!r} needs one odometry row per discrete action ({spec.n} "
                f"{'discrete' if spec.discrete else 'Box'} actions), got {len(choice.odometry)} rows."
            )

    def reset(self, seed: int) -> None:
        self.generator.manual_seed(int(seed))

    def inputs(self, context: Context, observation: Any, goal: Any | None) -> dict[str, torch.Tensor]:
        """The model's batch-of-one inputs: context (1, L, D), actions, mask (1, L), current (1, D), goal."""
        obs = self.layout.flatten(context.observations)[-self.L :]  # (n, D)
        acts = np.asarray(context.actions)[-self.L :]
        n = len(acts)
        pad = self.L - n
        ctx = np.zeros((self.L, self.layout.obs_dim), np.float32)
        ctx[pad:] = obs
        spec = self.model.config.action
        act = np.zeros((self.L,) if spec.discrete else (self.L, spec.n), np.int64 if spec.discrete else np.float32)
        act[pad:] = acts.reshape(n, *act.shape[1:])
        mask = np.zeros(self.L, bool)
        mask[pad:] = True
        single = (
            {k: np.asarray(v)[None] for k, v in observation.items()}
            if isinstance(observation, dict)
            else np.asarray(observation)[None]
        )
        current = self.layout.flatten(single)  # (1, D)
        out = {
            "context_obs": torch.from_numpy(ctx)[None],
            "context_actions": torch.from_numpy(act)[None],
            "mask": torch.from_numpy(mask)[None],
            "current_obs": torch.from_numpy(current),
        }
        if self.layout.goal_dim > 0:
            if goal is None:
                raise AgentError(f"the model was trained with {self.layout.goal} goals, but the task gives no goal.")
            out["goal"] = torch.from_numpy(self.layout.goal_vector(goal))[None]  # raw: the model normalizes it
        else:
            out["goal"] = None
        return {k: (v.to(self.device) if v is not None else None) for k, v in out.items()}

    @torch.no_grad()
    def sample_plans(self, x: dict[str, torch.Tensor | None]) -> SampledPlan:
        """`[plan.selection] samples` plans (N, H, ...) for the batch-of-one inputs `x`, in one batch, with the [plan] settings."""
        s, n = self.sampling, self.selection.samples
        batch = {k: (v.expand(n, *v.shape[1:]) if v is not None else None) for k, v in x.items()}
        sampled = self.model.plan(
            batch["context_obs"],
            batch["context_actions"],
            batch["mask"],
            batch["current_obs"],
            batch["goal"],
            method=s.method,
            steps=s.steps,
            eta=s.eta,
            temperature=s.temperature,
            generator=self.generator,
        )
        if sampled.actions is None:
            raise AgentError("this checkpoint has no inverse dynamics (no [model.inverse_dynamics]), so it cannot act.")
        return sampled

    @torch.no_grad()
    def plan(self, context: Context, observation: Any, goal: Any | None) -> Plan:
        x = self.inputs(context, observation, goal)
        choice = self.selection
        sampled = self.sample_plans(x)
        pick = self._select(x, sampled) if choice.select != "first" and choice.samples > 1 else 0
        actions = sampled.actions[pick].cpu().numpy()
        obs = sampled.obs[pick].cpu().numpy()  # (H, D) raw units
        if self.horizon is not None:
            actions, obs = actions[: self.horizon], obs[: self.horizon]
        if actions.dtype.kind == "i":
            actions = actions.astype(np.int64)
        elif self.action_bounds is not None:  # regressed Box actions may overshoot the space by a little
            actions = np.clip(actions, *self.action_bounds).astype(np.float32)
        return Plan(actions=actions, observations=self._predicted(obs))

    def check_samples(self, x: dict[str, torch.Tensor], sampled: SampledPlan) -> tuple[list[sel.PlanCheck], np.ndarray]:
        """Each sample checked against the context (pomdiffuser/plan_selection.py), and its (N, H, P) positions."""
        displacement = np.asarray(self.selection.odometry, dtype=np.float64)
        mask = x["mask"][0].cpu().numpy()
        norm = self.model.normalize
        context = norm(x["context_obs"][0][x["mask"][0]]).cpu().numpy()
        current = norm(x["current_obs"]).cpu().numpy()
        positions = sel.positions_before_present(x["context_actions"][0].cpu().numpy()[mask], displacement)
        # the goal key changes with every goal the burn-in reached: compare the other columns only
        keep = np.setdiff1d(np.arange(self.layout.obs_dim), np.asarray(self.layout.static_columns, dtype=np.int64))
        seen = sel.seen_at(
            np.concatenate([context, current])[:, keep], np.concatenate([positions, np.zeros((1, positions.shape[1]))])
        )
        reached = np.asarray(self.layout.reached_goal_columns, dtype=np.int64)
        goal = None
        if x["goal"] is not None and len(reached):
            cols = torch.as_tensor(reached, device=self.device)
            goal = ((x["goal"][0] - self.model.obs_mean[cols]) / self.model.obs_std[cols]).cpu().numpy()
        goal_columns = np.searchsorted(keep, reached)  # their places among the compared columns
        assert sampled.actions is not None  # sample_plans refuses a model that cannot act
        plan_positions = sel.plan_positions(sampled.actions.cpu().numpy(), displacement)
        checks = sel.check_plans(
            norm(sampled.obs).cpu().numpy()[..., keep],
            plan_positions,
            seen,
            goal,
            goal_columns,
            self.selection.tolerance,
        )
        return checks, plan_positions

    def plan_features(self, x: dict[str, torch.Tensor], sampled: SampledPlan) -> np.ndarray:
        """(N, F) the critic's features of each sample (pomdiffuser/plan_critic.py)."""
        checks, positions = self.check_samples(x, sampled)
        assert sampled.actions is not None
        return plan_features(checks, positions, sampled.actions.cpu().numpy())

    def _select(self, x: dict[str, torch.Tensor], sampled: SampledPlan) -> int:
        """The sample to play: the one the context contradicts least, or the critic's best."""
        if self.selection.select == "learned":
            return PlanCritic.from_list(self.selection.critic).choose(self.plan_features(x, sampled))
        return sel.best_plan(self.check_samples(x, sampled)[0])

    def _predicted(self, obs: np.ndarray) -> Any:
        """Predicted observations in the observation space's structure and range (uint8 keys clipped to 0..255)."""
        structured = self.layout.unflatten(obs.astype(np.float64))
        if isinstance(structured, dict):
            return {k: np.clip(v, 0, 255) for k, v in structured.items()}
        return structured


def load_agent_checkpoint(path: str | Path, device: str = "cpu") -> tuple[PlanningModel, dict]:
    """The model of a `model.pt` written by `pomdiffuser.training.train`, and the whole blob."""
    path = Path(path)
    if not path.is_file():
        raise AgentError(
            f"checkpoint {path} does not exist; pass the model.pt that `pomdp-bench train` wrote (runs/NAME/model.pt)."
        )
    dev = resolve_device(device)
    blob = torch.load(path, map_location=dev, weights_only=True)
    for key in ("class", "config", "state_dict", "experiment", "layout"):
        if key not in blob:
            raise AgentError(
                f"{path} has no {key!r} entry: it is not a checkpoint written by `pomdp-bench train` "
                "(expected runs/NAME/model.pt)."
            )
    model = load_checkpoint(path, dev)
    return model, blob


def load(task: TaskSpec | None, checkpoint: Path | None, seed: int, device: str = "cpu") -> PomdiffuserAgent:
    """The agent factory of `--agent pomdiffuser.agent:load --checkpoint PATH`.

    On the CPU the agent plans on one torch thread: a CPU kernel's result can change in the last
    bits with the thread count, so a score reproduces on any machine, and `score --workers N` runs
    N agents without their threads contending (on 2 loaded cores 2 threads per agent ran a
    planning call up to 15x slower than 1).
    """
    if checkpoint is None:
        raise AgentError(
            "pomdiffuser.agent:load needs --checkpoint PATH (a runs/NAME/model.pt written by `pomdp-bench train`)."
        )
    if resolve_device(device).type == "cpu":
        torch.set_num_threads(1)
    model, blob = load_agent_checkpoint(checkpoint, device)
    cfg = config_from_mapping(blob["experiment"], str(checkpoint))
    layout = ObsLayout.from_dict(blob["layout"])
    horizon = task.horizon if task is not None else None
    agent = PomdiffuserAgent(
        model, layout, cfg.data.context_length, cfg.plan, horizon=horizon, device=model.device, seed=seed
    )
    space = task.action_space if task is not None else None
    if space is not None and hasattr(space, "low") and hasattr(space, "high"):
        agent.action_bounds = (np.asarray(space.low, np.float32), np.asarray(space.high, np.float32))
    return agent


def with_plan(checkpoint: str | Path, out: str | Path, **plan: object) -> Path:
    """Copy a model.pt with other [plan] settings (e.g. method="ddpm", steps=50, selection={"samples": 32, ...}),
    to score them."""
    blob = torch.load(Path(checkpoint), map_location="cpu", weights_only=True)
    experiment = dict(blob["experiment"])
    experiment["plan"] = {**experiment.get("plan", {}), **plan}
    config_from_mapping(experiment, str(checkpoint))  # validates the new settings
    blob["experiment"] = experiment
    out = Path(out)
    with atomic_path(out) as tmp:
        torch.save(blob, tmp)
    return out
