"""Host memory of data-parallel training: peak RSS, PSS and private memory per rank, 1 and 2 ranks side by side.

    python benchmarks/train_memory.py                         # the full 9x9 card if built (1.35 GB of arrays)
    python benchmarks/train_memory.py --card memorymaze2d-9x9-mini --steps 3

For each (ranks, arrays) pair it runs `--steps` CPU training steps of the 9x9 SSM CPU config under
torchrun (gloo), and every rank reports at its end: its peak RSS (VmHWM), and from smaps_rollup its
PSS (resident pages divided among the processes sharing them) and its private pages. "memory" reads
the arrays into each rank; "mmap" maps the flat copy that the first run writes (under a temporary
$POMDP_BENCH_CACHE, deleted afterwards), so the ranks share its pages. RSS counts a shared page in
every process that touched it; the machine's cost is the sum of PSS. Figures, not assertions.
The dataset is only read: the card must be built (`pomdp-bench collect NAME`).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "baselines" / "configs" / "memorymaze2d-9x9-ssm-cpu.toml"


def memory_now() -> dict[str, float]:
    """This process's peak RSS, and its current PSS and private memory, in MB (Linux /proc)."""
    status = dict(line.split(":", 1) for line in Path("/proc/self/status").read_text().splitlines() if ":" in line)
    rollup = {}
    for line in Path("/proc/self/smaps_rollup").read_text().splitlines()[1:]:
        key, value = line.split(":", 1)
        rollup[key] = int(value.split()[0])
    kb = 1024
    return {
        "peak_rss_mb": int(status["VmHWM"].split()[0]) / kb,
        "pss_mb": rollup["Pss"] / kb,
        "private_mb": (rollup["Private_Clean"] + rollup["Private_Dirty"]) / kb,
    }


def rank_main(card: str, arrays: str, steps: int, out: str, report: str) -> None:
    """One rank: a few training steps, then its memory figures appended to `report` (one JSON line)."""
    import torch

    from pomdiffuser.training import load_config, train

    torch.set_num_threads(1)
    cfg = load_config(CONFIG).with_overrides(
        data={"dataset": card, "build": False, "arrays": arrays},
        train={
            "steps": steps,
            "batch_size": 32,
            "log_every": steps,
            "checkpoint_every": 10**9,
            "device": "cpu",
            "out_dir": out,
            "torch_threads": 1,
        },
    )
    train(cfg, progress=False)
    row = {"rank": int(os.environ.get("RANK", "0")), **memory_now()}
    with open(report, "a") as f:  # one short line per rank: appends of a few bytes do not interleave
        f.write(json.dumps(row) + "\n")


def run(nproc: int, arrays: str, card: str, steps: int, tmp: Path) -> list[dict]:
    """The per-rank figures of one (ranks, arrays) run."""
    report = tmp / f"report-{nproc}-{arrays}.jsonl"
    args = [
        __file__,
        "--rank",
        "--card",
        card,
        "--arrays",
        arrays,
        "--steps",
        str(steps),
        "--out",
        str(tmp / f"run-{nproc}-{arrays}"),
        "--report",
        str(report),
    ]
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc-per-node={nproc}", *args]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}  # set, so torchrun does not print its banner
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=env)
    return sorted((json.loads(line) for line in report.read_text().splitlines()), key=lambda r: r["rank"])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--card", default="memorymaze2d-9x9")
    p.add_argument("--steps", type=int, default=3)
    p.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    p.add_argument("--arrays", nargs="+", default=["memory", "mmap"])
    p.add_argument("--rank", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--out", help=argparse.SUPPRESS)
    p.add_argument("--report", help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.rank:
        rank_main(a.card, a.arrays[0], a.steps, a.out, a.report)
        return
    with tempfile.TemporaryDirectory(prefix="train-memory-") as tmp:
        os.environ["POMDP_BENCH_CACHE"] = str(Path(tmp) / "cache")
        print(f"card {a.card}, {a.steps} steps of {CONFIG.name} (batch 32) per run, gloo on CPU")
        print(
            f"{'ranks':>5} {'arrays':>7} {'peak RSS/rank MB':>17} {'PSS/rank MB':>12} {'private/rank MB':>16} "
            f"{'sum PSS MB':>11}"
        )
        for arrays in a.arrays:
            if arrays == "mmap":  # the flat copy is written once, here, outside the measured runs
                from pomdiffuser.training.config import DataConfig
                from pomdiffuser.training.data import mapped_arrays, resolve_card

                mapped_arrays(resolve_card(DataConfig(a.card, 1, 1)).dataset_id)
            for nproc in a.ranks:
                rows = run(nproc, arrays, a.card, a.steps, Path(tmp))

                def fmt(k: str, rows: list[dict] = rows) -> str:
                    return "/".join(f"{r[k]:.0f}" for r in rows)

                print(
                    f"{nproc:>5} {arrays:>7} {fmt('peak_rss_mb'):>17} {fmt('pss_mb'):>12} {fmt('private_mb'):>16} "
                    f"{sum(r['pss_mb'] for r in rows):>11.0f}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
