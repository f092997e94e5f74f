"""`python -m pomdiffuser.train CONFIG [options]`: what torchrun starts on every rank (and one process alone).

torchrun --standalone --nproc-per-node 2 -m pomdiffuser.train baselines/configs/memorymaze2d-9x9-ssm.toml
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

from pomdp_plan_bench.errors import InvalidTrainConfig, PomdpBenchError

if TYPE_CHECKING:
    from pomdiffuser.training.config import ConfigFile


def parser() -> argparse.ArgumentParser:
    """The options of one rank: the config file and the `pomdp-bench train` overrides."""
    p = argparse.ArgumentParser(prog="python -m pomdiffuser.train", description=__doc__.splitlines()[0])
    p.add_argument("config", help="experiment config (TOML)")
    p.add_argument("--out", help="output folder (default: [run] out_dir, else runs/NAME); resumes if it holds a run")
    p.add_argument("--steps", type=int, help="override [train] steps")
    p.add_argument("--minutes", type=float, help="override [run] max_minutes")
    p.add_argument("--device", help="override [run] device (auto | cpu | cuda)")
    p.add_argument("--seed", type=int, help="override [train] seed")
    p.add_argument("--micro-batches", type=int, help="override [run] micro_batches")
    p.add_argument("--precision", help="override [run] precision (auto | fp32 | bf16)")
    p.add_argument("--compile", action=argparse.BooleanOptionalAction, default=None, help="override [run] compile")
    p.add_argument("--dataset", help="override [data] dataset (a card name or dataset id)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        dest="sets",
        metavar="TABLE.KEY=VALUE",
        help="override any config key with a TOML value (repeatable), e.g. --set train.batch_size=2",
    )
    p.add_argument("--stop-after", type=int, help="end after this many steps in total (a simulated interruption)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def overrides(
    out: str | None = None,
    steps: int | None = None,
    minutes: float | None = None,
    device: str | None = None,
    seed: int | None = None,
    micro_batches: int | None = None,
    precision: str | None = None,
    compile: bool | None = None,
) -> dict[str, dict]:
    """The [train] and [run] keys the command-line options replace, by table (unset options keep the config's)."""
    values: dict[str, dict[str, object]] = {
        "train": {"steps": steps, "seed": seed},
        "run": {
            "out_dir": out,
            "max_minutes": minutes,
            "device": device,
            "micro_batches": micro_batches,
            "precision": precision,
            "compile": compile,
        },
    }
    tables = {table: {k: v for k, v in keys.items() if v is not None} for table, keys in values.items()}
    return {table: keys for table, keys in tables.items() if keys}


def configured(config: ConfigFile, tables: dict[str, dict], dataset: str | None = None) -> ConfigFile:
    """The config with the command line's overrides (`overrides`) and its [data] dataset, if given."""
    tables = dict(tables)
    if dataset is not None:
        if not dataset.strip():
            raise InvalidTrainConfig("--dataset is empty; pass a card name or dataset id, e.g. memorymaze2d-9x9.")
        tables["data"] = {"dataset": dataset}
    return config.with_overrides(**tables) if tables else config


def main(argv: Sequence[str] | None = None) -> int:
    """Train one rank's share of the run; a package error prints one line (naming the rank) and exits 2."""
    a = parser().parse_args(argv)
    from pomdiffuser.training import read_config, train
    from pomdiffuser.training.distributed import Ranks

    try:
        ranks = Ranks.from_env()
        tables = overrides(a.out, a.steps, a.minutes, a.device, a.seed, a.micro_batches, a.precision, a.compile)
        config = configured(read_config(a.config, a.sets), tables, a.dataset)
        cfg = config.experiment
        result = train(cfg, config.run, progress=not a.quiet, stop_after=a.stop_after)
    except PomdpBenchError as e:
        where = f" (rank {ranks.rank} of {ranks.world_size})" if "ranks" in locals() and ranks.distributed else ""
        print(f"error{where}: {e}", file=sys.stderr)
        return 2
    if ranks.is_main:
        print(
            f"trained {cfg.name}: step={result.step} loss={result.loss:.4f} seconds={result.seconds:.0f} "
            f"ranks={ranks.world_size} checkpoint={result.checkpoint}"
            f"{' (stopped early; run again to resume)' if result.stopped_early else ''}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
