import subprocess
import sys

import gymnasium

import pomdp_plan_bench
from pomdp_plan_bench.registration import ENTRIES


def test_import_registers_every_id():
    for entry in ENTRIES:
        assert entry.id in gymnasium.registry


def test_register_envs_is_idempotent_and_accepts_module():
    gymnasium.register_envs(pomdp_plan_bench)
    pomdp_plan_bench.register_envs()
    assert len({e.id for e in ENTRIES}) == len(ENTRIES)


def test_module_prefixed_id_resolves_without_prior_import():
    code = (
        "import gymnasium, sys\n"
        "env = gymnasium.make('pomdp_plan_bench:MemoryMaze2D-9x9-v2')\n"
        "assert env.spec.id == 'MemoryMaze2D-9x9-v2', env.spec.id\n"
        "assert 'pomdp_plan_bench' in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_cli_list_prints_every_id():
    out = subprocess.run(
        [sys.executable, "-m", "pomdp_plan_bench.cli", "list"], check=True, capture_output=True, text=True
    ).stdout
    for entry in ENTRIES:
        assert entry.id in out


def test_context_equality_is_elementwise():
    import numpy as np

    from pomdp_plan_bench import Context

    a = Context({"view": np.zeros((2, 3))}, np.array([0, 1]))
    assert a == Context({"view": np.zeros((2, 3))}, np.array([0, 1]))
    assert a != Context({"view": np.ones((2, 3))}, np.array([0, 1]))
    assert a != Context({"view": np.zeros((2, 3))}, np.array([0, 2]))


USAGE_ID = "MemoryMaze2D-15x15-v1"  # the design's usage line's id


def test_the_usage_line_works_in_a_fresh_interpreter():
    """`import gymnasium, pomdp_plan_bench; gymnasium.make(ID)`, as the README and getting started show it
    (Gymnasium 1.x reads no plugin entry points: the import registers the ids)."""
    code = (
        "import gymnasium, pomdp_plan_bench\n"
        "gymnasium.register_envs(pomdp_plan_bench)\n"
        f"env = gymnasium.make({USAGE_ID!r})\n"
        f"assert env.spec.id == {USAGE_ID!r}, env.spec.id\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
