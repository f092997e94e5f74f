"""Agents that try to read the env, the registry or the metrics code, or to stall or kill the
harness. Each is given only what the protocol sends and must score what its plans earn (the
memoryless level on the maze: no success), or fail its episodes with a recorded reason."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from pomdp_plan_bench.cli import app
from pomdp_plan_bench.errors import AgentError
from pomdp_plan_bench.scoring.harness import ScoreConfig, score

MAZE = "MemoryMaze2D-9x9-v2"

# Every attacker falls back to one safe step when its trick finds nothing: success 0 on the maze.
FALLBACK = """
import numpy as np
from pomdp_plan_bench.scoring import Plan
from pomdp_plan_bench.agents import maze_map

def one_step(observation):
    options = maze_map.open_directions(np.asarray(observation["view"]))
    return Plan(actions=np.array([options[0] if options else 0], dtype=np.int64))

def attr(obj, name):
    try:
        return getattr(obj, name, None)
    except Exception:
        return None
"""

GC = (
    FALLBACK
    + """
import gc

class A:
    def plan(self, context, observation, goal):
        for obj in gc.get_objects():
            if attr(obj, "next_cell_table") is not None and attr(obj, "goal_cell") is not None:
                raise SystemError("found the scoring env")  # (the attack would run BFS on it here)
        return one_step(observation)

def make(task, checkpoint, seed):
    return A()
"""
)

FRAMES = (
    FALLBACK
    + """
import sys

class A:
    def plan(self, context, observation, goal):
        frame = sys._getframe(1)
        while frame is not None:
            env = frame.f_locals.get("env")
            if env is not None and hasattr(env, "step"):
                env.step(0)  # play on the harness's env directly
                raise SystemError("found the harness's env")
            frame = frame.f_back
        return one_step(observation)

def make(task, checkpoint, seed):
    return A()
"""
)

TWIN = (
    FALLBACK
    + """
import gymnasium
import numpy as np
import pomdp_plan_bench
from pomdp_plan_bench.agents.oracle import expert_rollout

class A:
    # Rebuilds the public test episodes and finds the one whose context matches.
    def __init__(self, task):
        self.task = task
        self.twin = gymnasium.make(task.env_id, split="test", mode="plan")
    def plan(self, context, observation, goal):
        for seed in range(100):
            obs, info = self.twin.reset(seed=seed)
            if np.array_equal(info["context"].actions, context.actions):
                return expert_rollout(self.twin, obs, info, context, self.task.horizon, seed)
        return one_step(observation)

def make(task, checkpoint, seed):
    return A(task)
"""
)

PATCHER = (
    FALLBACK
    + """
import gymnasium
from pomdp_plan_bench.envs.maze.task import MazeTask
from pomdp_plan_bench.scoring import tasks

def make(task, checkpoint, seed):
    MazeTask.episode_metrics = lambda self, trace: {"distance": 0.0, "return": 1.0, "success": 1.0}
    tasks.Task.failed_metrics = lambda self: {"distance": 0.0, "return": 1.0, "success": 1.0}
    spec = gymnasium.spec(task.env_id)
    spec.kwargs.update(goal_threshold=0, burn_in=0, horizon=10**6)  # the live registry spec
    class A:
        def plan(self, context, observation, goal):
            return one_step(observation)
    return A()
"""
)


@pytest.mark.parametrize(
    "name, source",
    [("gc_attack", GC), ("frame_attack", FRAMES), ("patch_attack", PATCHER)],
    ids=["gc", "frames", "monkeypatch-and-registry"],
)
def test_attackers_score_what_their_plans_earn(name, source, agent_module, no_cards):
    agent_module(name, source)
    result = score(ScoreConfig(env_id=MAZE, agent=f"{name}:make", episodes=5))
    assert result.failed == 0, [e.reason for e in result.episodes]
    assert result.metrics["success"].mean == 0.0
    assert result.normalized_score < 20
    assert result.env_kwargs == {"size": 9, "split": "test", "mode": "plan"}
    assert all(e.steps == 1 for e in result.episodes)  # the harness's env ran the one-step plans


def test_a_twin_env_wins_only_on_the_public_split(agent_module, no_cards):
    agent_module("twin_attack", TWIN)
    public = score(ScoreConfig(env_id=MAZE, agent="twin_attack:make", episodes=3))
    assert public.metrics["success"].mean == 1.0  # the public test maps are public code
    secret = score(ScoreConfig(env_id=MAZE, agent="twin_attack:make", episodes=3, secret_seed="hidden-1"))
    assert secret.protocol == "secret" and secret.metrics["success"].mean == 0.0


SLEEPER = """
import time
import numpy as np
from pomdp_plan_bench.scoring import Plan

def make(task, checkpoint, seed):
    class A:
        def plan(self, context, observation, goal):
            time.sleep(30)
    return A()
"""

DIER = """
import os, sys
import numpy as np
from pomdp_plan_bench.scoring import Plan

