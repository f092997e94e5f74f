"""Window sampler throughput: windows per second for L=1,000, H=64, batch 256 (target >= 5,000/s).

    python benchmarks/sampler_speed.py                       # maze 9x9, first 64 maps x 5,000 steps
    python benchmarks/sampler_speed.py --card smnist-1.5k --episodes 128 --context 1568 --horizon 784
    MINARI_DATASETS_PATH=/tmp/minari_full python benchmarks/sampler_speed.py --dataset pomdp-plan-bench/memorymaze2d-9x9/expert-v0 --goal dataset
        # an already built dataset, e.g. the whole 25 M-step 9x9 train set (1.4 GB in memory)

Builds the card's first episodes in a temporary folder, loads them into memory (load_arrays) and
times `WindowSampler.sample`. Figures, not assertions.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import pomdp_plan_bench.data as D


def timed_load(dataset_id: str) -> tuple[D.EpisodeArrays, float]:
    """The dataset's episodes in memory and the seconds that took."""
    start = time.perf_counter()
    arrays = D.load_arrays(dataset_id)
    return arrays, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--card", default="memorymaze2d-9x9")
    parser.add_argument("--episodes", type=int, default=64)
    parser.add_argument("--context", type=int, default=1000)
    parser.add_argument("--horizon", type=int, default=64)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--batches", type=int, default=40)
    parser.add_argument("--goal", default="hindsight", choices=["hindsight", "dataset", "none"])
    parser.add_argument("--dataset", default=None, help="time an already built dataset id instead of building --card")
    parser.add_argument("--stop-at-goal", action="store_true", help="with --goal dataset: hold plans at their goal")
    args = parser.parse_args()
    if args.dataset:
        name = args.dataset
        arrays, load_s = timed_load(args.dataset)
    else:
        sub = D.find_card(args.card).subset(args.episodes)
        name = sub.name
        with tempfile.TemporaryDirectory() as root:
            os.environ["MINARI_DATASETS_PATH"] = root
            D.collect(sub, workers=2, progress=False)
            arrays, load_s = timed_load(sub.dataset_id)
    sampler = D.WindowSampler(
        arrays, args.context, args.horizon, seed=0, goal=args.goal, stop_at_goal=args.stop_at_goal
    )
    sampler.sample(args.batch)  # warm-up
    start = time.perf_counter()
    for _ in range(args.batches):
        batch = sampler.sample(args.batch)
    seconds = time.perf_counter() - start
    windows = args.batch * args.batches
    mb = (
        sum(
            getattr(batch, f).nbytes
            for f in ("context_obs", "context_actions", "plan_obs", "plan_actions", "goal", "mask")
        )
        / 1e6
    )
    print(
        f"{name}: {arrays.obs.shape[0]:,} observations of D={arrays.obs.shape[1]} ({arrays.obs.dtype}) in memory, "
        f"loaded in {load_s:.1f} s"
    )
    print(
        f"L={args.context} H={args.horizon} batch={args.batch} goal={args.goal} stop_at_goal={args.stop_at_goal}: {windows / seconds:,.0f} windows/s "
        f"({seconds / args.batches * 1e3:.1f} ms a batch of {mb:.0f} MB)"
    )


if __name__ == "__main__":
    main()
