"""Nothing of the library or its tests points into `benchmarks/` or `experiments/` (benchmarks/README.md).

The scripts there may change or go at any time, so no module of `pomdp_plan_bench/` or
`baselines/pomdiffuser/` and no test under `tests/` imports from them, puts them on sys.path or
runs them, and no string of the library names them: not an exception, a CLI help, a printed hint
nor a docstring (module docstrings are the API pages, the CLI's docstrings its help). A comment may
cite a benchmark as the source of a measured figure. What the shipped checkpoint cards run and the
agents the shipped score files name are the package's too.
"""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("benchmarks", "experiments")
# a path into either folder ("benchmarks/x.py", "../experiments/"), or a module in it ("benchmarks.x")
POINTER = re.compile(r"(?<![\w-])(?:benchmarks|experiments)(?:/|\.[A-Za-z_])")


def pointers(source: str) -> list[str]:
    """What in `source` imports from, or names a path or module in, benchmarks/ or experiments/."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [a.name for a in node.names if a.name.split(".")[0] in FOLDERS]
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] in FOLDERS:
            found.append(f"from {node.module}")
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            # every string, f-strings' parts and docstrings included: comments are not in the tree
            if node.value in FOLDERS or POINTER.search(node.value):
                found.append(repr(node.value[:80]))
    return found


def checked_files() -> list[Path]:
    roots = (ROOT / "pomdp_plan_bench", ROOT / "baselines" / "pomdiffuser", ROOT / "tests")
    here = Path(__file__).resolve()
    return sorted(p for r in roots for p in r.rglob("*.py") if p.resolve() != here and "__pycache__" not in p.parts)


def test_no_module_or_test_points_into_benchmarks_or_experiments() -> None:
    bad = {str(p.relative_to(ROOT)): hits for p in checked_files() if (hits := pointers(p.read_text()))}
    assert not bad, f"these point into benchmarks/ or experiments/ (move what they need into the package): {bad}"


def test_the_scan_sees_each_kind_of_pointer() -> None:
    for source in (
        'raise ValueError("refit it with benchmarks/plan_critic.py")',
        'raise ValueError(f"{n} weights; see experiments/results_table.py")',
        'option = typer.Option(1, help="as python ../../../experiments/results_table.py prints")',
        'fit = "fit one with benchmarks/plan_critic.py"',
        'print("run python experiments/ship_checkpoint.py")',
        "import benchmarks.results_table",
        "from experiments.oracle_belief import oracle_context",
        "from benchmarks import env_speed",
        'sys.path.insert(0, str(ROOT / "benchmarks"))',
        'score(agent="benchmarks.smnist_one_digit:second_digit")',
        'def f():\n    """Fitted by `benchmarks/plan_critic.py`."""',
    ):
        assert pointers(source), source
    for source in (
        "x = 1  # np.take is faster here (benchmarks/sampler_speed.py)",
        'doc = "a card for previews and benchmarks."',
        'note = "CPU-scale experiments. Then more."',
        'run = "python -m pomdiffuser.fit_plan_critic CHECKPOINT"',
    ):
        assert not pointers(source), source


def test_the_shipped_cards_and_score_files_name_the_package() -> None:
    checkpoints = ROOT / "baselines" / "checkpoints"
    bad = []
    for card in sorted(checkpoints.glob("*.json")):
        data = json.loads(card.read_text())
        bad += [f"{card.name}: {k}" for k in ("train_command", "score_command") if POINTER.search(data.get(k) or "")]
    for result in sorted((checkpoints / "results").rglob("*.json")):
        agent = json.loads(result.read_text()).get("agent") or ""
        bad += [f"{result.name}: agent {agent}"] if POINTER.search(agent) else []
    assert not bad, bad


def test_every_script_the_docs_name_exists():
    """A page that names `benchmarks/x.py` or `experiments/x.sh` names a script that is there."""
    named = re.compile(r"(?<![\w/-])((?:benchmarks|experiments)/[\w/]+\.(?:py|sh))")
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")), *sorted(ROOT.glob("*/README.md"))]
    missing = sorted(
        f"{page.relative_to(ROOT)}: {path}"
        for page in pages
        for path in set(named.findall(page.read_text()))
        if not (ROOT / path).exists()
    )
    assert not missing, missing
