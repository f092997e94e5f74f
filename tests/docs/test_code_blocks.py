"""The code blocks of README.md and docs/ run as tests, so the documented commands cannot rot.

A ```python block is executed; a ```bash block's lines that start with `pomdp-bench` are run (a
`*` in an argument expands as the shell would, against the files earlier lines wrote).
A block right after the line `<!-- no-test -->` is skipped (install commands, multi-hour builds).
"""

from __future__ import annotations

import glob
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
# docs/notes/ holds dated run notes (the history of results), outside the site and not run.
DOCS = [ROOT / "README.md", *sorted(p for p in (ROOT / "docs").rglob("*.md") if "notes" not in p.parts)]
BLOCK = re.compile(r"(<!-- no-test -->\s*\n)?```(python|bash)\n(.*?)```", re.S)


def _blocks() -> list:
    found = []
    for path in DOCS:
        for i, match in enumerate(BLOCK.finditer(path.read_text())):
            skip, lang, body = match.groups()
            if not skip:
                found.append(pytest.param(lang, body, id=f"{path.relative_to(ROOT)}#{i}"))
    return found


@pytest.mark.parametrize(("lang", "body"), _blocks())
def test_documented_code_runs(lang: str, body: str, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    # One torch thread: the snippets' toy models run many times slower with threads fighting over shared cores.
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    if lang == "python":
        subprocess.run([sys.executable, "-c", body], check=True, cwd=tmp_path, timeout=300)
        return
    for line in body.splitlines():
        line = line.strip()
        if line.startswith("pomdp-bench"):
            args = [match for arg in shlex.split(line) for match in (sorted(glob.glob(arg)) if "*" in arg else [arg])]
            subprocess.run(
                [sys.executable, "-m", "pomdp_plan_bench.cli", *args[1:]], check=True, cwd=tmp_path, timeout=300
            )


def test_readme_set_up_installs_what_its_test_command_needs() -> None:
    """The README's set-up: a clone line, a user install without the test tools, and apart the
    contributor install of the `test` extra, which holds pytest and the compat libraries."""
    import tomllib

    readme = (ROOT / "README.md").read_text()
    setup = readme.split("## Set-up", 1)[1].split("\n## ", 1)[0]
    commands = [body.strip() for _, lang, body in BLOCK.findall(setup) if lang == "bash"]
    assert commands[0].startswith("git clone https://github.com/")
    # the user install (no extras) and the main job on the embedded default
    assert commands[1] == "pip install torch==2.13.0 && pip install . && pomdp-bench quickstart"
    assert commands[2] == "pomdp-bench quickstart --tiny"
    assert commands[3] == 'pip install torch==2.13.0 && pip install -e ".[test]"'
    steps = [step.strip() for step in commands[4].split("&&")]
    assert steps[-1] == "python -m pytest -q" and {"ruff check .", "mypy"} <= set(steps), steps
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]["test"]
    names = {re.split(r"[<>=\[ ]", e, maxsplit=1)[0] for e in extras}
    assert {"pytest", "stable-baselines3", "sb3-contrib", "mkdocs-material"} <= names
    ci = (ROOT / ".ci" / "run").read_text()
    assert 'pip install --quiet -e ".[test]"' in ci
    ci_steps = [line.strip() for line in ci.splitlines()]
    at = [ci_steps.index(step) for step in steps]  # CI runs the README's test command, step by step, in order
    assert at == sorted(at), (steps, ci)
    assert ".ci/wheel-test" in ci  # the release test runs in CI, after the tests


def test_no_page_promises_an_install_from_the_package_index() -> None:
    """The package is not on PyPI: every install line installs from the clone (`.`, `-e .`) or a wheel."""
    index_install = re.compile(r"pip install [\"']?pomdp-plan-bench")
    pages = [p for p in DOCS if index_install.search(p.read_text())]
    assert pages == []
