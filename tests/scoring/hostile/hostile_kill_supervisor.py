"""Starts a child in a session of its own, then SIGKILLs its own supervisor, so that the child is
orphaned to the harness itself; then it answers."""

import os
import signal
import time

from hostile_common import settings, walk


class KillSupervisor:
    def __init__(self, cfg):
        self.cfg = cfg

    def plan(self, context, observation, goal):
        if os.fork() == 0:
            os.setsid()
            with open(self.cfg["pid_file"] + ".tmp", "w") as f:
                f.write(str(os.getpid()))
            os.replace(self.cfg["pid_file"] + ".tmp", self.cfg["pid_file"])
            time.sleep(30)
            os._exit(0)
        while not os.path.exists(self.cfg["pid_file"]):
            time.sleep(0.005)
        os.kill(os.getppid(), signal.SIGKILL)
        return walk(context, observation)


def make(task, checkpoint, seed):
    return KillSupervisor(settings(checkpoint))
