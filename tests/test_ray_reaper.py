"""The watchdog of a local Ray (`ray_reaper.py`), on a stand-in for Ray: plain processes.

A "driver" starts a sleeper, then the watchdog, then a child that starts a grandchild (as the raylet
starts its agents). Killed with SIGKILL, the driver takes the child and the grandchild with it, but
not the sleeper it started before the watchdog; after `stop()` (a clean `ray.shutdown()`) the
watchdog kills nothing. The real thing, `score --executor ray` and `collect --executor ray` killed
mid-run, are the slow tests in scoring/test_ray_score.py and data/test_collect_ray.py.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the watchdog reads /proc (Linux)")

ROOT = Path(__file__).resolve().parents[1]
DRIVER = """
import subprocess, sys, time
from pomdp_plan_bench.ray_session import LocalRayReaper

early = subprocess.Popen(["sleep", "300"])  # the driver's own, before the watchdog: never its business
reaper = LocalRayReaper()
reaper.start()
child = subprocess.Popen([sys.executable, "-I", "-c", "import subprocess, time; subprocess.Popen(['sleep', '301']); "
                          "print('up', flush=True); time.sleep(300)"], stdout=subprocess.PIPE)
child.stdout.readline()  # its child started
time.sleep(1.5)  # the watchdog notes processes every 0.5 s
watchdog = reaper._proc.pid
if sys.argv[1] == "stop":
    reaper.stop()
print(early.pid, child.pid, watchdog, flush=True)
time.sleep(300)
"""


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rpartition(")")[2].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _children(pid: int) -> list[int]:
    found = []
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                with open(f"/proc/{name}/stat") as f:
                    if int(f.read().rpartition(")")[2].split()[1]) == pid:
                        found.append(int(name))
            except (FileNotFoundError, ProcessLookupError):
                pass
    return found


def _wait_gone(pids: list[int], seconds: float) -> list[int]:
    end = time.monotonic() + seconds
    while time.monotonic() < end and any(_alive(p) for p in pids):
        time.sleep(0.1)
    return [p for p in pids if _alive(p)]


def _run_driver(mode: str) -> tuple[subprocess.Popen, int, int, int, int]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    driver = subprocess.Popen(
        [sys.executable, "-c", DRIVER, mode], stdout=subprocess.PIPE, text=True, env=env, cwd=ROOT
    )
    early, child, watchdog = (int(x) for x in driver.stdout.readline().split())
    grandchildren = _children(child)
    assert len(grandchildren) == 1, grandchildren
    return driver, early, child, grandchildren[0], watchdog


def test_the_watchdog_kills_what_a_killed_driver_started_after_it():
    driver, early, child, grandchild, watchdog = _run_driver("run")
    try:
        assert _alive(watchdog)
        driver.send_signal(signal.SIGKILL)
        driver.wait()
        assert _wait_gone([child, grandchild, watchdog], 10) == []
        assert _alive(early)  # started before the watchdog: not the local Ray's
    finally:
        for pid in (early, child, grandchild):
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


def test_after_stop_the_watchdog_kills_nothing():
    driver, early, child, grandchild, watchdog = _run_driver("stop")
    try:
        assert _wait_gone([watchdog], 10) == []  # it exited at once, having killed nothing
        driver.send_signal(signal.SIGKILL)
        driver.wait()
        time.sleep(1.0)
        assert _alive(child) and _alive(grandchild) and _alive(early)
    finally:
        for pid in (early, child, grandchild):
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
