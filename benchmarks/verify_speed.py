"""What the integrity checks cost: `datasets verify`, and the quick check `data.load` runs on every load.

    python benchmarks/verify_speed.py                              # memorymaze2d-9x9-mini, built in a temp folder
    python benchmarks/verify_speed.py --card smnist-1.5k-mini
    python benchmarks/verify_speed.py --existing --card memorymaze2d-9x9   # a dataset already under $MINARI_DATASETS_PATH (read only)

Prints seconds per call (best of --repeat) of `verify` (hashes, reads and checks every episode,
recomputes the statistics), `dataset_problem` (the quick check: files, metadata checksum, size,
episode groups; no hashing of the data) and `data.load` (the quick check plus Minari's open).
Figures, not assertions.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time


def _best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--card", default="memorymaze2d-9x9-mini")
    parser.add_argument("--existing", action="store_true", help="time the dataset already built (never writes)")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    if not args.existing:
        os.environ["MINARI_DATASETS_PATH"] = tempfile.mkdtemp(prefix="verify-speed-")
    import pomdp_plan_bench.data as D
    from pomdp_plan_bench.data.checks import dataset_problem

    card = D.find_card(args.card)
    if not args.existing:
        D.collect(card, progress=False)
    steps = card.num_episodes * card.episode_length
    size = (D.dataset_dir(card.dataset_id) / "data" / "main_data.hdf5").stat().st_size
    print(f"{card.name}: {card.num_episodes} episodes, {steps} steps, {size / 1e6:.1f} MB")
    report = D.verify(card)
    assert report.ok, [c for c in report.checks if not c.ok]
    for name, fn in (
        ("verify", lambda: D.verify(card)),
        ("dataset_problem", lambda: dataset_problem(card.dataset_id, card.num_episodes)),
        ("load", lambda: D.load(card.name, build_mini=False)),
    ):
        print(f"{name:<16} {_best(fn, args.repeat):8.3f} s")


if __name__ == "__main__":
    main()
