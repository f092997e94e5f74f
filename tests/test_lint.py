"""The lint settings of pyproject.toml agree with each other.

`ruff check .`, `ruff format --check .` and `mypy` themselves are steps of the test command
(README.md, `.ci/run`), before pytest: they come with the `test` extra, pinned.
"""

from __future__ import annotations

import re
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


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
