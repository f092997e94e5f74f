"""The layering that docs/architecture.md states, checked on the imports of every module of the suite.

Each module under pomdp_plan_bench/ is parsed (ast, nothing is imported) and every `import` in it is
collected, at module level or inside a function (a lazy import is still a dependency). The rules
and their listed exceptions are the page's table; a change to one is a change to the other.
"""

from __future__ import annotations

import ast
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "pomdp_plan_bench"


@dataclass(frozen=True)
class Import:
    """One imported module name, where it is imported, and whether at module level."""

    module: str  # e.g. "pomdp_plan_bench.scoring.tasks"
    line: int
    top_level: bool  # False: inside a function (a lazy import)


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _is_module(name: str) -> bool:
    base = ROOT.joinpath(*name.split("."))
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def imports_of(path: Path) -> list[Import]:
    """Every module `path` imports; `from a.b import c` counts as a.b.c where c is a module of the suite."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = module_name(path) if path.name == "__init__.py" else module_name(path).rpartition(".")[0]
    found: list[Import] = []

    def visit(node: ast.AST, top_level: bool) -> None:
        for child in ast.iter_child_nodes(node):
            inner = top_level and not isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda)
            if isinstance(child, ast.Import):
                found.extend(Import(a.name, child.lineno, top_level) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    anchor = package.split(".")[: len(package.split(".")) - (child.level - 1)]
                    base = ".".join([*anchor, base] if base else anchor)
                for alias in child.names:
                    full = f"{base}.{alias.name}"
                    found.append(Import(full if _is_module(full) else base, child.lineno, top_level))
            visit(child, inner)

    visit(tree, True)
    return found


MODULES: dict[str, Path] = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _within(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def violations(
    importer_prefix: str, forbidden: tuple[str, ...], allowed: dict[str, tuple[str, ...]] | None = None
) -> list[str]:
    """'module:line imports X' for each module under `importer_prefix` that imports a forbidden module,
    unless `allowed` lists that (importer, imported prefix) pair as a known exception."""
    allowed = allowed or {}
    out = []
    for name, path in MODULES.items():
        if not _within(name, importer_prefix):
            continue
        for imp in imports_of(path):
            if not any(_within(imp.module, f) for f in forbidden):
                continue
            if any(_within(imp.module, a) for a in allowed.get(name, ())):
                continue
            out.append(f"{name}:{imp.line} imports {imp.module}")
    return out


SUITE_LAYERS = (
    "pomdp_plan_bench.data",
    "pomdp_plan_bench.scoring",
    "pomdp_plan_bench.agents",
    "pomdp_plan_bench.cli",
    "pomdp_plan_bench.play",
    "pomdp_plan_bench.render_episode",
)


def test_the_parser_sees_every_module_and_the_imports_in_functions() -> None:
    assert len(MODULES) > 50 and "pomdp_plan_bench.scoring.tasks" in MODULES
    cli = imports_of(MODULES["pomdp_plan_bench.cli"])
    assert any(i.module == "pomdp_plan_bench.scoring.harness" and not i.top_level for i in cli)
    wire = {i.module for i in imports_of(MODULES["pomdp_plan_bench.scoring.agent_process"])}
    assert "pomdp_plan_bench.scoring.wire" in wire  # `from pomdp_plan_bench.scoring import wire`


def test_the_suite_never_imports_the_baselines_except_three_cli_commands() -> None:
    # `pomdp-bench train`, `quickstart` and `probe` run the baselines' code; they import it inside
    # the command, so importing the suite (or any other command) never imports pomdiffuser or torch.
    assert (
        violations("pomdp_plan_bench", ("pomdiffuser", "baselines"), {"pomdp_plan_bench.cli": ("pomdiffuser",)}) == []
    )
    cli = [i for i in imports_of(MODULES["pomdp_plan_bench.cli"]) if _within(i.module, "pomdiffuser")]
    assert cli and not [i for i in cli if i.top_level], "cli.py may import pomdiffuser only inside a command"


def test_the_suite_imports_torch_only_inside_functions() -> None:
    # torch is not a dependency of the suite: the recurrent-policy adapter and the provenance reader
    # (scoring/provenance.py) import it where they are called, on a checkpoint or a torch policy.
    top = [
        f"{name}:{i.line}"
        for name, path in MODULES.items()
        for i in imports_of(path)
        if _within(i.module, "torch") and i.top_level
    ]
    assert top == []


def test_envs_know_nothing_of_data_scoring_or_agents() -> None:
    # A family's task.py subclasses Task from pomdp_plan_bench.task, beside the contract; scoring's
    # registry attaches it to the ids. Nothing under envs imports a layer above it.
    assert violations("pomdp_plan_bench.envs", SUITE_LAYERS + ("pomdp_plan_bench.registration",)) == []
    tasks = {i.module for i in imports_of(MODULES["pomdp_plan_bench.envs.maze.task"])}
    assert "pomdp_plan_bench.task" in tasks  # the parser sees the base class's import


def test_experts_know_only_envs() -> None:
    assert violations("pomdp_plan_bench.experts", SUITE_LAYERS + ("pomdp_plan_bench.registration",)) == []


def test_data_reaches_envs_only_through_gymnasium_and_never_scoring() -> None:
    assert (
        violations(
            "pomdp_plan_bench.data",
            ("pomdp_plan_bench.envs", "pomdp_plan_bench.scoring", "pomdp_plan_bench.agents", "pomdp_plan_bench.cli"),
        )
        == []
    )


def test_scoring_reaches_envs_only_through_registration_and_the_task_spec() -> None:
    # No env or expert module; of the agents, only the table of reference names (agents/__init__),
    # whose factories are "module:function" strings resolved at run time.
    assert (
        violations(
            "pomdp_plan_bench.scoring",
            (
                "pomdp_plan_bench.envs",
                "pomdp_plan_bench.experts",
                "pomdp_plan_bench.cli",
                "pomdp_plan_bench.play",
                "pomdp_plan_bench.render_episode",
            ),
        )
        == []
    )
    agents = [
        f"{name}: {i.module}"
        for name, path in MODULES.items()
        if _within(name, "pomdp_plan_bench.scoring")
        for i in imports_of(path)
        if _within(i.module, "pomdp_plan_bench.agents") and i.module != "pomdp_plan_bench.agents"
    ]
    assert agents == []


def test_agents_use_only_the_protocol_and_the_task_spec_of_scoring() -> None:
    scoring_allowed = ("pomdp_plan_bench.scoring.protocol", "pomdp_plan_bench.scoring.tasks")
    allowed = {name: scoring_allowed for name in MODULES if _within(name, "pomdp_plan_bench.agents")}
    assert (
        violations(
            "pomdp_plan_bench.agents",
            ("pomdp_plan_bench.scoring", "pomdp_plan_bench.data", "pomdp_plan_bench.cli"),
            allowed,
        )
        == []
    )


@pytest.mark.parametrize(
    "name",
    ["pomdp_plan_bench.scoring.agent_process", "pomdp_plan_bench.scoring.wire", "pomdp_plan_bench.scoring.protocol"],
)
def test_the_agent_side_of_the_protocol_imports_no_env_harness_or_metric_code(name: str) -> None:
    # The agent process runs these modules; the episode, the harness and the metrics stay in the
    # harness process. (The package __init__ still registers the ids: see docs/architecture.md.)
    suite = {i.module for i in imports_of(MODULES[name]) if _within(i.module, "pomdp_plan_bench")}
    allowed = {
        "pomdp_plan_bench.contract",
        "pomdp_plan_bench.errors",
        "pomdp_plan_bench.scoring",
        "pomdp_plan_bench.scoring.wire",
        "pomdp_plan_bench.scoring.protocol",
        "pomdp_plan_bench.scoring.loading",
        # the client's process isolation (environment, user, the tree's supervisor): no env or metric code
        "pomdp_plan_bench.scoring.isolation",
        "pomdp_plan_bench.scoring.agent_reaper",
    }
    assert suite <= allowed, sorted(suite - allowed)


def test_the_contract_errors_and_file_primitives_import_nothing_above_them() -> None:
    assert {
        i.module for i in imports_of(MODULES["pomdp_plan_bench.errors"]) if _within(i.module, "pomdp_plan_bench")
    } == set()
    for name in ("pomdp_plan_bench.contract", "pomdp_plan_bench.fileio"):
        assert {i.module for i in imports_of(MODULES[name]) if _within(i.module, "pomdp_plan_bench")} <= {
            "pomdp_plan_bench.errors"
        }, name
    # the task spec's types: the contract's Plan and the errors, nothing else of the suite
    assert {
        i.module for i in imports_of(MODULES["pomdp_plan_bench.task"]) if _within(i.module, "pomdp_plan_bench")
    } <= {"pomdp_plan_bench.contract", "pomdp_plan_bench.errors"}
    assert {
        i.module for i in imports_of(MODULES["pomdp_plan_bench.ray_session"]) if _within(i.module, "pomdp_plan_bench")
    } <= {"pomdp_plan_bench.errors", "pomdp_plan_bench.ray_reaper"}
    # The watchdog runs as `python -I ray_reaper.py`: the standard library is all it can import.
    reaper = {i.module.partition(".")[0] for i in imports_of(MODULES["pomdp_plan_bench.ray_reaper"])}
    assert reaper <= set(sys.stdlib_module_names), sorted(reaper - set(sys.stdlib_module_names))


def test_registration_names_env_modules_only_as_strings() -> None:
    # `import pomdp_plan_bench` registers every id without importing an env module (pybullet, MNIST).
    for name in ("pomdp_plan_bench", "pomdp_plan_bench.registration"):
        eager = [
            f"{name}:{i.line} imports {i.module}"
            for i in imports_of(MODULES[name])
            if i.top_level and _within(i.module, "pomdp_plan_bench.envs")
        ]
        assert eager == []


# The import graph of both packages, for the circles: pomdiffuser's modules are named from baselines/.
BASELINES = ROOT / "baselines"
ALL_MODULES: dict[str, Path] = {
    **MODULES,
    **{
        ".".join(p.relative_to(BASELINES).with_suffix("").parts).removesuffix(".__init__"): p
        for p in sorted((BASELINES / "pomdiffuser").rglob("*.py"))
    },
}
# the one circle left, named on docs/architecture.md ("Where the code departs from these rules today")
KNOWN_CIRCLES: tuple[set[str], ...] = ()


def _runtime_imports(path: Path, name: str) -> set[str]:
    """The modules of ALL_MODULES that `path` imports when it runs: at module level or in a function,
    not under `if TYPE_CHECKING:` (annotations only)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()

    def known(module: str) -> str | None:
        while module and module not in ALL_MODULES:
            module = module.rpartition(".")[0]
        return module or None

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and ast.unparse(child.test).endswith("TYPE_CHECKING"):
                for other in child.orelse:
                    visit(other)
                continue
            if isinstance(child, ast.Import):
                found.update(m for a in child.names if (m := known(a.name)))
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    anchor = package.split(".")[: len(package.split(".")) - (child.level - 1)]
                    base = ".".join([*anchor, base] if base else anchor)
                for alias in child.names:
                    full = f"{base}.{alias.name}"
                    module = full if full in ALL_MODULES else known(base)
                    if module:
                        found.add(module)
            visit(child)

    visit(tree)
    found.discard(name)
    return found


