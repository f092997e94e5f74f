"""`pomdp-bench render`: the recorded episode is the scored one, the plan is drawn, the GIF is valid."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import pomdp_plan_bench  # noqa: F401
from pomdp_plan_bench.errors import AgentError, InvalidArgument
from pomdp_plan_bench.render_episode import record_episode, render_episode, save_gif
from pomdp_plan_bench.scoring.harness import ScoreConfig, score

MAZE = "MemoryMaze2D-9x9-v2"


@pytest.mark.parametrize("agent", ["random", "memoryless"])
def test_recorded_return_is_the_scored_return(agent: str) -> None:
    result = score(ScoreConfig(env_id=MAZE, agent=agent, episodes=3, seed=0))
    for record in result.episodes:
        rec = record_episode(MAZE, seed=record.seed, agent=agent)
        assert rec.steps == record.steps
        if not rec.plan_exhausted:  # when the plan runs out, the harness (not the env) scores eq. 12
            assert rec.total_return == pytest.approx(record.metrics["return"])


def test_frames_show_the_predicted_view_when_the_plan_has_one() -> None:
    oracle = record_episode(MAZE, seed=1, agent="oracle")  # its plan carries the views it will see
    random = record_episode(MAZE, seed=1, agent="random")  # actions only
    assert oracle.terminated and oracle.total_return == 1.0
    assert len(oracle.frames) == oracle.steps + 1
    assert len({f.shape for f in oracle.frames}) == 1 and oracle.frames[0].dtype == np.uint8
    # One more 3x3 panel (the predicted view) under the view and the goal.
    assert oracle.frames[0].shape[0] > random.frames[0].shape[0]


def test_every_and_max_frames() -> None:
    rec = record_episode("SMNIST-v0", seed=0, agent="oracle", every=100)
    assert rec.steps == 784 and len(rec.frames) == 1 + 7 + 1  # step 0, every 100th, the last
    capped = record_episode("SMNIST-v0", seed=0, agent="oracle", every=100, max_frames=3)
    assert len(capped.frames) == 3 and capped.steps == 784
    with pytest.raises(InvalidArgument, match="every"):
        record_episode("SMNIST-v0", every=0)


def test_any_agent_string_through_the_scoring_loader(tmp_path: Path, monkeypatch) -> None:
    (tmp_path / "my_planner.py").write_text(
        textwrap.dedent("""
        import numpy as np
        from pomdp_plan_bench.scoring.protocol import Plan

        class Right:
            def plan(self, context, observation, goal):
                return Plan(actions=np.full(5, 3, dtype=np.int64))

        def make(task, checkpoint, seed):
            return Right()
    """)
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    rec = record_episode(MAZE, seed=0, agent="my_planner:make")
    assert rec.plan_length == 5 and rec.steps <= 5
    with pytest.raises(AgentError):
        record_episode(MAZE, seed=0, agent="no_such_module:make")


def test_gif_is_written_atomically(tmp_path: Path) -> None:
    from PIL import Image

    out = tmp_path / "sub" / "ep.gif"
    rec = render_episode(MAZE, out, seed=1, agent="oracle", fps=4)
    with Image.open(out) as im:
        assert im.format == "GIF" and im.n_frames == len(rec.frames)
    assert [p.name for p in out.parent.iterdir()] == ["ep.gif"]  # no temporary file left
    with pytest.raises(InvalidArgument, match="no frames"):
        save_gif([], tmp_path / "empty.gif")


def test_render_command(tmp_path: Path) -> None:
    out = tmp_path / "smnist.gif"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "pomdp_plan_bench.cli",
            "render",
            "SMNIST-v0",
            "--seed",
            "2",
            "--agent",
            "oracle",
            "--every",
            "392",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    assert out.is_file() and "3 frames, 784 steps" in run.stdout
