"""Closed-loop scoring speed: agent steps/s of a trivial closed-loop agent and of an SB3 recurrent policy,
with the agent in its own process (what `score` does) and in the harness's process, side by side.

    python benchmarks/closed_loop_speed.py [--env ID] [--episodes 20 80] [--skip-sb3] [--smnist]

A closed-loop agent (``replan_every = 1``) is asked for one action per env step. Each row scores
`--episodes` counts of plan-mode episodes twice, isolated and in process; the marginal rate
(steps of the larger run minus the smaller, over the time between them) leaves out the agent
process's start-up (interpreter and imports), which a run pays once. Targets (issue 32): >= 1,000
isolated agent steps/s for the trivial agent; the recurrent SB3 policy isolated within 1.5x of in
process. The SB3 policy is an untrained sb3-contrib ``RecurrentPPO`` (``MultiInputLstmPolicy``), saved and
loaded through the ready factory, as a trained one would be. Figures, not assertions.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.registration import ENTRIES
from pomdp_plan_bench.scoring.harness import ScoreConfig, score
from pomdp_plan_bench.scoring.protocol import Plan, TaskSpec

HERE = Path(__file__).resolve().parent


def current_id(name: str) -> str:
    """The registered id of `name`'s newest version (e.g. "MemoryMaze2D-9x9" -> "MemoryMaze2D-9x9-v2")."""
    ids = [e.id for e in ENTRIES if e.id.rsplit("-v", 1)[0] == name]
    return max(ids, key=lambda i: int(i.rsplit("-v", 1)[1]))


class TrivialClosedLoop:
    """Plays a zero action one step at a time: what the harness and the protocol cost, the agent nothing."""

    replan_every = 1

    def __init__(self, action_space: gym.Space) -> None:
        zero = np.zeros(action_space.shape or (), dtype=action_space.dtype)
        self._plan = Plan(actions=zero[None])  # (1, ...) one action

    def reset(self, seed: int) -> None:
        pass

    def plan(self, context: Context, observation: object, goal: object | None) -> Plan:
        return self._plan


def trivial(task: TaskSpec | None, checkpoint: Path | None, seed: int) -> TrivialClosedLoop:
    """Factory of the trivial agent (`closed_loop_speed:trivial`)."""
    assert task is not None
    return TrivialClosedLoop(task.action_space)


def _run(env_id: str, agent: str, episodes: int, isolate: bool, checkpoint: str | None) -> tuple[int, float]:
    start = time.perf_counter()
    result = score(
        ScoreConfig(
            env_id=env_id, agent=agent, episodes=episodes, isolate=isolate, allow_repeat=True, checkpoint=checkpoint
        )
    )
    wall = time.perf_counter() - start
    return sum(e.steps for e in result.episodes), wall


def row(env_id: str, name: str, agent: str, counts: list[int], checkpoint: str | None = None) -> None:
    rates = {}
    for isolate in (False, True):
        (s1, w1), (s2, w2) = (_run(env_id, agent, n, isolate, checkpoint) for n in counts)
        rates[isolate] = (s2 / w2, (s2 - s1) / (w2 - w1), s2, w2)
    (inp, inp_m, steps, _), (iso, iso_m, _, wall) = rates[False], rates[True]
    print(
        f"{name:<24}{counts[-1]:>9}{steps:>7}{inp:>12.0f}{iso:>12.0f}{inp_m:>12.0f}{iso_m:>12.0f}"
        f"{inp_m / iso_m:>10.2f}{wall:>9.1f}",
        flush=True,
    )


def sb3_checkpoint(env_id: str, folder: Path) -> str:
    """An untrained RecurrentPPO on the maze's flat_float observations, saved as a trained one would be."""
    import gymnasium as gym
    from sb3_contrib import RecurrentPPO

    env = gym.make(env_id, obs_format="flat_float", mode="explore")
    model = RecurrentPPO("MultiInputLstmPolicy", env, seed=0, device="cpu")  # a Dict of two views
    path = folder / "rppo.zip"
    model.save(path)
    env.close()
    return str(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default=current_id("MemoryMaze2D-9x9"))
    parser.add_argument("--episodes", type=int, nargs=2, default=[20, 80], help="the two episode counts")
    parser.add_argument("--skip-sb3", action="store_true")
    parser.add_argument("--smnist", action="store_true", help="also the trivial agent on SMNIST-v0 (1 and 3 episodes)")
    args = parser.parse_args()
    sys.path.insert(0, str(HERE))  # the agent process finds `closed_loop_speed:trivial` on the harness's path
    os.environ.setdefault("POMDP_BENCH_CARDS", tempfile.mkdtemp())  # measure the harness, not the split check
    print(f"{args.env}, load average {os.getloadavg()[0]:.1f}; agent steps/s")
    print(
        f"{'agent':<24}{'episodes':>9}{'steps':>7}{'in-process':>12}{'isolated':>12}"
        f"{'in-proc m.':>12}{'isol. m.':>12}{'ratio m.':>10}{'wall s':>9}"
    )
    score(ScoreConfig(env_id=args.env, agent="random", episodes=5, isolate=False, allow_repeat=True))  # warm-up
    row(args.env, "trivial closed loop", "closed_loop_speed:trivial", args.episodes)
    if args.smnist:  # 784 closed-loop steps an episode, each request carrying the 1,568-pixel context
        row("SMNIST-v0", "trivial, SMNIST-v0", "closed_loop_speed:trivial", [1, 3])
    if not args.skip_sb3:
        with tempfile.TemporaryDirectory() as tmp:
            checkpoint = sb3_checkpoint(args.env, Path(tmp))
            agent = "pomdp_plan_bench.agents.recurrent_policy:sb3_recurrent_ppo"
            row(args.env, "sb3 RecurrentPPO", agent, args.episodes, checkpoint)


if __name__ == "__main__":
    main()
