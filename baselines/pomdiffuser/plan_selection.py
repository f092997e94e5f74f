"""Best-of-N planning: sample N plans and keep the one the agent's own context contradicts least.

A diffusion planner's samples differ; some walk through what the burn-in showed and some invent a
corridor. With odometry (one displacement per discrete action) every plan step and every context
step has a dead-reckoned position relative to the present, so a plan can be checked against the
agent's own observations. A planned step is *confirmed* when the context saw its position and the
planned observation matches the one seen there (RMS difference in normalized units at most
`tolerance`); otherwise it is a *contradiction* (seen, but different) or *unverified* (never seen).
The kept plan is the first by

1. whether it reaches the goal (a step whose goal columns match the goal, or a position where the
   context saw the goal view),
2. then its *risk*: the steps before the goal that are not confirmed (contradictions + unverified),
3. then the fewest steps to the goal,
4. then the sample order (so N = 1 is plain sampling).

Nothing here knows the maze: no walls, no view geometry, no privileged state. It only uses what
the agent itself saw and did, so it is a planning-time search, and its rows say so in the docs.
The key was chosen on the validation maps (`python -m pomdiffuser.fit_plan_selection`), never on
test. A critic fitted on what reached the goal can replace the key: `plan_critic.py` (`[plan]
select = "learned"`, fitted by `python -m pomdiffuser.fit_plan_critic`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PlanCheck:
    """How one sampled plan fares against the context (the sort key is `key`)."""

    contradictions: int  # steps at a seen position whose planned observation differs from the one seen
    unverified: int  # steps at positions the context never saw
    reaches_goal: bool
    steps_to_goal: int  # H when it never reaches it
    index: int
    goal_seen: bool = False  # it reaches the goal where the context saw the goal view

    @property
    def risk(self) -> int:
        return self.contradictions + self.unverified

    @property
    def key(self) -> tuple[int, int, int, int]:
        return (0 if self.reaches_goal else 1, self.risk, self.steps_to_goal, self.index)


def positions_before_present(actions: np.ndarray, displacement: np.ndarray) -> np.ndarray:
    """(n,) the action after each context observation -> (n, P) each one's position, the present at 0."""
    moves = displacement[np.asarray(actions, dtype=np.int64)]
    return -np.cumsum(moves[::-1], axis=0)[::-1]


def plan_positions(actions: np.ndarray, displacement: np.ndarray) -> np.ndarray:
    """(N, H) plan actions (action k leads from step k to k+1) -> (N, H, P) positions, step 0 at 0."""
    moves = displacement[np.asarray(actions, dtype=np.int64)[:, :-1]]
    start = np.zeros((moves.shape[0], 1, moves.shape[2]))
    return np.concatenate([start, np.cumsum(moves, axis=1)], axis=1)


def seen_at(context_obs: np.ndarray, positions: np.ndarray) -> dict[tuple[int, ...], np.ndarray]:
    """The (normalized) observation the context saw at each position; the latest sighting wins."""
    return {tuple(int(v) for v in np.rint(p)): o for p, o in zip(positions, context_obs)}


def check_plans(
    plan_obs: np.ndarray,
    positions: np.ndarray,
    seen: dict[tuple[int, ...], np.ndarray],
    goal: np.ndarray | None,
    goal_columns: np.ndarray,
    tolerance: float,
) -> list[PlanCheck]:
    """Check each of N plans (N, H, D) normalized, at its (N, H, P) positions; see the module docstring."""
    checks = []
    horizon = plan_obs.shape[1]
    for i, (obs, pos) in enumerate(zip(plan_obs, positions)):
        contradictions, unverified, reached_at, goal_seen = 0, 0, horizon, False
        for k in range(1, horizon):
            here = tuple(int(v) for v in np.rint(pos[k]))
            saw = seen.get(here)
            if goal is not None and _close(obs[k, goal_columns], goal, tolerance):
                reached_at = k
            if saw is None:
                unverified += 1
            else:
                if not _close(obs[k], saw, tolerance):
                    contradictions += 1
                if goal is not None and _close(saw[goal_columns], goal, tolerance):
                    reached_at, goal_seen = k, True  # the context saw the goal here: the episode ends on this step
            if reached_at < horizon:
                break
        checks.append(PlanCheck(contradictions, unverified, reached_at < horizon, reached_at, i, goal_seen))
    return checks


def best_plan(checks: list[PlanCheck]) -> int:
    """The index of the plan to play."""
    return min(checks, key=lambda c: c.key).index


def _close(a: np.ndarray, b: np.ndarray, tolerance: float) -> bool:
    return float(np.sqrt(np.mean((a - b) ** 2))) <= tolerance
