"""`[plan.selection]`: best-of-N planning's settings (pomdiffuser/plan_selection.py, plan_critic.py).

    [plan.selection]
    samples = 32
    select = "consistent"
    odometry = [[-1, 0], [1, 0], [0, -1], [0, 1]]

Without the table the agent samples one plan and plays it (plain sampling).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NoReturn

from pomdiffuser.memory.odometry import odometry_rows
from pomdiffuser.plan_critic import FEATURES
from pomdp_plan_bench.errors import InvalidModelConfig, InvalidTrainConfig

SELECTS: tuple[str, ...] = ("first", "consistent", "learned")
MAX_SAMPLES = 10**9  # a count above this is a typo, not a plan


@dataclass(frozen=True)
class SelectionConfig:
    """Sample `samples` plans and play the one `select` picks.

    "consistent": the one the agent's own context contradicts least (needs `odometry`, one
    displacement per action); "learned": the one a critic fitted on the training maps scores
    highest (its [bias, weights...] in `critic`); "first": the first sample.
    """

    samples: int = 1
    select: str = "first"
    odometry: tuple[tuple[float, ...], ...] = ()
    tolerance: float = 0.5  # RMS difference, in normalized units, below which two observations match
    critic: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.samples, int) or isinstance(self.samples, bool) or not 1 <= self.samples <= MAX_SAMPLES:
            _bad("samples", self.samples, f"a positive integer up to {MAX_SAMPLES:,}")
        if self.select not in SELECTS:
            _bad("select", self.select, "'first', 'consistent' or 'learned'")
        try:
            object.__setattr__(self, "odometry", odometry_rows(self.odometry))
        except (TypeError, ValueError, InvalidModelConfig) as e:
            _bad("odometry", self.odometry, f"rows of numbers, one per discrete action ({e})")
        if self.select in ("consistent", "learned") and not self.odometry:
            _bad(
                "odometry",
                self.odometry,
                f"one displacement per discrete action when select = {self.select!r} "
                "(the maze's [[-1, 0], [1, 0], [0, -1], [0, 1]])",
            )
        object.__setattr__(self, "critic", _critic_values(self.critic, self.select))
        if not self.tolerance > 0:
            _bad("tolerance", self.tolerance, "a positive number")


def _critic_values(critic: Any, select: str) -> tuple[float, ...]:
    """critic as floats: [bias, one weight per plan_critic.FEATURES] when select = 'learned', else empty."""
    want = len(FEATURES) + 1
    fit = "fit one with python -m pomdiffuser.fit_plan_critic CHECKPOINT --write OUT.pt"
    if not isinstance(critic, (list, tuple)):
        _bad("critic", critic, f"a list of {want} numbers ({fit})")
    if select != "learned":
        if critic:
            _bad("critic", critic, f"no critic unless select = 'learned' ({fit})")
        return ()
    try:
        values = tuple(float(v) for v in critic)
    except (TypeError, ValueError):
        _bad("critic", critic, f"{want} numbers ({fit})")
    if len(values) != want or not all(math.isfinite(v) for v in values):
        _bad("critic", critic, f"{want} finite numbers, [bias, one weight per feature of {FEATURES}] ({fit})")
    return values


def _bad(key: str, value: Any, expected: str) -> NoReturn:
    raise InvalidTrainConfig(f"[plan.selection] {key} = {value!r} is invalid: expected {expected}.")


PLAIN = SelectionConfig()  # what an agent without [plan.selection] does: one sample, played
