"""The docs' pictures come from the real envs: the figure script runs (quick) and writes valid images."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "docs" / "scripts" / "make_figures.py"
IMG = ROOT / "docs" / "img"


def _load_script():
    spec = importlib.util.spec_from_file_location("make_figures", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_quick_figures_render(tmp_path: Path) -> None:
    from PIL import Image

    written = _load_script().main(["--quick", "--out", str(tmp_path)])
    names = {p.name for p in written}
    assert {
        "smnist-strips.png",
        "smnist-oracle.gif",
        "maze-9x9.png",
        "maze-oracle.gif",
        "bcm-frames.png",
        "bcm-oracle.gif",
    } <= names
    for path in written:
        with Image.open(path) as im:
            assert im.format == ("GIF" if path.suffix == ".gif" else "PNG")
            frames = getattr(im, "n_frames", 1)
            if path.suffix == ".gif":
                assert frames >= 2, f"{path.name}: a GIF of one frame"
            pixels = np.asarray(im.convert("RGB"))
        # A blank or single-color image means the env's render broke.
        assert len(np.unique(pixels.reshape(-1, 3), axis=0)) > 8, f"{path.name} is (nearly) one color"


def test_unknown_family_is_refused(tmp_path: Path) -> None:
    with pytest.raises(SystemExit):
        _load_script().main(["--quick", "--out", str(tmp_path), "--only", "atari"])


def test_committed_pictures_are_small_and_used() -> None:
    pictures = sorted(p for p in IMG.iterdir() if p.suffix in (".png", ".gif"))
    assert pictures, "docs/img holds no pictures; run python docs/scripts/make_figures.py"
    total = sum(p.stat().st_size for p in pictures)
    assert total < 2 * 2**20, f"docs/img holds {total / 2**20:.1f} MiB; keep the pictures under 2 MiB"
    referenced = set()
    for page in (ROOT / "docs").rglob("*.md"):
        referenced |= set(re.findall(r"img/([\w.-]+\.(?:png|gif))", page.read_text()))
    names = {p.name for p in pictures}
    assert referenced <= names, f"pages show pictures that are not in docs/img: {sorted(referenced - names)}"
    assert names <= referenced, f"pictures no page shows: {sorted(names - referenced)}"
