"""Settings for every test: pygame windows (render_mode="human") open on SDL's dummy driver, i.e. nowhere.

`gymnasium.utils.env_checker.check_env` makes an env in each of its declared render modes, "human"
included, so without this the env checks would open windows (or fail where there is no display).
Set SDL_VIDEODRIVER yourself (e.g. x11) to watch them.

The tests folder is also put on sys.path, so that helpers shared by test files of several folders
(`process_tree.py`) import by name under pytest's importlib import mode.
"""

import inspect
import os
import re
import sys
from pathlib import Path

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
_TESTS = str(Path(__file__).resolve().parent)
if _TESTS not in sys.path:
    sys.path.insert(0, _TESTS)


# The tiers (CONTRIBUTING.md, "Tests"): every test is exactly one of `unit`, `integration`, `docs`
# (besides `slow`, which stays off by default). The marks are given here, by folder, module and what
# the test's own source does, so that a new test lands in a tier without a decorator; a
# `@pytest.mark.integration` on a test still counts.
# integration: starts processes, trains, builds datasets or runs Ray, or takes more than a few seconds
# (marked on the test); docs: builds or runs the docs.
INTEGRATION_MODULES = {
    "test_distributed.py",
    "test_distributed_fallbacks.py",
    "test_quickstart.py",
    "test_collect_ray.py",
    "test_ray_score.py",
    "test_ray_reaper.py",
    "test_hostile_agents.py",
    "test_isolation_attacks.py",
    "test_protocol_runs.py",
    "test_shipped_checkpoints.py",  # plays the first episodes of every shipped checkpoint
    "test_suite_datasets.py",  # rebuilds the mini datasets byte for byte
}
INTEGRATION_FIXTURES = {"minari_session_root"}
INTEGRATION_SOURCE = re.compile(
    r"subprocess|Popen|CliRunner|\bray\b|torchrun|\btrain\(|quickstart|_run_cli|invoke\(|sys\.executable"
    r"|multiprocessing|ProcessPool|SIGKILL|workers=[2-9]|\"--workers\""  # worker processes of collect / score
)


def _tier(item: pytest.Item) -> str:
    path = Path(str(item.fspath))
    if "docs" in path.relative_to(Path(_TESTS)).parts[:1]:
        return "docs"
    if item.get_closest_marker("integration") or path.name in INTEGRATION_MODULES:
        return "integration"
    if INTEGRATION_FIXTURES & set(getattr(item, "fixturenames", ())):
        return "integration"
    function = getattr(item, "function", None)
    try:
        source = inspect.getsource(function) if function is not None else ""
    except (OSError, TypeError):
        source = ""
    return "integration" if INTEGRATION_SOURCE.search(source) else "unit"


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        tier = _tier(item)
        if tier == "unit" and item.get_closest_marker("slow"):
            continue  # a slow test is in no fast tier: `-m unit` stays fast
        item.add_marker(getattr(pytest.mark, tier))
