"""Where the files the suite ships beside its code are: the clone's folders, or their copies in a wheel.

A clone (or an editable install) reads them where they live in the repository. `python -m build`
copies the same folders into the wheel under ``pomdp_plan_bench/_shipped/`` (``setup.py`` reads
`SHIPPED` from this file), so an installed wheel finds them without a clone. The checkpoints
(`baselines/checkpoints/`, tens of MB) are not in the wheel: they come from a clone.
"""

from __future__ import annotations

from pathlib import Path

# name inside the wheel's _shipped/ folder -> its path in the repository
SHIPPED: dict[str, str] = {
    "datasets": "datasets",  # the dataset cards
    "configs": "baselines/configs",  # the experiment configs of `pomdp-bench train`
    "results": "baselines/checkpoints/results",  # the shipped checkpoints' score files (the trained board)
    "leaderboard.csv": "docs/leaderboard.csv",  # the reference agents' results the docs page shows
}

PACKED = Path(__file__).resolve().parent / "_shipped"
REPOSITORY = Path(__file__).resolve().parents[1]


def shipped(name: str) -> Path:
    """The path of shipped file or folder `name` (a key of `SHIPPED`): the wheel's copy where it has
    one, else the repository's. The path may not exist (a wheel built without it, a partial clone)."""
    if name not in SHIPPED:
        raise KeyError(f"{name!r} is not a shipped resource; expected one of {sorted(SHIPPED)}.")
    packed = PACKED / name
    return packed if packed.exists() else REPOSITORY / SHIPPED[name]


def installed_from_wheel() -> bool:
    """Whether this package runs from an installed wheel (its shipped files packed beside it)."""
    return PACKED.is_dir()
