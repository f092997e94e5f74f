"""`ruff check`, `ruff format --check` and `mypy` pass on the repository, with the settings in pyproject.toml.

Both come with the `test` extra (pinned), so CI runs them as part of the test command. mypy keeps
its cache in .mypy_cache/: a run with a warm cache takes about a second, a cold one (a fresh
clone, as in CI) some 15 s of CPU.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True, timeout=600)


def test_ruff_check_passes() -> None:
    result = _run("ruff", "check", "--no-cache", ".")
    assert result.returncode == 0, f"ruff check found problems:\n{result.stdout}{result.stderr}"


def test_ruff_format_has_nothing_to_change() -> None:
    result = _run("ruff", "format", "--check", "--no-cache", ".")
    assert result.returncode == 0, (
        f"ruff format would change these files (run `ruff format .`):\n{result.stdout}{result.stderr}"
    )


def test_mypy_passes() -> None:
    result = _run("mypy")
    assert result.returncode == 0, f"mypy found problems:\n{result.stdout}{result.stderr}"
