"""The docs site builds with `mkdocs build --strict` (broken links, missing pages, bad API refs fail)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_mkdocs_build_strict(tmp_path: Path) -> None:
    pytest.importorskip("mkdocs")
    pytest.importorskip("material")
    pytest.importorskip("mkdocstrings_handlers.python")
    site = tmp_path / "site"
    run = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(site)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert run.returncode == 0, run.stdout + run.stderr
    for page in (
        "index.html",
        "envs/smnist/index.html",
        "envs/maze/index.html",
        "envs/bcm/index.html",
        "datasets/index.html",
        "versions/index.html",
    ):
        assert (site / page).is_file(), f"{page} missing from the built site"
    # The env reference comes from the class docstring (mkdocstrings), not a copy in the page.
    for page, config in (
        ("smnist", "SMNIST-6.2k-v0"),
        ("maze", "MemoryMaze2D-9x9-LongHorizon-v2"),
        ("bcm", "BlindColorMatching-MDP-v0"),
    ):
        html = (site / f"envs/{page}/index.html").read_text()
        assert "Registered Configurations" in html and "Version History" in html and config in html, page
    # The hooks replaced every generated-table marker.
    for html in site.rglob("*.html"):
        assert "generated:" not in html.read_text(), f"{html}: a generated-table marker was left unexpanded"
