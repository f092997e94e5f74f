"""Settings for every test: pygame windows (render_mode="human") open on SDL's dummy driver, i.e. nowhere.

`gymnasium.utils.env_checker.check_env` makes an env in each of its declared render modes, "human"
included, so without this the env checks would open windows (or fail where there is no display).
Set SDL_VIDEODRIVER yourself (e.g. x11) to watch them.
"""

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
