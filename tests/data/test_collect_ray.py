"""`collect --executor ray` with a local Ray of its own leaves no process behind, killed or finished.

The watchdog itself, on plain processes, is tests/test_ray_reaper.py; the same check for `score`
is in tests/scoring/test_ray_score.py. Each test here starts a local Ray (seconds to a minute on
a busy machine), so both are slow.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import pytest
from data_fakes import FAKE_CARD
from process_tree import RAY_START_TIMEOUT, kill_leaves_nothing, process_table, start_until

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc"),
]

HERE = Path(__file__).resolve().parent
# A corridor whose episodes never end: each reset leaves a file, so the test knows a shard task runs.
SLOW_ENV = """
import os, time
from data_fakes import FakeCorridorEnv

class SlowCorridorEnv(FakeCorridorEnv):
    def reset(self, *, seed=None, options=None):
        open(os.path.join({folder!r}, f"collecting.{{os.getpid()}}"), "w").close()
        return super().reset(seed=seed, options=options)

    def step(self, action):
        time.sleep(600)
"""
# `pomdp-bench` with the test envs registered, as tests/data/fake_cli.py does for FakeCorridor.
DRIVER = """
import gymnasium
gymnasium.register("FakeCorridor-v0", entry_point="data_fakes:FakeCorridorEnv")
gymnasium.register("SlowCorridor-v0", entry_point="slow_corridor:SlowCorridorEnv")
from pomdp_plan_bench.cli import main
main()
"""


@pytest.fixture
def build(tmp_path, request):
    """(command, env, Ray's temp folder) for `collect NAME --executor ray --workers 2` in a subprocess."""
    short = tempfile.mkdtemp(prefix="rk", dir="/tmp")  # Ray's socket paths must fit in 107 bytes
    request.addfinalizer(lambda: shutil.rmtree(short, ignore_errors=True))
    (tmp_path / "slow_corridor.py").write_text(textwrap.dedent(SLOW_ENV.format(folder=short)))
    (tmp_path / "collect_cli.py").write_text(textwrap.dedent(DRIVER))
    cards = tmp_path / "cards"
    cards.mkdir()
    for name, env_id in (("fake-test", "FakeCorridor-v0"), ("slow-test", "SlowCorridor-v0")):
        card = FAKE_CARD.format(split="test", num_episodes=2, episode_length=30, seed=0, shard_size=1)
        card = card.replace("FakeCorridor-v0", env_id).replace("fakecorridor", name)
        (cards / f"{name}.toml").write_text(card)
    env = {
        **os.environ,
        # The workers import the envs' modules too: Ray's local workers inherit this environment.
        "PYTHONPATH": os.pathsep.join([str(tmp_path), str(HERE), *(p for p in sys.path if p)]),
        "POMDP_BENCH_CARDS": str(cards),
        "MINARI_DATASETS_PATH": str(tmp_path / "minari"),
        "RAY_TMPDIR": short,  # this run's Ray files apart from any other Ray on the machine
    }
    command = [sys.executable, str(tmp_path / "collect_cli.py"), "collect", "--executor", "ray", "--workers", "2"]
    return command, env, short


def test_a_killed_ray_collect_leaves_no_process_behind(build, tmp_path):
    """SIGKILL `collect --executor ray` while its shard tasks run: nothing it started lives on.

    Without the watchdog, ray::DashboardAgent and ray::RuntimeEnvAgent live on for a minute (see
    pomdp_plan_bench/ray_reaper.py); with it, every process is gone within seconds.
    """
    command, env, short = build
    proc = start_until([*command, "slow-test"], env, tmp_path / "collect.log", short, "collecting.", "the shard tasks")
    kill_leaves_nothing(
        proc,
        (
            "gcs_server",
            "raylet",
            "ray::DashboardAgent",
            "ray::RuntimeEnvAgent",
            "ray::_build_shard_bytes",
            "ray_reaper.py",
        ),
    )


def test_a_finished_ray_collect_leaves_no_process_behind(build):
    """A build that starts its own local Ray and ends normally shuts it down and lets its watchdog go."""
    command, env, short = build
    for _attempt in range(3):
        run = subprocess.run([*command, "fake-test"], capture_output=True, text=True, timeout=600, env=env)
        if RAY_START_TIMEOUT not in run.stderr:
            break
    assert run.returncode == 0, run.stderr[-3000:]
    assert "episodes=2" in run.stdout, run.stdout
    left = {pid: cmd for pid, (_, _, cmd) in process_table().items() if short in cmd or "ray_reaper.py" in cmd}
    assert not left, left
