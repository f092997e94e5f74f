"""Collection speed of each env's expert data, and the full builds' time extrapolated from a shard.

    python benchmarks/collect_speed.py                  # every env family
    python benchmarks/collect_speed.py --only memorymaze2d-9x9 --episodes 100

For each card it prints (1) the rollout rate (env + expert, stepping in Python), (2) the end-to-end
`collect` rate (rollout + compression + merge) with 1 and 2 workers on the card's first episodes
(wall clock), (3) the 1-worker rate per CPU second (what one dedicated core gives, robust to a
machine shared with other jobs), and (4) the full card's build time with 2 workers, extrapolated
from (3) as full steps / (2 x CPU rate). Figures, not assertions.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import gymnasium as gym

import pomdp_plan_bench.data as D
from pomdp_plan_bench.data.collector import collection_spec
from pomdp_plan_bench.data.episodes import rollout
from pomdp_plan_bench.experts.base import make_expert

# card -> episodes used for the measurement (enough for 4 shards where cheap)
DEFAULT = {
    "memorymaze2d-9x9": 100,
    "memorymaze2d-9x9-longhorizon": 100,
    "memorymaze2d-15x15": 50,
    "smnist-1.5k": 200,
    "smnist-6.2k": 100,
    "blindcolormatching": 8,
}


def rollout_rate(card: D.DatasetCard, episodes: int) -> float:
    env = gym.make(collection_spec(card), disable_env_checker=True)
    expert = make_expert(env)
    start, steps = time.perf_counter(), 0
    for i in range(episodes):
        steps += rollout(env, expert, card.episode_seed(i), card.episode_length).num_steps
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", default=list(DEFAULT), help="card names")
    parser.add_argument("--episodes", type=int, default=None, help="episodes measured per card (default: per card)")
    args = parser.parse_args()
    print(
        f"{'card':<30} {'rollout/s':>10} {'collect/s w1':>12} {'collect/s w2':>12} {'per CPU-s w1':>12} "
        f"{'full steps':>12} {'full build w2':>14}"
    )
    for name in args.only:
        card = D.find_card(name)
        n = args.episodes or DEFAULT.get(name, 16)
        sub = card.subset(min(n, card.num_episodes))
        rate = rollout_rate(card, max(1, min(4, n)))
        rates = {}
        with tempfile.TemporaryDirectory() as root:
            os.environ["MINARI_DATASETS_PATH"] = root
            for workers in (1, 2):
                cpu = time.process_time()
                result = D.collect(sub, workers=workers, overwrite=True, progress=False)
                rates[workers] = result.steps_per_second
                if workers == 1:  # everything ran in this process
                    cpu_rate = result.num_steps / (time.process_time() - cpu)
        full = card.num_episodes * card.episode_length  # an upper bound where episodes end early (BCM)
        eta = full / (2 * cpu_rate)
        print(
            f"{name:<30} {rate:>10,.0f} {rates[1]:>12,.0f} {rates[2]:>12,.0f} {cpu_rate:>12,.0f} {full:>12,} {eta / 60:>11.1f} min"
            f"   ({sub.num_episodes} episodes measured)"
        )


if __name__ == "__main__":
    main()
