"""Settings for every test: pygame windows (render_mode="human") open on SDL's dummy driver, i.e. nowhere.

`gymnasium.utils.env_checker.check_env` makes an env in each of its declared render modes, "human"
included, so without this the env checks would open windows (or fail where there is no display).
Set SDL_VIDEODRIVER yourself (e.g. x11) to watch them.

The tests folder is also put on sys.path, so that helpers shared by test files of several folders
(`process_tree.py`) import by name under pytest's importlib import mode.
"""

import os
import sys
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
_TESTS = str(Path(__file__).resolve().parent)
if _TESTS not in sys.path:
    sys.path.insert(0, _TESTS)
