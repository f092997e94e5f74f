"""Hidden test seeds for leaderboard runs: episodes drawn from a stream only the secret's owner knows.

``score --secret-seed-file FILE`` (or ``$POMDP_BENCH_SECRET_SEED``; never a command-line argument,
which every process of the machine can read in ``/proc``) hashes S into a SeedSequence entropy and
draws one 63-bit reset seed per episode from it; no public code produces these. The task spec says
how the env is made for them (the mazes: procedural maps, ``split=None``, instead of the 100 public
test maps; SMNIST and BlindColorMatching: their test split, other seeds) and rejects any episode that
is not disjoint from train and validation (the mazes: a wall layout of a train, validation or
public test map). The result records only the sha256 of S, never S or the seeds.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

import gymnasium
import numpy as np

from pomdp_plan_bench.errors import InvalidScoreConfig
from pomdp_plan_bench.scoring.tasks import Task

SECRET_ENV = "POMDP_BENCH_SECRET_SEED"
_MAX_REJECTS = 100  # per episode: a task that rejects this many candidates in a row is broken


def secret_from_env(secret: str | None) -> str | None:
    """The secret given, else the environment variable's, else None."""
    if secret is not None:
        return str(secret)
    return os.environ.get(SECRET_ENV) or None


def read_secret(secret: str | None, secret_file: str | None) -> str | None:
    """The secret: given (the API), else read from `secret_file` ("-": stdin; its first line, stripped),
    else $POMDP_BENCH_SECRET_SEED, else None (the public test episodes). Never on a command line."""
    if secret is None and secret_file is not None:
        try:
            text = sys.stdin.readline() if secret_file == "-" else Path(secret_file).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as e:
            raise InvalidScoreConfig(
                f"--secret-seed-file {secret_file}: cannot read it ({getattr(e, 'strerror', None) or e}); name a "
                f"readable UTF-8 file that holds the secret (e.g. `openssl rand -hex 16 > secret.txt`)."
            ) from None
        secret = text.strip()
        if not secret:
            raise InvalidScoreConfig(
                f"--secret-seed-file {secret_file} is empty; write a long random string into it "
                f"(e.g. `openssl rand -hex 16 > secret.txt`)."
            )
    return secret_from_env(secret)


def secret_digest(secret: str) -> str:
    """What a result records about the secret."""
    return hashlib.sha256(secret.encode()).hexdigest()


def _uses_held_out(task: Task) -> bool:
    return type(task).held_out is not Task.held_out


def secret_episode_seeds(
    secret: str, episodes: int, task: Task, env_id: str, env_kwargs: dict, public: int
) -> list[int]:
    """`episodes` reset seeds from the secret stream, each held out from train and validation."""
    if not secret:
        raise InvalidScoreConfig(
            "the secret seed is empty; put a long random string in the --secret-seed-file (e.g. `openssl rand -hex 16 > secret.txt`)."
        )
    entropy = int.from_bytes(hashlib.sha256(b"pomdp-plan-bench/secret/" + secret.encode()).digest(), "big")
    stream = np.random.SeedSequence(entropy)
    check = gymnasium.make(env_id, **env_kwargs) if _uses_held_out(task) else None
    seeds: list[int] = []
    try:
        block = 0
        rejects = 0
        while len(seeds) < episodes:
            for value in stream.spawn(1)[0].generate_state(64, dtype=np.uint64):
                seed = int(value >> np.uint64(1))
                if seed < public:  # never a public test seed
                    continue
                if check is not None:
                    check.reset(seed=seed)
                    if not task.held_out(check, seed):
                        rejects += 1
                        if rejects > _MAX_REJECTS * episodes:
                            raise InvalidScoreConfig(
                                f"{env_id}: the task rejected {rejects} secret episodes as not held "
                                f"out; its held_out check cannot be met."
                            )
                        continue
                seeds.append(seed)
                if len(seeds) == episodes:
                    break
            block += 1
    finally:
        if check is not None:
            check.close()
    return seeds
