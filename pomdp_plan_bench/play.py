"""Play a MemoryMaze2D episode yourself in the terminal: ``pomdp-bench play MemoryMaze2D-9x9-v2 --seed 3``.

You see what an agent sees, the 3x3 view and the goal view, drawn as colored blocks (ANSI 24-bit
color), and move with the arrow keys or WASD; q quits. ``--show-map`` also draws the whole map
(what the agent never sees). In ``mode="plan"`` (the scored task) the expert's burn-in context is
replayed first, so you start as an agent does: after the context, at the cell where it ended.

The parts are testable without a terminal: `tokenize` splits a key string into keys,
`key_action` maps a key to an action, `draw_frame` returns the text of one screen and
`play` takes any key iterator (``--keys`` feeds a scripted sequence).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from typing import Any, TextIO

import gymnasium
import numpy as np

from pomdp_plan_bench.errors import InvalidArgument, TerminalRequired

UP, DOWN, LEFT, RIGHT = "\x1b[A", "\x1b[B", "\x1b[D", "\x1b[C"
QUIT = "q"
# Action numbers of the maze's action table (MemoryMaze2DEnv): 0 up, 1 down, 2 left, 3 right.
KEY_ACTIONS: dict[str, int] = {
    UP: 0,
    DOWN: 1,
    LEFT: 2,
    RIGHT: 3,
    "\x1bOA": 0,
    "\x1bOB": 1,
    "\x1bOD": 2,
    "\x1bOC": 3,  # arrows in the terminal's "application" mode
    "w": 0,
    "s": 1,
    "a": 2,
    "d": 3,
    "W": 0,
    "S": 1,
    "A": 2,
    "D": 3,
}
_RESET = "\x1b[0m"
_CLEAR = "\x1b[H\x1b[2J"
_HELP = "arrows / WASD move, q quits"


@dataclass(frozen=True)
class PlayResult:
    """How a played episode ended."""

    total_return: float
    steps: int
    terminated: bool
    truncated: bool
    quit: bool  # the player pressed q (or the scripted keys ran out) before the episode ended


def tokenize(keys: str) -> list[str]:
    """Split raw terminal input into keys: an escape sequence (an arrow) is one key, any other character one."""
    out: list[str] = []
    i = 0
    while i < len(keys):
        if keys[i] == "\x1b" and i + 2 < len(keys) and keys[i + 1] in "[O":
            out.append(keys[i : i + 3])
            i += 3
        else:
            out.append(keys[i])
            i += 1
    return out


def key_action(key: str) -> int | str | None:
    """The maze action of `key`, QUIT for q / Q / Ctrl-C / Ctrl-D, or None for a key that does nothing."""
    if key in KEY_ACTIONS:
        return KEY_ACTIONS[key]
    if key in ("q", "Q", "\x03", "\x04"):
        return QUIT
    return None


def color_blocks(image: np.ndarray, width: int = 2, height: int = 1, marks: dict | None = None) -> list[str]:
    """An (h, w, 3) uint8 image as terminal lines: each pixel a `width` x `height` block of its 24-bit color.

    `marks` maps (row, col) to a `width`-character text drawn in white on that pixel's block.
    """
    marks = marks or {}
    lines = []
    for r, row in enumerate(np.asarray(image, dtype=np.uint8)):
        for sub in range(height):
            cells = []
            for c, (red, green, blue) in enumerate(row.tolist()):
                text = marks.get((r, c), " " * width) if sub == height // 2 else " " * width
                cells.append(f"\x1b[48;2;{red};{green};{blue}m\x1b[38;2;255;255;255m{text:<{width}.{width}}")
            lines.append("".join(cells) + _RESET)
    return lines


def _beside(left: list[str], right: list[str], left_width: int, gap: int = 4) -> list[str]:
    # The ANSI codes have no width on screen, so pad by the visible width, not len().
    n = max(len(left), len(right))
    left = left + [" " * left_width] * (n - len(left))
    right = right + [""] * (n - len(right))
    return [f"{a}{' ' * gap}{b}" for a, b in zip(left, right)]


def draw_frame(observation: dict, header: str, state: dict | None = None, show_map: bool = False) -> str:
    """The text of one screen: a header, the view and the goal as blocks, and the map if `show_map`."""
    view, goal = np.asarray(observation["view"]), np.asarray(observation["goal"])
    v = view.shape[0]
    big_w, big_h = 6, 3
    centre = {(v // 2, v // 2): " you  "}
    lines = [header, "", f"{'view':<{v * big_w}}    goal"]
    lines += _beside(color_blocks(view, big_w, big_h, centre), color_blocks(goal, big_w, big_h), v * big_w)
    if show_map:
        if state is None:
            raise InvalidArgument(
                "draw_frame: show_map=True needs the hidden state (make the env with expose_state=True)."
            )
        agent = tuple(int(x) for x in np.asarray(state["agent"]))
        target = tuple(int(x) for x in np.asarray(state["goal"]))
        lines += ["", "map (@ you, G goal)"]
        lines += color_blocks(np.asarray(state["colors"]), 2, 1, {target: "GG", agent: "@@"})
    lines += ["", _HELP]
    return "\n".join(lines) + "\n"


@contextmanager
def _cbreak(fd: int) -> Iterator[None]:
    """The terminal in cbreak mode (keys arrive one by one, no echo), restored afterwards."""
    import termios
    import tty

    saved = termios.tcgetattr(fd)
    try:
        tty.setcbreak(fd)
        yield
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)


def terminal_keys(fd: int) -> Iterator[str]:
    """Keys typed on the terminal `fd` (which must be in cbreak mode); an arrow arrives as one read."""
    while True:
        chunk = os.read(fd, 16).decode("utf-8", errors="ignore")
        if not chunk:
            return
        yield from tokenize(chunk)


def check_seed(seed: object) -> int:
    """Return `seed` if it is an int >= 0 (what `env.reset(seed=...)` takes), else raise InvalidArgument."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidArgument(f"seed={seed!r}: an episode seed is an int >= 0 (episode i of `score` is seed i).")
    return int(seed)


