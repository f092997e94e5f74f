"""The package's exception types. Messages name the bad value, what was expected and how to fix it.

Each class names a domain (an env's arguments, a dataset, scoring, training, a command's
arguments); raise the class of the domain the bad value belongs to, not the nearest existing one.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

import gymnasium


class PomdpBenchError(Exception):
    """Base class of every error this package raises on purpose."""


class InvalidEnvArgument(PomdpBenchError, ValueError):
    """An env kwarg has a bad value or is unknown, or an env id does not resolve to a registered env with a task."""


class InvalidAction(PomdpBenchError, ValueError):
    """An action outside the env's action space (wrong shape, dtype, range or NaN)."""


class EpisodeFinished(PomdpBenchError, gymnasium.error.ResetNeeded):
    """`step` was called after the episode terminated or was truncated."""


class EnvClosed(PomdpBenchError, RuntimeError):
    """`reset`, `step` or `render` on an env after its `close()`."""


class MissingDependency(PomdpBenchError, gymnasium.error.DependencyNotInstalled):
    """An optional package a feature needs is not installed (pygame for ``render_mode="human"``), or the
    feature cannot run here (no display for its window); the message names the fix."""


class InvalidArgument(PomdpBenchError, ValueError):
    """A command or function argument out of range: a negative seed, fps 0, an output path that is a folder,
    no frames to write, a non-maze id for `play`."""


class InvalidDataArgument(PomdpBenchError, ValueError):
    """A data argument has a bad value: the window sampler's settings, `collect`'s workers or executor,
    `offline_arrays`' episode count."""


class InvalidScoreConfig(PomdpBenchError, ValueError):
    """A scoring setting has a bad value: a `ScoreConfig` field or `pomdp-bench score` option (episodes,
    workers, executor, address, time and memory limits, the secret seed), or more episodes than the
    public test split holds without `allow_repeat`."""


class RunFolderError(PomdpBenchError, ValueError):
    """A training out dir that holds another model's run, a model.pt without its train_state.pt, or a bad state file."""


class DataSourceError(PomdpBenchError, FileNotFoundError):
    """A data file (MNIST folder, dataset) is missing or malformed."""


class DatasetCardError(PomdpBenchError, ValueError):
    """A dataset card (datasets/*.toml) is missing, malformed, or names an unknown env."""


class DatasetExistsError(PomdpBenchError, FileExistsError):
    """Collecting into a dataset id that already exists, without overwrite."""


class DatasetVerificationError(PomdpBenchError, ValueError):
    """A built dataset fails `verify`: checksum, spaces, episode boundaries or split overlap."""


class DatasetBusyError(PomdpBenchError, RuntimeError):
    """Another process holds the build lock of this dataset id."""


class DatasetWriteError(PomdpBenchError, OSError):
    """Writing a dataset failed (disk full, no permission, read-only folder)."""


class AgentError(PomdpBenchError, ValueError):
    """An agent string that does not resolve, a factory or checkpoint that fails, or a bad plan."""


class TamperedResult(PomdpBenchError, ValueError):
    """A result file whose digest, signature or per-episode values do not match its numbers."""


class LeaderboardError(PomdpBenchError, ValueError):
    """Result files that cannot be put on one leaderboard (none given, or two for one method and env)."""


class SplitLeak(PomdpBenchError, ValueError):
    """A training dataset card uses the split that scoring evaluates on."""


class EnvVersionMismatch(PomdpBenchError, ValueError):
    """A dataset or a result made with another version of an env than the one being scored or compared."""


class TerminalRequired(PomdpBenchError, RuntimeError):
    """Interactive play needs a terminal on stdin (or a scripted key sequence)."""


class InvalidBatch(PomdpBenchError, ValueError):
    """A training/planning batch has a bad shape, dtype or mask (e.g. a mask that is not left-padded)."""


class InvalidModelConfig(PomdpBenchError, ValueError):
    """A baseline model config has a bad value (e.g. a horizon the UNet cannot downsample)."""


class InvalidTrainConfig(PomdpBenchError, ValueError):
    """A training / probing config file (baselines/configs/*.toml) is missing, malformed or has a bad key."""


class DistributedTrainingError(PomdpBenchError, RuntimeError):
    """A data-parallel training run failed: a rank died or timed out, or a resume changed the world size."""


class ExecutorError(PomdpBenchError, RuntimeError):
    """A distributed executor (Ray) is not installed, cannot be reached, or lost a task of the run."""


def reject_unknown_kwargs(env_name: str, unknown: dict) -> None:
    """Raise InvalidEnvArgument naming every unknown kwarg."""
    if unknown:
        names = ", ".join(sorted(unknown))
        raise InvalidEnvArgument(
            f"{env_name} got unknown keyword argument(s): {names}. See help({env_name}) for the accepted arguments."
        )


def run_script(main: Callable[[], object]) -> None:
    """Run a `python -m` script's main: a package error is one line on stderr, exit 2, as `pomdp-bench` prints it."""
    try:
        main()
    except PomdpBenchError as error:
        line = " ".join(str(error).split()) or type(error).__name__
        print(f"error: {line}", file=sys.stderr)
        raise SystemExit(2) from None
