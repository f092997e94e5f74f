"""pomdp-plan-bench: environments, datasets, scoring and baselines for planning in POMDPs that
need long memory and long planning horizons.

Importing the package registers every env with gymnasium (the ale_py convention), so
``gymnasium.make("pomdp_plan_bench:MemoryMaze2D-9x9-v2")`` works without a prior import and
``gymnasium.register_envs(pomdp_plan_bench)`` keeps linters quiet about an unused import.
"""

from importlib.metadata import PackageNotFoundError, version

from pomdp_plan_bench.contract import MODES, Context
from pomdp_plan_bench.registration import ENTRIES, register_envs

try:
    __version__ = version("pomdp-plan-bench")
except PackageNotFoundError:  # running from a source tree that was not installed
    __version__ = "0.0.0+unknown"

register_envs()


def __getattr__(name: str):
    """The public wrappers, imported on first use (importing the package loads no env module)."""
    if name == "FlattenMazeObservation":
        from pomdp_plan_bench.envs.maze.env import FlattenMazeObservation

        return FlattenMazeObservation
    if name == "ContextStream":
        from pomdp_plan_bench.envs.context_stream import ContextStream

        return ContextStream
    raise AttributeError(f"module 'pomdp_plan_bench' has no attribute {name!r}")


__all__ = ["Context", "ContextStream", "ENTRIES", "FlattenMazeObservation", "MODES", "__version__", "register_envs"]
