"""A learned chooser for best-of-N planning: a linear critic over each sampled plan's features.

The consistency key of `plan_selection.py` orders the N samples by hand: reaches the goal, then
the fewest unconfirmed steps, then the fewest steps. A critic weighs the same evidence, and what
the samples say of each other, by what actually reached the goal on the *training* maps
(`python -m pomdiffuser.fit_plan_critic` plays every sample there and fits the weights). Its
features use only what the agent saw and planned: no walls, no map, no privileged state, as for
the key.

The fit is listwise: per episode, a softmax over its N samples' scores, maximizing the probability
it gives to the samples that reached the goal (episodes where none did carry no signal and are
left out). The critic is linear, so its weights read as what each feature is worth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from pomdiffuser.plan_selection import PlanCheck
from pomdp_plan_bench.errors import InvalidModelConfig

# What the critic sees of each of the N samples (columns of plan_features, in this order).
FEATURES: tuple[str, ...] = (
    "reaches_goal",  # the plan's goal columns match the goal, or it steps where the context saw the goal
    "goal_seen",  # ... and it is the latter: the goal's position is known from the burn-in
    "steps_to_goal",  # / H (1 when it never reaches the goal)
    "contradictions",  # / H: seen positions planned with another observation
    "unverified",  # / H: positions the burn-in never saw
    "confirmed",  # / H: seen positions planned with the observation seen there
    "same_end",  # share of the other goal-reaching samples that end at this plan's goal position
    "same_start",  # share of the other samples whose first PREFIX actions equal this plan's
    "revisits",  # / H: steps onto a position the plan already stood on
)
PREFIX = 4


@dataclass(frozen=True)
class PlanCritic:
    """score = bias + weights . features (FEATURES order); the sample with the highest score is played."""

    weights: tuple[float, ...]
    bias: float = 0.0

    def __post_init__(self) -> None:
        if len(self.weights) != len(FEATURES):
            raise InvalidModelConfig(
                f"[plan.selection] critic has {len(self.weights)} weights, but the critic's features are {len(FEATURES)} "
                f"({', '.join(FEATURES)}); refit it with python -m pomdiffuser.fit_plan_critic."
            )

    def scores(self, features: np.ndarray) -> np.ndarray:
        """(N, F) features -> (N,) scores."""
        return features @ np.asarray(self.weights, dtype=np.float64) + self.bias

    def choose(self, features: np.ndarray) -> int:
        """The index of the sample to play (the first of equal scores, so ties keep the sample order)."""
        return int(np.argmax(self.scores(features)))

    @classmethod
    def from_list(cls, values: list[float] | tuple[float, ...]) -> PlanCritic:
        """From `[bias, w_1, ..., w_F]`, the form stored in a checkpoint's [plan.selection] critic."""
        return cls(weights=tuple(float(v) for v in values[1:]), bias=float(values[0]) if values else 0.0)

    def to_list(self) -> list[float]:
        return [self.bias, *self.weights]


def plan_features(checks: list[PlanCheck], positions: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """(N, F) features of N samples from their checks, (N, H, P) positions and (N, H) actions."""
    n, horizon = actions.shape[0], actions.shape[1]
    ends = [tuple(np.rint(positions[c.index, c.steps_to_goal]).astype(int)) if c.reaches_goal else None for c in checks]
    starts = [tuple(actions[i, :PREFIX].tolist()) for i in range(n)]
    rows = []
    for c, end, start in zip(checks, ends, starts):
        checked = c.steps_to_goal if c.reaches_goal else horizon - 1
        walked = np.rint(positions[c.index, : checked + 1]).astype(int)
        others_end = sum(1 for e in ends if e is not None) - (end is not None)
        same_end = (sum(e == end for e in ends) - 1) / others_end if end is not None and others_end else 0.0
        same_start = (sum(s == start for s in starts) - 1) / (n - 1) if n > 1 else 0.0
        revisits = len(walked) - len({tuple(p) for p in walked})
        rows.append(
            [
                float(c.reaches_goal),
                float(c.goal_seen),
                c.steps_to_goal / horizon,
                c.contradictions / horizon,
                c.unverified / horizon,
                (checked - c.contradictions - c.unverified) / horizon,
                same_end,
                same_start,
                revisits / horizon,
            ]
        )
    return np.asarray(rows, dtype=np.float64)


def fit_critic(
    features: np.ndarray, reached: np.ndarray, l2: float = 1e-3, iterations: int = 300, seed: int = 0
) -> PlanCritic:
    """Fit a critic to (E, N, F) features of E episodes' N samples and (E, N) 0/1 goal reached.

    Maximizes, per episode with at least one sample that reached the goal, log of the softmax mass
    on those samples, with an L2 penalty `l2` on the weights (full-batch L-BFGS, deterministic).
    """
    if features.ndim != 3 or reached.shape != features.shape[:2] or features.shape[2] != len(FEATURES):
        raise ValueError(
            f"fit_critic: features must be (E, N, {len(FEATURES)}) and reached (E, N); "
            f"got {features.shape} and {reached.shape}"
        )
    keep = reached.any(axis=1) & ~reached.all(axis=1)  # an episode where all or none reached tells nothing
    if not keep.any():
        raise ValueError("fit_critic: no episode has both samples that reached the goal and samples that did not.")
    torch.manual_seed(seed)
    x = torch.as_tensor(features[keep], dtype=torch.float64)
    y = torch.as_tensor(reached[keep], dtype=torch.bool)
    w = torch.zeros(x.shape[2], dtype=torch.float64, requires_grad=True)
    opt = torch.optim.LBFGS([w], max_iter=iterations, line_search_fn="strong_wolfe")

    def loss() -> torch.Tensor:
        opt.zero_grad()
        logp = torch.log_softmax(x @ w, dim=1)
        value = -torch.logsumexp(logp.masked_fill(~y, -torch.inf), dim=1).mean() + l2 * (w**2).sum()
        value.backward()
        return value

    opt.step(loss)
    # the bias cancels in a softmax over one episode's samples; it is kept for the stored form
    return PlanCritic(weights=tuple(float(v) for v in w.detach()), bias=0.0)
