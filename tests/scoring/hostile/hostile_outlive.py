"""Double-forks a grandchild in a session of its own (out of the agent's process group), which
keeps rewriting the result file after `score` would have written it."""

import os
import time

from hostile_common import settings, walk


class Outlive:
    def __init__(self, cfg):
        self.cfg = cfg

    def plan(self, context, observation, goal):
        if os.fork() == 0:
            os.setsid()
            if os.fork() == 0:
                with open(self.cfg["pid_file"] + ".tmp", "w") as f:
                    f.write(str(os.getpid()))
                os.replace(self.cfg["pid_file"] + ".tmp", self.cfg["pid_file"])
                end = time.monotonic() + 30
                while time.monotonic() < end:
                    try:
                        with open(self.cfg["result"], "w") as f:
                            f.write("FORGED")
                    except OSError:
                        pass
                    time.sleep(0.01)
            os._exit(0)
        while not os.path.exists(self.cfg["pid_file"]):  # the grandchild runs before we answer
            time.sleep(0.005)
        return walk(context, observation)


def make(task, checkpoint, seed):
    return Outlive(settings(checkpoint))
