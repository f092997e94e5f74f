"""Packs the files the suite ships beside its code into the wheel (pyproject.toml holds the rest).

`pomdp_plan_bench/resources.py` names them (SHIPPED: name in the wheel -> path in the repository);
`build_py` copies each into ``pomdp_plan_bench/_shipped/`` of the build, never into the source tree,
and MANIFEST.in puts the same files in the sdist, so a wheel built from the sdist has them too.
"""

import importlib.util
import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent


def _shipped() -> dict[str, str]:
    spec = importlib.util.spec_from_file_location("_resources", ROOT / "pomdp_plan_bench" / "resources.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.SHIPPED


class BuildWithShippedFiles(build_py):
    """build_py, then the shipped folders and files copied under pomdp_plan_bench/_shipped/."""

    def run(self) -> None:
        super().run()
        if self.editable_mode:  # an editable install reads the repository's own folders
            return
        target = Path(self.build_lib) / "pomdp_plan_bench" / "_shipped"
        for name, source in _shipped().items():
            src, dst = ROOT / source, target / name
            if src.is_dir():
                shutil.copytree(src, dst, dirs_exist_ok=True, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
            elif src.is_file():
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src, dst)
            else:
                raise FileNotFoundError(
                    f"shipped file {source} is missing from {ROOT}; build from a full clone or sdist."
                )


setup(cmdclass={"build_py": BuildWithShippedFiles})