def import_circles(graph: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected components of more than one module (Tarjan), each a set of module names."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles: list[set[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = set()
            while True:
                w = stack.pop()
                component.add(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(component)

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return circles


def test_the_circle_finder_sees_a_circle_through_a_lazy_import(tmp_path: Path) -> None:
    assert import_circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [{"a", "b", "c"}]
    assert import_circles({"a": {"b"}, "b": set()}) == []
    module = tmp_path / "m.py"
    module.write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import pomdiffuser.agent\n"
        "def f():\n    from pomdiffuser import model_base\n"
    )
    assert _runtime_imports(module, "pomdiffuser.x") == {"pomdiffuser.model_base"}


def test_no_import_circles_in_the_suite_or_the_baselines() -> None:
    # A circle (a imports b imports ... a), even through an import inside a function, means the
    # modules are one unit whatever their files say, and which one finishes importing first depends
    # on who is imported first. Break it by moving the shared piece down (e.g. load_checkpoint lives
    # in checkpoint_classes, above every model, not in model_base below them).
    assert len(ALL_MODULES) > len(MODULES) + 30 and "pomdiffuser.training.build" in ALL_MODULES
    graph = {name: _runtime_imports(path, name) for name, path in ALL_MODULES.items()}
    assert "pomdiffuser.checkpoint_classes" in graph["pomdiffuser.agent"]
    circles = [sorted(c) for c in import_circles(graph) if c not in KNOWN_CIRCLES]
    assert circles == [], f"import circles: {circles}"
