"""Fit a learned chooser for best-of-N on a maze's *training* maps; compare it on its validation maps.

    python -m pomdiffuser.fit_plan_critic CHECKPOINT [--env MemoryMaze2D-9x9-v2] [--samples 32]
        [--train-episodes 1000] [--episodes 200] [--write OUT.pt] [--cache runs/critic/NAME.npz]

For each episode (reset(seed=i), planning seeded with i, as `score` does) the checkpoint's agent
samples N plans; every sample is played open loop in the true maze, so each is labelled reached /
not reached. The critic (`pomdiffuser/plan_critic.py`) is fitted on the training-map episodes only.
On the validation maps every chooser picks from the *same* N samples, so the rows are paired
sample set by sample set: the first sample (plain sampling), the consistency key
(`select = "consistent"`), the critic, and whether any sample reached the goal (the most a chooser
can get). Nothing here looks at the test split. `--write` copies CHECKPOINT with
`[plan.selection] select = "learned"` and the fitted critic, which `pomdp-bench score` then scores on test.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium
import numpy as np

import pomdp_plan_bench  # noqa: F401  (registers the env ids)
from pomdiffuser import plan_selection as sel
from pomdiffuser.agent import PomdiffuserAgent, load, with_plan
from pomdiffuser.fit_plan_selection import ENV_ID, MOVES, reached
from pomdiffuser.plan_critic import FEATURES, fit_critic, plan_features
from pomdp_plan_bench.errors import run_script
from pomdp_plan_bench.scoring.harness import make_task_spec


def episodes(
    agent: PomdiffuserAgent, split: str, count: int, env_id: str = ENV_ID
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(E, N, F) features, (E, N) reached, (E,) the consistency key's pick, for episodes 0..count-1 of `split`."""
    env = gymnasium.make(env_id, split=split, mode="plan")
    feats, hits, picks = [], [], []
    for i in range(count):
        obs, info = env.reset(seed=i)
        agent.reset(i)
        x = agent.inputs(info["context"], obs, obs["goal"])
        sampled = agent.sample_plans(x)
        checks, positions = agent.check_samples(x, sampled)
        assert sampled.actions is not None
        feats.append(plan_features(checks, positions, sampled.actions.numpy()))
        picks.append(sel.best_plan(checks))
        hits.append([reached(env, i, a[: agent.horizon]) for a in sampled.actions.numpy()])
    env.close()
    return np.stack(feats), np.asarray(hits, dtype=bool), np.asarray(picks)


Arrays = tuple[np.ndarray, np.ndarray, np.ndarray]


def cached(path: str | None, make: Callable[[], Arrays]) -> Arrays:
    """The arrays at `path` if it exists, else make them (and save them there)."""
    if path and Path(path).is_file():
        with np.load(path) as f:
            return f["features"], f["reached"], f["picks"]
    out = make()
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, features=out[0], reached=out[1], picks=out[2])
    return out


def main(argv: list[str] | None = None) -> None:
    """The command line (the module docstring)."""
    parser = argparse.ArgumentParser(
        prog="python -m pomdiffuser.fit_plan_critic", description=str(__doc__).splitlines()[0]
    )
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("--env", default=ENV_ID, help="the MemoryMaze2D id whose train and validation maps it uses")
    parser.add_argument("--samples", type=int, default=32)
    parser.add_argument("--tolerance", type=float, default=0.5)
    parser.add_argument("--train-episodes", type=int, default=1000, help="training-map episodes to fit on")
    parser.add_argument("--episodes", type=int, default=200, help="validation episodes to compare on")
    parser.add_argument("--l2", type=float, default=1e-3)
    parser.add_argument(
        "--cache", help="a .npz prefix: keep the sampled features there (PREFIX-train.npz, -validation.npz)"
    )
    parser.add_argument("--write", help="write a copy of CHECKPOINT that plans with the fitted critic")
    args = parser.parse_args(argv)

    agent = load(make_task_spec(args.env), args.checkpoint, seed=0)
    agent.selection = dataclasses.replace(
        agent.selection, samples=args.samples, select="consistent", odometry=MOVES, tolerance=args.tolerance, critic=()
    )
    t0 = time.perf_counter()
    train = cached(
        args.cache and f"{args.cache}-train.npz", lambda: episodes(agent, "train", args.train_episodes, args.env)
    )
    val = cached(
        args.cache and f"{args.cache}-validation.npz", lambda: episodes(agent, "validation", args.episodes, args.env)
    )
    print(
        f"sampled and played {len(train[0])} training and {len(val[0])} validation episodes "
        f"of {args.samples} plans in {(time.perf_counter() - t0) / 60:.1f} min",
        flush=True,
    )
    critic = fit_critic(train[0], train[1], l2=args.l2)
    print("critic weights:", ", ".join(f"{n} {w:+.2f}" for n, w in zip(FEATURES, critic.weights)))

    def rate(features: np.ndarray, hits: np.ndarray, picks: np.ndarray) -> dict[str, np.ndarray]:
        learned = np.array([critic.choose(f) for f in features])
        rows = np.arange(len(hits))
        return {
            "first sample": hits[:, 0],
            "consistency key": hits[rows, picks],
            "learned critic": hits[rows, learned],
            f"any of {hits.shape[1]}": hits.any(axis=1),
        }

    se = lambda v: v.std(ddof=1) / np.sqrt(len(v))  # noqa: E731
    for name, data in (("training maps (fitted on)", train), ("validation maps", val)):
        rows = rate(*data)
        print(f"\n{name}, {len(data[0])} episodes: success % (paired Δ vs the consistency key)")
        key = rows["consistency key"].astype(float)
        for label, hit in rows.items():
            h = hit.astype(float)
            print(
                f"  {label:<16} {100 * h.mean():5.1f} ± {100 * se(h):3.1f}   Δ {100 * (h - key).mean():+5.1f} ± {100 * se(h - key):3.1f}"
            )
    if args.write:
        selection = {
            "samples": args.samples,
            "select": "learned",
            "odometry": [list(m) for m in MOVES],
            "tolerance": args.tolerance,
            "critic": critic.to_list(),
        }
        out = with_plan(args.checkpoint, args.write, selection=selection)
        print(f"\nwrote {out}: best of {args.samples} by the learned critic")


if __name__ == "__main__":
    run_script(main)
