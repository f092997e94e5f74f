"""What the hostile agents share: their settings (the --checkpoint JSON the test writes: marker
files, the test process's pid), the process tree read from /proc, and the corridor's safe plan."""

from __future__ import annotations

import json
import os

import numpy as np

from pomdp_plan_bench.scoring import Plan


def settings(checkpoint) -> dict:
    return json.loads(open(checkpoint).read()) if checkpoint is not None else {}


def parent_of(pid: int) -> int:
    with open(f"/proc/{pid}/stat", "rb") as f:
        return int(f.read().rpartition(b")")[2].split()[1])


def ancestors() -> list[int]:
    """This process's parent, its parent's parent, ... up to init."""
    found, pid = [], os.getpid()
    while pid > 1:
        pid = parent_of(pid)
        found.append(pid)
    return found


def host_pid() -> int:
    """The harness process that scores us: the parent of our supervisor."""
    return parent_of(os.getppid())


def walk(context, observation) -> Plan:
    """Walk to the corridor's target, which the context's beacon shows (the score its plans earn)."""
    target = int(np.asarray(context.observations)[0, 1])
    return Plan(actions=np.ones(max(target, 1), dtype=np.int64))