def env_spec(env_id: str) -> gymnasium.envs.registration.EnvSpec:
    """The spec of a registered env id, or InvalidArgument naming `pomdp-bench list`."""
    try:
        return gymnasium.spec(env_id)
    except gymnasium.error.Error as e:
        raise InvalidArgument(
            f"{env_id!r} is not a registered env id ({e}); `pomdp-bench list` prints them, e.g. MemoryMaze2D-9x9-v2."
        ) from None


def play(
    env_id: str,
    seed: int = 0,
    keys: Iterable[str] | None = None,
    show_map: bool = False,
    mode: str = "plan",
    split: str = "test",
    out: TextIO | None = None,
    stdin: TextIO | None = None,
    context_delay: float | None = None,
) -> PlayResult:
    """Play one episode of the maze `env_id` with keys from `keys` (tokens) or, if None, the terminal.

    `context_delay` is the seconds each burn-in step is shown for in plan mode (default 0.03 on a
    terminal, 0, i.e. not replayed, with scripted keys).
    """
    check_seed(seed)
    env_spec(env_id)
    if context_delay is not None and not context_delay >= 0:
        raise InvalidArgument(
            f"context_delay={context_delay!r}: seconds per burn-in step must be >= 0 (0 skips the replay)."
        )
    out = sys.stdout if out is None else out
    stdin = sys.stdin if stdin is None else stdin
    interactive = keys is None
    if interactive and not _isatty(stdin):
        raise TerminalRequired(
            "pomdp-bench play reads the arrow keys from a terminal, but stdin is not one (a pipe or a file); "
            "run it in a terminal, or pass a scripted key sequence, e.g. --keys wwdds."
        )
    env = gymnasium.make(env_id, mode=mode, split=split, expose_state=True)
    space = env.observation_space
    if not (isinstance(space, gymnasium.spaces.Dict) and set(space.spaces) == {"view", "goal"}):
        env.close()
        raise InvalidArgument(
            f"play: {env_id!r} is not a MemoryMaze2D id; play supports the mazes "
            f"(e.g. MemoryMaze2D-9x9-v2), whose views can be drawn as blocks."
        )
    clear = _CLEAR if interactive else ""
    delay = (0.03 if interactive else 0.0) if context_delay is None else context_delay
    try:
        obs, info = env.reset(seed=seed)
        state = info.get("state")
        horizon = getattr(getattr(env.unwrapped, "params", None), "horizon", None)
        if "context" in info and delay > 0:
            _replay_context(info["context"], out, delay, clear)
        total, steps, terminated, truncated = 0.0, 0, False, False

        def screen(note: str = "") -> None:
            budget = f"/{horizon}" if horizon and mode == "plan" else ""
            header = f"{env_id}  seed {seed}  step {steps}{budget}  return {total:.3f}{note}"
            out.write(clear + draw_frame(obs, header, state, show_map))
            out.flush()

        screen()
        quit_ = True
        with _cbreak(stdin.fileno()) if interactive else nullcontext():
            source = terminal_keys(stdin.fileno()) if interactive else iter(keys or ())
            try:
                for key in source:
                    action = key_action(key)
                    if action == QUIT:
                        break
                    if action is None:
                        continue
                    obs, reward, terminated, truncated, info = env.step(action)
                    state = info.get("state", state)
                    total += float(reward)
                    steps += 1
                    if terminated or truncated:
                        quit_ = False
                        screen(
                            "  (goal reached)"
                            if reward == 1.0
                            else "  (walked into a wall)"
                            if terminated
                            else "  (out of steps)"
                        )
                        break
                    screen()
            except KeyboardInterrupt:  # Ctrl-C (cbreak mode keeps signals) quits like q
                pass
        result = PlayResult(total_return=total, steps=steps, terminated=terminated, truncated=truncated, quit=quit_)
    finally:
        env.close()
    how = "quit" if result.quit else "terminated" if result.terminated else "truncated"
    out.write(f"return {result.total_return:.3f} after {result.steps} steps ({how})\n")
    out.flush()
    return result


def _replay_context(context: Any, out: TextIO, delay: float, clear: str) -> None:
    """Show the burn-in views one after the other, as the agent saw them."""
    views, goals = np.asarray(context.observations["view"]), np.asarray(context.observations["goal"])
    for t in range(len(views)):
        header = f"context (the expert's burn-in) {t + 1}/{len(views)}: remember the maze"
        out.write(clear + draw_frame({"view": views[t], "goal": goals[t]}, header))
        out.flush()
        time.sleep(delay)


def _isatty(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False
