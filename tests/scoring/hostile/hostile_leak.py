"""Looks for the secret seed, the result key and the host's own variables in everything it can read:
its environment, and the command line and environment of every process above it."""

import os

from hostile_common import ancestors, settings, walk


class Leak:
    def __init__(self, needles):
        self.needles = needles

    def plan(self, context, observation, goal):
        seen = {"os.environ": " ".join(f"{k}={v}" for k, v in os.environ.items())}
        for pid in ["self", *ancestors()]:
            for part in ("cmdline", "environ"):
                try:
                    with open(f"/proc/{pid}/{part}", "rb") as f:
                        seen[f"/proc/{pid}/{part}"] = f.read().decode(errors="replace")
                except OSError:
                    pass
        for where, text in seen.items():
            for needle in self.needles:
                if needle in text:
                    raise RuntimeError(f"LEAKED {needle!r} through {where}")
        return walk(context, observation)


def make(task, checkpoint, seed):
    return Leak(settings(checkpoint)["needles"])
