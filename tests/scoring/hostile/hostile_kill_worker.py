"""The first agent to plan in a harness worker process SIGKILLs that worker (never the test itself)."""

import os
import signal

from hostile_common import host_pid, settings, walk


class KillWorker:
    def __init__(self, cfg):
        self.cfg = cfg

    def plan(self, context, observation, goal):
        host = host_pid()
        if host == self.cfg["test_pid"]:  # the harness itself plays the first chunk: not a worker
            return walk(context, observation)
        try:
            first = os.open(self.cfg["marker"], os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            first = None
        if first is not None:
            os.kill(host, signal.SIGKILL)
        return walk(context, observation)


def make(task, checkpoint, seed):
    return KillWorker(settings(checkpoint))
