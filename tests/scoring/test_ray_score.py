"""`score --executor ray`: the same JSON numbers as `--workers 1`, failures recorded per episode, clear errors.

One local Ray (2 CPUs, on loopback) serves the whole module: starting Ray takes seconds.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap

import pytest
from process_tree import RAY_START_TIMEOUT, kill_leaves_nothing, process_table, start_until
from typer.testing import CliRunner

from pomdp_plan_bench.cli import app
from pomdp_plan_bench.errors import ExecutorError
from pomdp_plan_bench.scoring.episodes import episode_agent_seed
from pomdp_plan_bench.scoring.harness import ScoreConfig, score

MAZE = "MemoryMaze2D-9x9-v2"


@pytest.fixture(scope="module")
def ray_session():
    """A local Ray on 127.0.0.1 shared by the module's tests; its address for a second driver."""
    ray = pytest.importorskip("ray")
    if ray.is_initialized():
        ray.shutdown()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, _node_ip_address="127.0.0.1")
    try:
        yield ray.get_runtime_context().gcs_address
    finally:
        ray.shutdown()


def _numbers(result) -> dict:
    """What must not depend on the executor: every number and every episode record."""
    d = result.to_dict()
    return {k: d[k] for k in ("metrics", "episodes", "normalized_score", "failed", "episode_seeds", "replan_every")}


@pytest.mark.parametrize("agent", ["random", "context-oracle"])
def test_ray_gives_the_numbers_of_one_worker(agent, ray_session, no_cards):
    one = score(ScoreConfig(env_id=MAZE, agent=agent, episodes=4, workers=1))
    on_ray = score(ScoreConfig(env_id=MAZE, agent=agent, episodes=4, workers=2, executor="ray"))
    assert _numbers(on_ray) == _numbers(one)
    assert on_ray.failed == 0


FAULTY = """
import os, time
import numpy as np
from pomdp_plan_bench.scoring import Plan

MODES = {modes}  # the per-episode seed decides, so the same episodes fail on any worker

class A:
    def reset(self, seed):
        self.mode = MODES.get(seed, "ok")
    def plan(self, context, observation, goal):
        if self.mode == "raise":
            raise RuntimeError("boom on a Ray worker")
        if self.mode == "hang":
            time.sleep(60)
        if self.mode == "exit":
            os._exit(3)
        return Plan(actions=np.zeros(1, dtype=np.int64))

def make(task, checkpoint, seed):
    return A()
"""


def test_a_failing_agent_fails_its_episodes_under_ray(ray_session, tmp_path, monkeypatch, no_cards):
    modes = {episode_agent_seed(0, i): m for i, m in enumerate(["raise", "hang", "exit"])}
    (tmp_path / "ray_faulty.py").write_text(textwrap.dedent(FAULTY.format(modes=modes)))
    monkeypatch.syspath_prepend(str(tmp_path))  # the Ray tasks find the module where the harness does
    config = ScoreConfig(env_id=MAZE, agent="ray_faulty:make", episodes=4, plan_timeout_s=1.0)
    on_ray = score(ScoreConfig(**{**config.__dict__, "workers": 2, "executor": "ray"}))
    assert [e.status for e in on_ray.episodes] == ["failed", "failed", "failed", "ok"]
    reasons = [e.reason for e in on_ray.episodes]
    assert "boom on a Ray worker" in reasons[0]
    assert "per-plan time limit (1 s)" in reasons[1]
    assert "code 3" in reasons[2]
    assert _numbers(on_ray) == _numbers(score(config))


def test_cli_joins_a_cluster_by_address(ray_session, tmp_path, no_cards):
    out = tmp_path / "ray.json"
    # A second driver process, as on a real cluster: `--address` joins the module's Ray.
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "pomdp_plan_bench.cli",
            "score",
            MAZE,
            "--agent",
            "random",
            "--episodes",
            "3",
            "--workers",
            "2",
            "--executor",
            "ray",
            "--address",
            ray_session,
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env=dict(os.environ),
    )
    assert run.returncode == 0, run.stderr[-2000:]
    one = score(ScoreConfig(env_id=MAZE, agent="random", episodes=3, workers=1)).to_dict()
    data = json.loads(out.read_text())
    assert {k: data[k] for k in ("metrics", "episodes", "normalized_score")} == {
        k: one[k] for k in ("metrics", "episodes", "normalized_score")
    }


