"""`ruff check`, `ruff format --check` and `mypy` pass on the repository, with the settings in pyproject.toml.

Both come with the `test` extra (pinned), so CI runs them as part of the test command. mypy keeps
its cache in .mypy_cache/: a run with a warm cache takes about a second, a cold one (a fresh
clone, as in CI) some 15 s of CPU.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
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


def test_the_oldest_python_is_one_number_in_pyproject() -> None:
    # requires-python is what pip enforces; the linters must check the code against that same floor.
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())
    floor = re.fullmatch(r">=\s*3\.(\d+)", config["project"]["requires-python"])
    assert floor, f"requires-python = {config['project']['requires-python']!r} is not '>=3.N'"
    minor = int(floor[1])
    assert config["tool"]["ruff"]["target-version"] == f"py3{minor}"
    assert config["tool"]["mypy"]["python_version"] == f"3.{minor}"
    versions = [
        c for c in config["project"]["classifiers"] if re.fullmatch(r"Programming Language :: Python :: 3\.\d+", c)
    ]
    assert versions and min(int(c.rpartition(".")[2]) for c in versions) == minor, versions
    assert sys.version_info >= (3, minor)
