"""Starts a grandchild in a session of its own, then hangs in plan(); both write their pids."""

import os
import time

from hostile_common import settings


class Hang:
    def __init__(self, cfg):
        self.cfg = cfg

    def plan(self, context, observation, goal):
        if os.fork() == 0:
            os.setsid()
            if os.fork() == 0:
                with open(self.cfg["pid_file"] + ".tmp", "w") as f:
                    f.write(f"{os.getppid()} {os.getpid()}")
                os.replace(self.cfg["pid_file"] + ".tmp", self.cfg["pid_file"])
                time.sleep(60)
            os._exit(0)
        time.sleep(60)


def make(task, checkpoint, seed):
    return Hang(settings(checkpoint))
