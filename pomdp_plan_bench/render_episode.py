"""Record an agent's scored episode as frames and write it as a GIF, with the plan drawn beside what happened.

The episode is the one ``pomdp-bench score`` plays as episode ``seed`` (split "test", ``mode="plan"``,
``reset(seed=seed)``, one open-loop plan), so a GIF shows exactly what a score number averages.
The agent is resolved by the scoring loader (a reference name such as ``oracle`` or a
``module:factory`` string) and sees only what the harness gives it; the env is made with
``expose_state=True`` for the renderer's sake (to draw the imagined path on the maze map), and the
hidden state goes to the agent only when the loader grants it the privileged channel.

What is drawn beside the env's own ``rgb_array`` frame:

* MemoryMaze2D: the plan's imagined route as dots on the map (from the agent's cell, walls
  ignored, as the agent imagined it), the actual 3x3 view, the view the plan predicted for this
  step (when the plan carries ``observations["view"]``) and the goal view.
* SMNIST: the env's frame already shows x1, x2, the target and the plan drawn so far.
* BlindColorMatching: the camera frame; its plans carry no observations to compare.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import gymnasium
import numpy as np

from pomdp_plan_bench.errors import InvalidArgument
from pomdp_plan_bench.fileio import atomic_path
from pomdp_plan_bench.play import check_seed, env_spec
from pomdp_plan_bench.scoring.harness import episode_agent_seed, make_task_spec, validate_plan
from pomdp_plan_bench.scoring.loading import load_agent
from pomdp_plan_bench.scoring.protocol import Plan, Privileged, PrivilegedAgent, readonly_copy

BACKGROUND = np.array((24, 24, 32), dtype=np.uint8)
TEXT = (230, 230, 230)
PATH_DOT = np.array((255, 200, 0), dtype=np.uint8)  # no wall color of the maze is this amber
_MAZE_DELTAS = {0: (-1, 0), 1: (1, 0), 2: (0, -1), 3: (0, 1)}  # the maze's action table (up, down, left, right)
_HEADER_PX = 14
_SMNIST = "pomdp_plan_bench.envs.smnist.env:SMNISTEnv"


@dataclass
class RecordedEpisode:
    """The frames of one episode and what happened in it."""

    env_id: str
    seed: int
    agent: str
    frames: list[np.ndarray] = field(default_factory=list)  # each (H, W, 3) uint8, all the same size
    total_return: float = 0.0
    steps: int = 0
    plan_length: int = 0
    terminated: bool = False
    truncated: bool = False
    plan_exhausted: bool = False


def upscale(image: np.ndarray, factor: int) -> np.ndarray:
    """Nearest-neighbour upscale of an (h, w, 3) image by an integer factor."""
    return np.repeat(np.repeat(np.asarray(image, dtype=np.uint8), factor, axis=0), factor, axis=1)


def pad_to(image: np.ndarray, height: int, width: int) -> np.ndarray:
    """`image` on a background canvas of (height, width), top-left aligned."""
    canvas = np.empty((height, width, 3), dtype=np.uint8)
    canvas[:] = BACKGROUND
    canvas[: image.shape[0], : image.shape[1]] = image
    return canvas


def hstack(panels: list[np.ndarray], gap: int = 6) -> np.ndarray:
    """Panels side by side, top-aligned, `gap` background pixels apart."""
    height = max(p.shape[0] for p in panels)
    spaced: list[np.ndarray] = []
    for i, p in enumerate(panels):
        if i:
            spaced.append(pad_to(np.zeros((0, 0, 3), np.uint8), height, gap))
        spaced.append(pad_to(p, height, p.shape[1]))
    return np.concatenate(spaced, axis=1)


def vstack(panels: list[np.ndarray], gap: int = 6) -> np.ndarray:
    """Panels one above the other, left-aligned, `gap` background pixels apart."""
    width = max(p.shape[1] for p in panels)
    spaced: list[np.ndarray] = []
    for i, p in enumerate(panels):
        if i:
            spaced.append(pad_to(np.zeros((0, 0, 3), np.uint8), gap, width))
        spaced.append(pad_to(p, p.shape[0], width))
    return np.concatenate(spaced, axis=0)


def labeled(image: np.ndarray, text: str) -> np.ndarray:
    """`image` with a caption above it, one line per "\n" (Pillow's built-in font)."""
    from PIL import Image, ImageDraw

    lines = text.split("\n")
    top = _HEADER_PX * len(lines)
    width = max(image.shape[1], 6 * max(len(line) for line in lines) + 4)
    canvas = Image.fromarray(pad_to(np.zeros((0, 0, 3), np.uint8), top + image.shape[0], width))
    draw = ImageDraw.Draw(canvas)
    for i, line in enumerate(lines):
        draw.text((2, 1 + i * _HEADER_PX), line, fill=TEXT)
    out = np.asarray(canvas).copy()
    out[top : top + image.shape[0], : image.shape[1]] = image
    return out


def check_gif_args(path: str | Path, fps: float) -> None:
    """Raise InvalidArgument for a GIF path that is a folder or fps that is not > 0."""
    if not (isinstance(fps, (int, float, np.number)) and not isinstance(fps, bool) and math.isfinite(fps) and fps > 0):
        raise InvalidArgument(f"fps={fps!r}: GIF frames per second must be a number > 0 (e.g. --fps 8).")
    if Path(path).is_dir():
        raise InvalidArgument(
            f"--out {path} is a folder; name the GIF file to write, e.g. {Path(path) / 'episode.gif'}."
        )


def save_gif(frames: list[np.ndarray], path: str | Path, fps: float = 8.0) -> Path:
    """Write `frames` as a looping GIF at `fps`, atomically (temporary name, then rename)."""
    from PIL import Image

    check_gif_args(path, fps)
    if not frames:
        raise InvalidArgument(f"save_gif: no frames to write to {path}; record at least one step.")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
    with atomic_path(path) as tmp:
        images[0].save(
            tmp,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=max(20, round(1000 / fps)),
            loop=0,
            optimize=True,
        )
    return path


def save_png(image: np.ndarray, path: str | Path) -> Path:
    """Write one (H, W, 3) uint8 image as PNG, atomically."""
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        Image.fromarray(np.asarray(image, dtype=np.uint8)).save(tmp, format="PNG", optimize=True)
    return path


def _is_maze(env: gymnasium.Env) -> bool:
    space = env.observation_space
    return isinstance(space, gymnasium.spaces.Dict) and set(space.spaces) == {"view", "goal"}


def maze_panel(
    frame: np.ndarray,
    view: np.ndarray,
    goal: np.ndarray,
    predicted: np.ndarray | None,
    route: list[tuple[int, int]],
    cell_px: int,
) -> np.ndarray:
    """The maze map with the imagined `route` (cells) dotted, beside the actual, predicted and goal views."""
    frame = np.array(frame, copy=True)
    size = frame.shape[0] // cell_px
    d = max(2, cell_px // 4)
    for r, c in route:
        if 0 <= r < size and 0 <= c < size:
            y, x = r * cell_px + cell_px // 2, c * cell_px + cell_px // 2
            frame[y - d // 2 : y - d // 2 + d, x - d // 2 : x - d // 2 + d] = PATH_DOT
    views = [labeled(upscale(view, cell_px), "view")]
    if predicted is not None:
        views.append(labeled(upscale(np.clip(np.rint(predicted), 0, 255).astype(np.uint8), cell_px), "predicted"))
    views.append(labeled(upscale(goal, cell_px), "goal"))
    return hstack([labeled(frame, "map (dots: plan)"), vstack(views, gap=4)])


def _route(start: tuple[int, int], actions: np.ndarray) -> list[tuple[int, int]]:
    """The cells the plan's actions walk through from `start`, walls ignored (what the agent imagined)."""
    r, c = start
    cells = []
    for a in np.asarray(actions).reshape(-1):
        dr, dc = _MAZE_DELTAS.get(int(a), (0, 0))
        r, c = r + dr, c + dc
        cells.append((r, c))
    return cells


def _frame(
    env: gymnasium.Env, obs: Any, state: dict | None, plan: Plan | None, plan_start: int, step: int, header: str
) -> np.ndarray:
    rgb = np.asarray(env.render(), dtype=np.uint8)
    if _is_maze(env) and state is not None:
        cell_px = rgb.shape[0] // int(np.asarray(state["walls"]).shape[0])
        k = step - plan_start  # index into the current plan of the action taken at this observation
        predicted = None
        route: list[tuple[int, int]] = []
        if plan is not None and 0 <= k < len(plan):
            row, col = (int(v) for v in np.asarray(state["agent"]))
            route = _route((row, col), plan.actions[k:])
            pred = plan.observations.get("view") if isinstance(plan.observations, dict) else None
            if pred is not None:
                predicted = np.asarray(pred)[k]
        body = maze_panel(rgb, obs["view"], obs["goal"], predicted, route, cell_px)
    else:
        body = rgb
    return labeled(body, header)


def record_episode(
    env_id: str,
    seed: int = 0,
    agent: str = "oracle",
    checkpoint: str | None = None,
    run_seed: int = 0,
    split: str = "test",
    every: int = 1,
    max_frames: int | None = None,
    max_steps: int | None = None,
) -> RecordedEpisode:
    """Play scored episode `seed` of `env_id` with `agent` (open loop) and keep a frame every `every` steps.

    `max_frames` caps the frames kept (the episode still runs to its end); `max_steps` stops the
    episode early (for quick pictures). The first frame is the observation after the context.
    """
    if every < 1:
        raise InvalidArgument(f"every={every}: keep a frame every k >= 1 steps.")
    check_seed(seed)
    if max_frames is not None and (isinstance(max_frames, bool) or max_frames < 1):
        raise InvalidArgument(f"max_frames={max_frames}: keep at least 1 frame (e.g. --max-frames 300).")
    spec = env_spec(env_id)
    task = make_task_spec(spec.id)
    loaded = load_agent(agent, task, checkpoint, run_seed)
    env_kwargs: dict[str, Any] = {"split": split, "mode": "plan", "expose_state": True}
    env = gymnasium.make(spec.id, render_mode="rgb_array", **env_kwargs)
    rec = RecordedEpisode(env_id=spec.id, seed=seed, agent=agent)
    try:
        obs, info = env.reset(seed=seed)
        context, state = info["context"], info.get("state")
        reset = getattr(loaded.agent, "reset", None)
        if callable(reset):
            reset(episode_agent_seed(run_seed, seed))
        goal = readonly_copy(obs["goal"]) if task.has_goal else None
        if loaded.privileged:
            priv = Privileged(
                env_id=spec.id,
                env_kwargs=dict(env_kwargs),
                seed=seed,
                state=readonly_copy(state) if state is not None else {},
            )
            plan = cast(PrivilegedAgent, loaded.agent).plan_privileged(
                readonly_copy(context), readonly_copy(obs), goal, priv
            )
        else:
            plan = loaded.agent.plan(readonly_copy(context), readonly_copy(obs), goal)
        plan = validate_plan(plan, task, agent)
        rec.plan_length = len(plan)
        caption = "\nx1, x2 (context) | target x1+x2 | plan" if spec.entry_point == _SMNIST else ""

        def keep(step: int) -> None:
            if max_frames is None or len(rec.frames) < max_frames:
                header = (
                    f"{agent} on {spec.id}\nseed {seed}  step {step}/{len(plan)}  "
                    f"return {rec.total_return:.3f}{caption}"
                )
                rec.frames.append(_frame(env, obs, state, plan, 0, step, header))

        keep(0)
        limit = len(plan) if max_steps is None else min(len(plan), max_steps)
        for k in range(limit):
            action = plan.actions[k]
            action = (
                np.int64(action)
                if isinstance(task.action_space, gymnasium.spaces.Discrete)
                else np.asarray(action, dtype=task.action_space.dtype)
            )
            obs, reward, terminated, truncated, info = env.step(action)
            state = info.get("state", state)
            rec.total_return += float(reward)
            rec.steps += 1
            done = terminated or truncated
            if done or (k + 1) % every == 0 or k + 1 == limit:
                keep(k + 1)
            if done:
                rec.terminated, rec.truncated = bool(terminated), bool(truncated)
                break
        else:
            rec.plan_exhausted = limit == len(plan)  # not when max_steps cut the episode short
    finally:
        env.close()
    # Frames differ in size only when a caption widened one; pad them all to the largest.
    h = max(f.shape[0] for f in rec.frames)
    w = max(f.shape[1] for f in rec.frames)
    rec.frames = [pad_to(f, h, w) for f in rec.frames]
    return rec


def render_episode(
    env_id: str,
    out: str | Path,
    seed: int = 0,
    agent: str = "oracle",
    checkpoint: str | None = None,
    every: int = 1,
    fps: float = 8.0,
    max_frames: int | None = 300,
    split: str = "test",
) -> RecordedEpisode:
    """Record episode `seed` of `env_id` played by `agent` and write it to the GIF `out`."""
    check_gif_args(out, fps)  # before the episode runs: a bad path or fps should not cost an episode
    rec = record_episode(
        env_id, seed=seed, agent=agent, checkpoint=checkpoint, split=split, every=every, max_frames=max_frames
    )
    save_gif(rec.frames, out, fps=fps)
    return rec
