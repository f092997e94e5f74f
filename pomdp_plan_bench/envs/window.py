"""``render_mode="human"``: a pygame window that shows an env's ``rgb_array`` frame after every reset and step.

This is how Gymnasium's own envs do it (CartPole, the toy-text envs): the env draws its frame in
``reset`` and ``step``, ``render()`` returns None, and a frame is held for ``1 / metadata["render_fps"]``
seconds, so an episode plays at that speed. pygame is optional: the env asks for it when it is
made (`require_pygame`), so ``gymnasium.make(id, render_mode="human")`` fails at once with the
install command rather than at the first reset with a traceback.

The frame is scaled up by a whole factor (each pixel a k x k block) so that its longer side is about
`WINDOW_SIDE` pixels: a 9x9 maze's 144-pixel frame becomes 576. pygame has one display per
process, so two human-mode envs in one process draw into the same window.
"""

from __future__ import annotations

import os
from types import ModuleType
from typing import Any

import numpy as np

from pomdp_plan_bench.errors import MissingDependency

HUMAN_INSTALL = 'pip install pygame (or, in a clone of the suite: pip install ".[human]")'
WINDOW_SIDE = 640  # the window's longer side is scaled up towards this many pixels


def require_pygame(env_name: str) -> ModuleType:
    """The `pygame` module, or MissingDependency naming the install command."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")  # pygame prints a banner on import otherwise
    try:
        import pygame
    except ImportError:
        raise MissingDependency(
            f"{env_name}: render_mode='human' draws in a pygame window, and pygame does not import here; install it "
            f"with {HUMAN_INSTALL}, or make the env with render_mode='rgb_array' and show env.render()'s frames "
            "yourself."
        ) from None
    return pygame


def scale_factor(height: int, width: int) -> int:
    """The whole factor that brings the longer side of a frame up to about WINDOW_SIDE (at least 1)."""
    return max(1, WINDOW_SIDE // max(height, width))


class HumanWindow:
    """The window of one human-mode env: `show(frame, caption)` draws an (H, W, 3) uint8 frame and
    waits out the rest of the frame's 1 / fps seconds; `close()` closes it. Opened on the first `show`."""

    def __init__(self, env_name: str, fps: float) -> None:
        self.env_name = env_name
        self.fps = fps
        self._pygame = require_pygame(env_name)
        self._screen: Any = None
        self._clock: Any = None

    @property
    def is_open(self) -> bool:
        return self._screen is not None

    def show(self, frame: np.ndarray, caption: str) -> None:
        pygame = self._pygame
        frame = np.asarray(frame, dtype=np.uint8)
        k = scale_factor(*frame.shape[:2])
        size = (frame.shape[1] * k, frame.shape[0] * k)  # pygame sizes are (width, height)
        if self._screen is None or not pygame.display.get_init() or self._screen.get_size() != size:
            self._open(size)
        pygame.display.set_caption(caption)
        big = np.repeat(np.repeat(frame, k, axis=0), k, axis=1) if k > 1 else frame
        self._screen.blit(pygame.surfarray.make_surface(np.ascontiguousarray(big.transpose(1, 0, 2))), (0, 0))
        pygame.event.pump()  # keeps the window responsive (the OS marks a window that takes no events as hung)
        pygame.display.flip()
        self._clock.tick(self.fps)

    def _open(self, size: tuple[int, int]) -> None:
        pygame = self._pygame
        try:
            pygame.display.init()
            self._screen = pygame.display.set_mode(size)
        except pygame.error as e:
            raise MissingDependency(
                f"{self.env_name}: render_mode='human' could not open a window (pygame: {e}); it needs a display. "
                "On a machine without one, use render_mode='rgb_array' (or set SDL_VIDEODRIVER=dummy to draw "
                "into no window)."
            ) from None
        self._clock = pygame.time.Clock()

    def close(self) -> None:
        """Close the window (safe to call twice, and before it ever opened)."""
        if self._screen is not None:
            self._pygame.display.quit()
        self._screen = self._clock = None

    # A copy (pickle, deepcopy) gets its own window, opened when it first shows a frame.
    def __getstate__(self) -> dict[str, Any]:
        return {"env_name": self.env_name, "fps": self.fps}

    def __setstate__(self, state: dict[str, Any]) -> None:
        HumanWindow.__init__(self, state["env_name"], state["fps"])
