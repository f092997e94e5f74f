"""The watchdog of a local Ray that a command starts (`collect` or `score` with `--executor ray`):
``python -I ray_reaper.py PID [SPARE,...]``.

When the command's process (the driver) dies however it dies (SIGKILL included), Ray stops most
of what it started by itself: the GCS and the raylet die with their driver at once, the task
workers (and, through PR_SET_PDEATHSIG, the agent processes of `score`) within seconds. Two
processes live on for about a minute: ``ray::DashboardAgent`` and ``ray::RuntimeEnvAgent`` see the
raylet die, then spend 60 s trying to tell the GCS, which is gone
(``ray._private.utils.publish_error_to_driver``, a fixed 60 s timeout), before they exit.

The driver (PID) starts this watchdog just before ``ray.init``, naming the children it already
has (SPARE: not Ray's). Every half second the watchdog notes PID's other children (Ray's: the
GCS, the raylet, its monitors) and all their descendants (the agents, the workers, the processes
those start), each by pid and start time. Its stdin is a pipe whose only writer is PID: a clean
run writes ``stop`` after ``ray.shutdown()`` and the watchdog just exits; if the pipe closes
without it, PID is gone (or, after a failed ``ray.init``, wants the remains gone), and the
watchdog SIGKILLs every noted process that still runs (and any child they started meanwhile)
until none is left. A process's identity is its pid and its start time, so a reused pid is never
hit. Linux only (it reads ``/proc``); it imports only the standard library and runs with ``-I``.
The driver's side is `pomdp_plan_bench.ray_session.LocalRayReaper`.
"""

from __future__ import annotations

import os
import select
import signal
import sys
import time

POLL_S = 0.5  # how often the watchdog notes the processes of the local Ray
SWEEP_S = 15.0  # the most time it spends killing them


def processes() -> dict[int, tuple[int, int]]:
    """pid -> (parent pid, start time in clock ticks) of every process now."""
    table = {}
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat", "rb") as f:
                stat = f.read()
        except OSError:  # it just ended
            continue
        fields = stat[stat.rindex(b")") + 2 :].split()  # after "pid (comm) ": state, ppid, ...
        if fields[0] != b"Z":  # a zombie is dead already
            table[int(name)] = (int(fields[1]), int(fields[19]))
    return table


def descendants(roots: set[int], table: dict[int, tuple[int, int]]) -> set[int]:
    """`roots` (those alive in `table`) and every process below them."""
    children: dict[int, list[int]] = {}
    for pid, (ppid, _) in table.items():
        children.setdefault(ppid, []).append(pid)
    found, todo = set(), [p for p in roots if p in table]
    while todo:
        pid = todo.pop()
        if pid not in found:
            found.add(pid)
            todo.extend(children.get(pid, ()))
    return found


def children(parent: int, table: dict[int, tuple[int, int]] | None = None) -> set[int]:
    """The pids of `parent`'s children."""
    table = processes() if table is None else table
    return {pid for pid, (ppid, _) in table.items() if ppid == parent}


class Watch:
    """The children of a parent but `spare`, and their descendants, as (pid, start time)."""

    def __init__(self, parent: int, spare: set[int]) -> None:
        self.parent, self.me = parent, os.getpid()
        self.spare = spare | {self.me}
        self.noted: dict[int, int] = {}

    def note(self, table: dict[int, tuple[int, int]] | None = None) -> None:
        table = processes() if table is None else table
        roots = children(self.parent, table) - self.spare
        for pid in descendants(roots | set(self.noted), table) - {self.me, self.parent}:
            self.noted.setdefault(pid, table[pid][1])

    def sweep(self, deadline_s: float = SWEEP_S) -> set[int]:
        """SIGKILL every noted process still running (noting their new children too) until none is left."""
        killed: set[int] = set()
        end = time.monotonic() + deadline_s
        while time.monotonic() < end:
            table = processes()
            live = {pid for pid, start in self.noted.items() if table.get(pid, (0, -1))[1] == start}
            for pid in descendants(live, table) - live - {self.me}:  # started since the last note
                self.noted.setdefault(pid, table[pid][1])
                live.add(pid)
            if not live:
                break
            for pid in live:
                try:
                    os.kill(pid, signal.SIGKILL)
                    killed.add(pid)
                except (ProcessLookupError, PermissionError):
                    pass
            time.sleep(0.05)
        return killed


def main(argv: list[str]) -> int:
    watch = Watch(int(argv[1]), {int(p) for p in argv[2].split(",") if p} if len(argv) > 2 else set())
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C is for the driver, which cleans up itself
    received = b""
    stdin = sys.stdin.buffer.raw  # type: ignore[union-attr]  # a pipe: a buffered binary stream
    while True:
        ready, _, _ = select.select([stdin], [], [], POLL_S)
        if ready:
            chunk = os.read(stdin.fileno(), 4096)
            if not chunk:
                break
            received += chunk
        watch.note()
    if b"stop" not in received:  # the pipe closed without a word: the driver died (or asks for it)
        watch.note()
        watch.sweep()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