@pytest.mark.parametrize(
    "args, message",
    [
        (["--executor", "threads"], "executor='threads': use one of process, ray."),
        (["--address", "127.0.0.1:6379"], "is a Ray cluster address: add --executor ray"),
        (["--executor", "ray", "--address", "127.0.0.1:1"], "no Ray cluster answers at --address 127.0.0.1:1"),
    ],
)
def test_bad_executor_settings_are_one_line_and_exit_2(args, message, no_cards):
    res = CliRunner().invoke(app, ["score", MAZE, "--agent", "random", "--episodes", "1", *args])
    assert res.exit_code == 2
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], res.output


def test_missing_ray_names_the_install_command(monkeypatch, no_cards):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now raises ImportError
    with pytest.raises(ExecutorError, match=r'pip install ray \(in the clone: pip install "\.\[ray\]"\)'):
        score(ScoreConfig(env_id=MAZE, agent="random", episodes=1, executor="ray"))
    res = CliRunner().invoke(app, ["score", MAZE, "--agent", "random", "--episodes", "1", "--executor", "ray"])
    assert res.exit_code == 2 and len(res.output.strip().splitlines()) == 1 and "[ray]" in res.output


SLEEPER = """
import os, time

def make(task, checkpoint, seed):
    class A:
        def plan(self, context, observation, goal):
            open(os.path.join({folder!r}, f"planning.{{os.getpid()}}"), "w").close()
            time.sleep(600)
    return A()
"""


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_killed_ray_score_leaves_no_process_behind(tmp_path, no_cards, request):
    """SIGKILL `score --executor ray` (a local Ray of its own) while its agents plan: nothing it started lives on.

    Measured without the watchdog (ray 2.61): the GCS, the raylet and its monitors died at once, the task
    workers and the agent processes within 3 s, but ray::DashboardAgent and ray::RuntimeEnvAgent lived
    on for 60 s more. With it, every process is gone within a second or so.
    """
    import tempfile

    short = tempfile.mkdtemp(prefix="rk", dir="/tmp")  # Ray's socket paths must fit in 107 bytes
    request.addfinalizer(lambda: shutil.rmtree(short, ignore_errors=True))
    (tmp_path / "ray_sleeper.py").write_text(textwrap.dedent(SLEEPER.format(folder=short)))
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(tmp_path), *(p for p in sys.path if p)]),
        "RAY_TMPDIR": short,
    }  # this run's Ray files apart from any other Ray on the machine
    cmd = [
        sys.executable,
        "-m",
        "pomdp_plan_bench.cli",
        "score",
        MAZE,
        "--agent",
        "ray_sleeper:make",
        "--episodes",
        "2",
        "--workers",
        "2",
        "--executor",
        "ray",
        "--plan-timeout",
        "600",
        "--episode-timeout",
        "900",
    ]
    score_proc = start_until(cmd, env, tmp_path / "score.log", short, "planning.", "the agents' planning")
    kill_leaves_nothing(
        score_proc,
        (
            "gcs_server",
            "raylet",
            "ray::DashboardAgent",
            "ray::RuntimeEnvAgent",
            "ray::_task",
            "pomdp_plan_bench.scoring.agent_process",
            "ray_reaper.py",
        ),
    )


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_finished_ray_score_leaves_no_process_behind(tmp_path, no_cards, request):
    """A run that starts its own local Ray and ends normally takes its Ray and its watchdog with it."""
    import tempfile

    short = tempfile.mkdtemp(prefix="rk", dir="/tmp")
    request.addfinalizer(lambda: shutil.rmtree(short, ignore_errors=True))
    env = {**os.environ, "RAY_TMPDIR": short}
    for _attempt in range(3):  # Ray gives its raylet 30 s to start, which a busy machine can miss
        run = subprocess.run(
            [
                sys.executable,
                "-m",
                "pomdp_plan_bench.cli",
                "score",
                MAZE,
                "--agent",
                "random",
                "--episodes",
                "2",
                "--workers",
                "2",
                "--executor",
                "ray",
            ],
            capture_output=True,
            text=True,
            timeout=600,
            env=env,
        )
        if RAY_START_TIMEOUT not in run.stderr:
            break
    assert run.returncode == 0, run.stderr[-3000:]
    left = {pid: cmd for pid, (_, _, cmd) in process_table().items() if short in cmd or "ray_reaper.py" in cmd}
    assert not left, left
