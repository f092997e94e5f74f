"""Terminal play: key handling and drawing without a TTY, a scripted episode, the no-terminal error."""

from __future__ import annotations

import io
import shutil
import subprocess
import sys
import time
from pathlib import Path

import gymnasium
import numpy as np
import pytest

import pomdp_plan_bench  # noqa: F401
from pomdp_plan_bench.errors import InvalidArgument, TerminalRequired
from pomdp_plan_bench.play import DOWN, LEFT, QUIT, RIGHT, UP, color_blocks, draw_frame, key_action, play, tokenize

ENV = "MemoryMaze2D-9x9-v2"


def test_tokenize_keeps_escape_sequences_whole() -> None:
    assert tokenize("w\x1b[Ad\x1bOBq") == ["w", UP, "d", "\x1bOB", "q"]
    assert tokenize("\x1b") == ["\x1b"]  # a lone escape is one (ignored) key


def test_keys_map_to_the_maze_actions() -> None:
    assert [key_action(k) for k in (UP, DOWN, LEFT, RIGHT)] == [0, 1, 2, 3]
    assert [key_action(k) for k in "wsadWSAD"] == [0, 1, 2, 3, 0, 1, 2, 3]
    assert key_action("q") == QUIT and key_action("\x03") == QUIT
    assert key_action("x") is None and key_action("\x1b") is None


def test_color_blocks_use_24_bit_color() -> None:
    image = np.array([[[255, 0, 0], [0, 0, 255]]], dtype=np.uint8)
    (line,) = color_blocks(image, width=2)
    assert "\x1b[48;2;255;0;0m" in line and "\x1b[48;2;0;0;255m" in line and line.endswith("\x1b[0m")
    assert len(color_blocks(image, width=2, height=3)) == 3


def _expected(actions: list[int], seed: int) -> tuple[float, int, dict]:
    env = gymnasium.make(ENV, split="test", expose_state=True)
    obs, info = env.reset(seed=seed)
    total, steps = 0.0, 0
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        total, steps = total + float(r), steps + 1
        if term or trunc:
            break
    return total, steps, obs


def test_scripted_play_matches_stepping_the_env() -> None:
    keys = tokenize("d" + DOWN + "x" + "as" + "q")  # "x" does nothing
    out = io.StringIO()
    result = play(ENV, seed=3, keys=keys, out=out, show_map=True)
    total, steps, obs = _expected([3, 1, 2, 1], seed=3)
    assert (result.total_return, result.steps) == (total, steps)
    text = out.getvalue()
    assert text.rstrip().endswith(f"return {total:.3f} after {steps} steps ({'quit' if result.quit else 'terminated'})")
    # The last screen shows the final view's colors and the map with the agent.
    r, g, b = (int(v) for v in obs["view"][0, 0])
    assert f"\x1b[48;2;{r};{g};{b}m" in text.split("MemoryMaze2D-9x9-v2  seed 3")[-1]
    assert "@@" in text and "GG" in text


def test_q_quits_before_any_step() -> None:
    out = io.StringIO()
    result = play(ENV, seed=0, keys=["q", "d"], out=out)
    assert result.quit and result.steps == 0 and result.total_return == 0.0
    assert "return 0.000 after 0 steps (quit)" in out.getvalue()


def test_draw_frame_needs_state_for_the_map() -> None:
    env = gymnasium.make(ENV)
    obs, _ = env.reset(seed=0)
    assert "view" in draw_frame(obs, "header") and "map" not in draw_frame(obs, "header")
    with pytest.raises(InvalidArgument, match="expose_state"):
        draw_frame(obs, "header", state=None, show_map=True)


def test_play_without_a_terminal_fails_clearly() -> None:
    with pytest.raises(TerminalRequired, match="--keys"):
        play(ENV, seed=0, stdin=io.StringIO(""), out=io.StringIO())
    run = subprocess.run(
        [sys.executable, "-m", "pomdp_plan_bench.cli", "play", ENV],
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 2 and "not one" in run.stderr and "--keys" in run.stderr


def test_play_refuses_non_maze_ids() -> None:
    with pytest.raises(InvalidArgument, match="MemoryMaze2D"):
        play("SMNIST-v0", keys=[], out=io.StringIO())


@pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux is not installed")
def test_interactive_play_in_a_real_terminal(tmp_path: Path) -> None:
    """Drive `pomdp-bench play` through a tmux pane: real TTY, cbreak mode, arrow keys."""
    session = f"ppb-play-{tmp_path.name}"[:60]
    out, done = tmp_path / "out.txt", tmp_path / "done"
    command = (
        f"{sys.executable} -m pomdp_plan_bench.cli play {ENV} --seed 3 --context-delay 0 > {out} 2>&1; touch {done}"
    )
    subprocess.run(["tmux", "new-session", "-d", "-s", session, "-x", "200", "-y", "60", command], check=True)
    try:
        _wait(lambda: out.exists() and "arrows / WASD" in out.read_text())
        for key in ("Right", "Down", "a", "s", "q"):
            if done.exists():  # the episode ended (a wall, the goal): the pane is gone
                break
            subprocess.run(["tmux", "send-keys", "-t", session, key], capture_output=True)
            time.sleep(0.2)  # one key per read, as a person types
        _wait(done.exists)
    finally:
        subprocess.run(["tmux", "kill-session", "-t", session], capture_output=True)
    total, steps, _ = _expected([3, 1, 2, 1], seed=3)
    assert f"return {total:.3f} after {steps} steps" in out.read_text()


def _wait(condition, limit: float = 90.0) -> None:
    deadline = time.monotonic() + limit
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError("the tmux-driven play did not get there in time")
        time.sleep(0.1)
