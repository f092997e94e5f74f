"""Import hygiene: each entry point loads only what it uses (checked on sys.modules in a fresh interpreter)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CHECKPOINT = ROOT / "baselines" / "checkpoints" / "smnist-1.5k-ssm-carry-x0.pt"  # an SSM model

# loaded only where asked for: compiling (torch._dynamo, sympy), Ray executors, the BCM env, the docs build
NEVER = ("torch._dynamo", "sympy", "ray", "pybullet", "mkdocs")
# the suite itself does not need torch, nor the dataset readers to make an env or score one
NO_TORCH_NO_DATASETS = (*NEVER, "torch", "h5py", "minari")


def loaded_after(code: str) -> set[str]:
    """The names of NO_TORCH_NO_DATASETS in sys.modules after running `code` in a fresh interpreter."""
    probe = (
        f"{code}\nimport json, sys\nprint(json.dumps(sorted(m for m in {NO_TORCH_NO_DATASETS!r} if m in sys.modules)))"
    )
    path = os.pathsep.join([str(ROOT), str(ROOT / "baselines"), os.environ.get("PYTHONPATH", "")])
    out = subprocess.run(
        [sys.executable, "-c", probe],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": path},
        timeout=120,
    )
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize(
    "code",
    [
        "import pomdp_plan_bench",
        "import pomdp_plan_bench.cli",
        "import pomdp_plan_bench.agents",
        "import pomdp_plan_bench.data",
        "import pomdp_plan_bench.scoring.harness",
        "import pomdp_plan_bench.scoring.agent_process",
        "import gymnasium as gym, pomdp_plan_bench\n"
        "gym.make(next(e.id for e in pomdp_plan_bench.ENTRIES if e.id.startswith('MemoryMaze2D-9x9-v'))).reset(seed=0)",
        "import gymnasium as gym, pomdp_plan_bench\ngym.make('SMNIST-v0').reset(seed=0)",
    ],
)
def test_the_suite_entry_points_load_no_torch_datasets_or_extras(code: str) -> None:
    assert loaded_after(code) == set()


def test_reading_a_checkpoints_provenance_does_not_import_torch() -> None:
    code = (
        "from pomdp_plan_bench.scoring.provenance import checkpoint_provenance\n"
        f"assert checkpoint_provenance({str(CHECKPOINT)!r}).datasets == ('smnist-1.5k',)"
    )
    assert loaded_after(code) == set()


@pytest.mark.parametrize(
    "code",
    [
        "import pomdiffuser.agent",
        "import pomdiffuser",
        # a checkpoint loaded for sampling: the model is built, nothing compiles
        f"from pomdiffuser.agent import load\nload(None, __import__('pathlib').Path({str(CHECKPOINT)!r}), 0)",
    ],
)
def test_the_agent_factory_loads_torch_but_no_compiler_or_dataset_readers(code: str) -> None:
    assert loaded_after(code) == {"torch"}


def test_the_light_checkpoint_read_agrees_with_torch_load(tmp_path: Path) -> None:
    torch = pytest.importorskip("torch")
    from pomdp_plan_bench.scoring import provenance

    blob = {"state_dict": {"w": torch.zeros(3)}, "experiment": {"data": {"datasets": ["a", "b"]}}}
    torch.save(blob, tmp_path / "model.pt")
    assert provenance.checkpoint_provenance(tmp_path / "model.pt") == provenance.Provenance(("a", "b"), True)
    # a value the light reader refuses (a torch.device) still reads, through torch.load
    torch.save({**blob, "device": torch.device("cpu")}, tmp_path / "device.pt")
    with pytest.raises(Exception, match="not read without torch"):
        provenance._read_structure(tmp_path / "device.pt")
    assert provenance.checkpoint_provenance(tmp_path / "device.pt") == provenance.Provenance(("a", "b"), True)
