"""The process tree under a pid, read from /proc: what a killed command left running (Linux only)."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path


def process_table() -> dict[int, tuple[int, int, str]]:
    """pid -> (parent pid, start time, command line) of every live process."""
    table = {}
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat") as f:
                fields = f.read().rpartition(")")[2].split()
            with open(f"/proc/{name}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace").strip()
        except OSError:
            continue
        if fields[0] != "Z":
            table[int(name)] = (int(fields[1]), int(fields[19]), cmd)
    return table


def descendants(root: int) -> dict[int, tuple[int, str]]:
    table = process_table()
    found, todo = {}, [root]
    while todo:
        parent = todo.pop()
        for pid, (ppid, start, cmd) in table.items():
            if ppid == parent and pid not in found:
                found[pid] = (start, cmd)
                todo.append(pid)
    return found


# Ray gives its raylet 30 s to start, which a busy machine can miss; the command then fails with this.
RAY_START_TIMEOUT = "The current node timed out during startup"


def start_until(command: list[str], env: dict, log: Path, markers: str, prefix: str, what: str) -> subprocess.Popen:
    """Start `command` (output to `log`) and wait until two files named `prefix`* appear in `markers`
    (the fake workload's sign that it runs); a start that Ray's raylet timed out is retried twice."""
    for _attempt in range(3):
        with open(log, "w") as out:
            proc = subprocess.Popen(command, env=env, stdout=out, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 300
        while len([p for p in os.listdir(markers) if p.startswith(prefix)]) < 2 and proc.poll() is None:
            assert time.monotonic() < deadline, f"{what} never started: " + log.read_text()[-3000:]
            time.sleep(0.5)
        if proc.poll() is None or RAY_START_TIMEOUT not in log.read_text():
            break
    assert proc.poll() is None, log.read_text()[-3000:]
    return proc


def kill_leaves_nothing(proc: subprocess.Popen, parts: tuple[str, ...]) -> None:
    """Check that each of `parts` runs under `proc`, SIGKILL it, and assert that every process it
    had started is gone within 20 s (a pid reused by another process does not count)."""
    try:
        time.sleep(1.0)  # the watchdog notes processes every 0.5 s
        started = descendants(proc.pid)
        names = " | ".join(cmd for _, cmd in started.values())
        for part in parts:
            assert part in names, f"{part} is not among the processes under the command: {names}"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    end = time.monotonic() + 20
    while True:
        table = process_table()
        alive = {pid: cmd for pid, (start, cmd) in started.items() if table.get(pid, (0, -1))[1] == start}
        if not alive or time.monotonic() > end:
            break
        time.sleep(0.2)
    assert not alive, f"still running 20 s after the SIGKILL: {alive}"
