"""The code blocks of README.md and docs/ run as tests, so the documented commands cannot rot.

A ```python block is executed; a ```bash block's lines that start with `pomdp-bench` are run.
A block right after the line `<!-- no-test -->` is skipped (install commands, multi-hour builds).
"""
from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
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
    if lang == "python":
        subprocess.run([sys.executable, "-c", body], check=True, cwd=tmp_path, timeout=300)
        return
    for line in body.splitlines():
        line = line.strip()
        if line.startswith("pomdp-bench"):
            args = shlex.split(line)
            subprocess.run([sys.executable, "-m", "pomdp_plan_bench.cli", *args[1:]], check=True,
                           cwd=tmp_path, timeout=300)