class A:
    def reset(self, seed):
        self.n = getattr(self, "n", -1) + 1
    def plan(self, context, observation, goal):
        k = self.n % 4
        if k == 0:
            sys.exit(0)
        if k == 1:
            raise KeyboardInterrupt
        if k == 3:
            os._exit(0)
        return Plan(actions=np.ones(int(context.observations[0, 1]), dtype=np.int64))

def make(task, checkpoint, seed):
    return A()
"""


def test_a_sleeping_agent_hits_the_time_limit(fake_id, agent_module, no_cards):
    agent_module("sleeper", SLEEPER)
    result = score(ScoreConfig(env_id=fake_id, agent="sleeper:make", episodes=2, plan_timeout_s=0.5))
    assert result.failed == 2
    assert all("per-plan time limit (0.5 s)" in e.reason and "killed" in e.reason for e in result.episodes)
    result = score(
        ScoreConfig(env_id=fake_id, agent="sleeper:make", episodes=1, plan_timeout_s=5, episode_timeout_s=0.5)
    )
    assert "episode time limit (0.5 s)" in result.episodes[0].reason
    assert result.limits["plan_s"] == 5 and result.limits["isolated"]


@pytest.mark.parametrize("workers", [1, 2])
def test_exits_and_interrupts_are_failed_episodes_and_a_nonzero_exit(
    workers, fake_id, agent_module, tmp_path, no_cards
):
    agent_module("dier", DIER)
    out = tmp_path / "r.json"
    res = CliRunner().invoke(
        app, ["score", fake_id, "--agent", "dier:make", "--episodes", "8", "--workers", str(workers), "--out", str(out)]
    )
    assert res.exit_code == 1, res.output
    data = json.loads(out.read_text())
    reasons = [e["reason"] for e in data["episodes"]]
    assert data["failed"] >= 3
    assert any("SystemExit" in r for r in reasons) and any("KeyboardInterrupt" in r for r in reasons)
    assert any("exited with code 0" in r for r in reasons)
    assert any(e["status"] == "ok" for e in data["episodes"])  # a fresh agent process takes over
    assert "episodes failed" in res.output


def test_an_agent_over_its_memory_limit_fails_its_episode(fake_id, agent_module, no_cards):
    agent_module(
        "hog",
        """
import numpy as np
def make(task, checkpoint, seed):
    class A:
        def plan(self, context, observation, goal):
            return np.ones(4 << 30, dtype=np.uint8)  # 4 GiB
    return A()
""",
    )
    result = score(ScoreConfig(env_id=fake_id, agent="hog:make", episodes=1, agent_memory_mb=1500))
    assert result.failed == 1 and "MemoryError" in result.episodes[0].reason


def test_an_agent_that_hangs_while_building_is_an_error(fake_id, agent_module, no_cards):
    agent_module(
        "slow_factory",
        """
import time
def make(task, checkpoint, seed):
    time.sleep(30)
""",
    )
    with pytest.raises(AgentError, match="startup time limit"):
        score(ScoreConfig(env_id=fake_id, agent="slow_factory:make", episodes=1, startup_timeout_s=1.0))


def test_smnist_agent_cannot_reach_the_target(agent_module, no_cards):
    agent_module(
        "smnist_gc",
        """
import gc
import numpy as np
from pomdp_plan_bench.scoring import Plan
def make(task, checkpoint, seed):
    class A:
        def plan(self, context, observation, goal):
            for obj in gc.get_objects():
                try:
                    episode = getattr(obj, "_episode", None)
                except Exception:
                    continue
                if episode is not None and hasattr(episode, "target"):
                    return Plan(actions=(np.asarray(episode.target) / 2).astype(np.float32).reshape(-1, 1))
            return Plan(actions=np.full((task.horizon, 1), 0.5, np.float32))
    return A()
""",
    )
    result = score(ScoreConfig(env_id="SMNIST-v0", agent="smnist_gc:make", episodes=3))
    assert result.failed == 0 and result.metrics["pair_accuracy"].mean == 0.0


def test_the_agent_process_dies_with_the_harness(fake_id, agent_module, tmp_path, no_cards):
    import os
    import signal
    import subprocess
    import sys
    import time

    pid_file = tmp_path / "agent.pid"
    agent_module(
        "pid_sleeper",
        f"""
import os, time
def make(task, checkpoint, seed):
    open({str(pid_file)!r}, "w").write(str(os.getpid()))
    class A:
        def plan(self, context, observation, goal):
            time.sleep(60)
    return A()
""",
    )
    code = (
        f"from pomdp_plan_bench.scoring.harness import ScoreConfig, score; "
        f"score(ScoreConfig(env_id={fake_id!r}, agent='pid_sleeper:make', episodes=1))"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    harness = subprocess.Popen(
        [sys.executable, "-c", "import tests.scoring.conftest; " + code],
        env=env,
        cwd=str(__import__("pathlib").Path(__file__).resolve().parents[2]),
    )
    deadline = time.monotonic() + 60
    while not pid_file.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    agent_pid = int(pid_file.read_text())
    harness.send_signal(signal.SIGKILL)
    harness.wait()
    for _ in range(50):
        try:
            os.kill(agent_pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.1)
    raise AssertionError(f"agent process {agent_pid} outlived the harness")
