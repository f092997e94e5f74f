"""The architecture page's module map names every module of the suite and of the baselines."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGE = (ROOT / "docs" / "architecture.md").read_text()


def _modules(package: Path) -> list[Path]:
    return sorted(p for p in package.rglob("*.py") if p.name != "__init__.py" and "__pycache__" not in p.parts)


def test_the_module_map_names_every_module():
    missing = [
        str(p.relative_to(ROOT))
        for package in (ROOT / "pomdp_plan_bench", ROOT / "baselines" / "pomdiffuser")
        for p in _modules(package)
        if f"`{p.name}`" not in PAGE and f"{p.stem}.py" not in PAGE and f"/{p.stem}" not in PAGE
    ]
    assert not missing, f"docs/architecture.md's module map does not name: {missing}"
