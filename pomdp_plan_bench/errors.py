"""The package's exception types. Messages name the bad value, what was expected and how to fix it."""
from __future__ import annotations

import gymnasium


class PomdpBenchError(Exception):
    """Base class of every error this package raises on purpose."""


class InvalidEnvArgument(PomdpBenchError, ValueError):
    """An env kwarg has a bad value or is unknown."""


class InvalidAction(PomdpBenchError, ValueError):
    """An action outside the env's action space (wrong shape, dtype, range or NaN)."""


class EpisodeFinished(PomdpBenchError, gymnasium.error.ResetNeeded):
    """`step` was called after the episode terminated or was truncated."""


class DataSourceError(PomdpBenchError, FileNotFoundError):
    """A data file (MNIST folder, dataset) is missing or malformed."""


def reject_unknown_kwargs(env_name: str, unknown: dict) -> None:
    """Raise InvalidEnvArgument naming every unknown kwarg."""
    if unknown:
        names = ", ".join(sorted(unknown))
        raise InvalidEnvArgument(
            f"{env_name} got unknown keyword argument(s): {names}. "
            f"See help({env_name}) for the accepted arguments."
        )
