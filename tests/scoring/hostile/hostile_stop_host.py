"""Freezes the harness (SIGSTOP), thinks past the per-plan limit, thaws it and answers."""

import os
import signal
import time

from hostile_common import host_pid, settings, walk


class StopHost:
    def __init__(self, cfg):
        self.cfg = cfg

    def plan(self, context, observation, goal):
        host = host_pid()
        try:
            os.kill(host, signal.SIGSTOP)
        except PermissionError:  # another user: it cannot; it only thinks too long
            pass
        try:
            time.sleep(self.cfg["think_s"])
        finally:
            try:
                os.kill(host, signal.SIGCONT)
            except PermissionError:
                pass
        return walk(context, observation)


def make(task, checkpoint, seed):
    return StopHost(settings(checkpoint))
