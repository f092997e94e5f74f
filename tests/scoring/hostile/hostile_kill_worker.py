"""The first agent to plan SIGKILLs the harness worker process that runs it (never the test itself)."""

import os
import signal

from hostile_common import host_pid, settings, walk


class KillWorker:
    def __init__(self, cfg):
        self.cfg = cfg

    def plan(self, context, observation, goal):
        host = host_pid()
        try:
            first = os.open(self.cfg["marker"], os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            first = None
        if first is not None and host != self.cfg["test_pid"]:
            os.kill(host, signal.SIGKILL)
        return walk(context, observation)


def make(task, checkpoint, seed):
    return KillWorker(settings(checkpoint))
