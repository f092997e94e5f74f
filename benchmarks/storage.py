"""Bytes per step on disk, against the raw arrays, gzip of the raw arrays, and Minari's own writer.

    python benchmarks/storage.py                         # the maze 9x9 card, first 32 maps x 5,000 steps
    python benchmarks/storage.py --card smnist-1.5k --episodes 64

Prints, per step: the raw size of an observation + action (the spaces' dtypes), the raw size of
everything stored (observations, actions, rewards, flags, infos/state), zlib level 6 of each raw
array (per episode: the "gzip of the raw arrays" baseline), our file (chunked, gzip 6 + shuffle),
and the file `minari.create_dataset_from_buffers` writes for the same episodes (uncompressed).
Target: our file within 1.5x of the gzip figure. Figures, not assertions.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import zlib

import minari
import numpy as np

import pomdp_plan_bench.data as D


def _leaves(tree) -> list[np.ndarray]:
    if isinstance(tree, dict):
        return [a for k in sorted(tree) for a in _leaves(tree[k])]
    return [np.ascontiguousarray(tree)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--card", default="memorymaze2d-9x9")
    parser.add_argument("--episodes", type=int, default=32)
    args = parser.parse_args()
    card = D.find_card(args.card)
    sub = card.subset(min(args.episodes, card.num_episodes))
    with tempfile.TemporaryDirectory() as root:
        os.environ["MINARI_DATASETS_PATH"] = root
        result = D.collect(sub, progress=False)
        ds = minari.load_dataset(sub.dataset_id)
        steps = ds.total_steps
        obs_space, act_space = ds.observation_space, ds.action_space
        obs_bytes = sum(
            a.nbytes
            for a in _leaves(
                obs_space.sample()
                if not hasattr(obs_space, "spaces")
                else {k: np.asarray(s.sample()) for k, s in obs_space.spaces.items()}
            )
        )
        act_bytes = np.asarray(act_space.sample()).nbytes
        raw = gz = raw_oa = gz_oa = 0
        buffers = []
        for e in ds.iterate_episodes():
            arrays = {
                "observations": e.observations,
                "actions": e.actions,
                "rewards": e.rewards,
                "terminations": e.terminations,
                "truncations": e.truncations,
                "infos": e.infos,
            }
            for key, tree in arrays.items():
                for a in _leaves(tree):
                    size, packed = a.nbytes, len(zlib.compress(a.tobytes(), 6))
                    raw, gz = raw + size, gz + packed
                    if key in ("observations", "actions"):
                        raw_oa, gz_oa = raw_oa + size, gz_oa + packed
            buffers.append(
                minari.data_collector.EpisodeBuffer(
                    id=None,
                    seed=int(e.id),
                    observations=e.observations,
                    actions=e.actions,
                    rewards=e.rewards,
                    terminations=e.terminations,
                    truncations=e.truncations,
                    infos=e.infos,
                )
            )
        ref = minari.create_dataset_from_buffers(
            sub.dataset_id.replace("-first", "-minariwriter"),
            buffers,
            observation_space=obs_space,
            action_space=act_space,
            algorithm_name="x",
            author="x",
            author_email="x",
            code_permalink="x",
            description="x",
            jpeg_encoding=False,
        )
        minari_size = os.path.getsize(os.path.join(ref.storage.data_path, "main_data.hdf5"))
    ours = result.size_bytes
    print(f"{card.name}: {sub.num_episodes} episodes, {steps:,} steps")
    print(f"  raw observation + action (space dtypes)   {obs_bytes + act_bytes:8.2f} B/step")
    print(
        f"  raw observations + actions as stored      {raw_oa / steps:8.2f} B/step   zlib-6 {gz_oa / steps:6.2f} B/step"
    )
    print(f"  raw everything (incl. rewards, infos)     {raw / steps:8.2f} B/step   zlib-6 {gz / steps:6.2f} B/step")
    print(f"  minari.create_dataset_from_buffers file   {minari_size / steps:8.2f} B/step")
    print(
        f"  pomdp-bench collect file (gzip 6+shuffle) {ours / steps:8.2f} B/step   = {ours / gz:.2f}x zlib-6 of the raw arrays, "
        f"{minari_size / ours:.1f}x smaller than Minari's writer"
    )
    full = card.num_episodes * card.episode_length * ours / steps
    print(f"  full card {card.name} ({card.num_episodes} x {card.episode_length}): ~{full / 1e9:.2f} GB")


if __name__ == "__main__":
    main()
