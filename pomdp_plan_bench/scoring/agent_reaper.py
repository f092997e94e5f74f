"""The supervisor of one agent process tree: ``python -I -S agent_reaper.py HOST UID GID -- CMD...``.

The harness starts this instead of the agent command. It makes itself a child subreaper
(``PR_SET_CHILD_SUBREAPER``), so every process the agent starts and orphans (a double fork, a
``setsid()``) is reparented to it rather than to init; it asks to get SIGTERM when HOST (the
harness process that started it) dies; then it forks the agent, which drops to UID/GID first
where they are not -1 (the harness runs as root: the agent then runs as an unprivileged user and
can neither signal the harness nor read its memory, environment or command line) and execs CMD.
The agent inherits the pipes to the harness; this process closes its own copies, so the harness
sees the agent's output end when the agent's does.

On SIGTERM (the harness ends the agent), when HOST dies, or when the agent process exits, it
SIGKILLs every descendant it finds under itself in ``/proc`` until none is left and each is
reaped, and only then exits (with the agent's status: its exit code, or 128 + the signal). The
harness waits for that exit, so when it returns nothing the agent started is running.
Linux only; standard library only, so it starts in milliseconds under ``-I -S``.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import time

PR_SET_PDEATHSIG = 1
PR_SET_CHILD_SUBREAPER = 36


class _Stop(Exception):
    """SIGTERM: end the tree now."""


def _stop(signum: int, frame: object) -> None:
    raise _Stop


def descendants(root: int) -> list[int]:
    """Every live process under `root` (pids, parents before children), read from /proc."""
    parents: dict[int, list[int]] = {}
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat", "rb") as f:
                fields = f.read().rpartition(b")")[2].split()
        except OSError:
            continue
        if fields and fields[0] != b"Z":
            parents.setdefault(int(fields[1]), []).append(int(name))
    found, todo = [], [root]
    while todo:
        for child in parents.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    return found


def _reap() -> bool:
    """Reap every exited child; False once this process has no children left."""
    while True:
        try:
            pid, _ = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return False
        if pid == 0:
            return True


def end_tree() -> None:
    """SIGKILL everything under this process until nothing is left (reparented orphans included)."""
    me = os.getpid()
    for _ in range(100_000):
        tree = descendants(me)
        for pid in tree:
            try:
                os.kill(pid, signal.SIGCONT)  # a stopped process still dies of SIGKILL; this is for its parent
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        if not _reap() and not tree:
            return
        time.sleep(0.001)


def main(argv: list[str]) -> int:
    host, uid, gid = int(argv[1]), int(argv[2]), int(argv[3])
    command = argv[argv.index("--") + 1 :]
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    status = 0
    try:
        if os.getppid() != host:  # the harness died before the death signal was armed
            return 1
        agent = os.fork()
        if agent == 0:
            try:
                signal.signal(signal.SIGTERM, signal.SIG_DFL)
                signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C stops the harness, which stops us
                if gid >= 0:
                    os.setgroups([])
                    os.setgid(gid)
                if uid >= 0:
                    os.setuid(uid)
                os.execvp(command[0], command)
            except BaseException as e:  # noqa: BLE001 (the agent could not start: say why, on stderr)
                os.write(2, f"agent_reaper: cannot start the agent {command[0]!r}: {e}\n".encode())
            os._exit(127)
        null = os.open(os.devnull, os.O_RDWR)
        os.dup2(null, 0)  # the agent holds the pipes now: its end of output is the harness's EOF
        os.dup2(null, 1)
        while True:
            pid, code = os.waitpid(-1, 0)
            if pid == agent:
                status = os.waitstatus_to_exitcode(code)
                status = 128 - status if status < 0 else status
                break
    except (_Stop, ChildProcessError):
        pass
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    end_tree()
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv))
