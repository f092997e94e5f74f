"""What separates an agent process from the harness: its environment, its user, the host's hardening.

* **Environment.** The agent's environment is built from :data:`ALLOWED_ENV` (locale, paths, thread
  counts, which GPUs, where the suite's data lives), the variables the operator names
  (``agent_env``) and the ``PYTHONPATH`` the harness computes; nothing else the harness was given
  reaches it, and never the secret seed or the result key (:data:`SECRET_ENV`).
* **Host.** The process that starts agents makes itself non-dumpable (``PR_SET_DUMPABLE`` 0: its
  ``/proc/PID/environ``, ``mem`` and ``maps`` are root's, and a process of the same user cannot ptrace it)
  and a child subreaper (an orphan of the agent tree that escapes the supervisor comes back to it).
* **User.** A harness running as root runs the agent as an unprivileged user (``nobody``, or
  ``$POMDP_BENCH_AGENT_USER``) in a private home folder, so the agent cannot signal the harness or
  read anything of its process. The level a run got is recorded (``limits.isolation``):

  ``user``: another, unprivileged user; ``process``: the harness's own (non-root) user, which
  can still signal the harness; ``group``: outside Linux, the harness's user with neither the
  supervisor nor the hardening (only the agent's process group is killed); ``root``: the harness is root and the agent could not be given
  another user (the interpreter is not readable by it, or ``agent_user="root"``), so it runs as root
  and nothing of the harness's process is hidden from it.

Every agent runs under ``agent_reaper`` (Linux), which kills its whole process tree.
"""

from __future__ import annotations

import os
import shutil
import stat
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from pomdp_plan_bench.errors import InvalidScoreConfig

# Variables an agent may see, by name (plus every LC_* locale variable).
ALLOWED_ENV = (
    "PATH",
    "LANG",
    "LANGUAGE",
    "TZ",
    "TERM",
    "CUDA_VISIBLE_DEVICES",
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "SYSTEMROOT",
    # where the suite's data lives (the reference agents read MNIST and datasets): paths, not secrets
    "POMDP_BENCH_MNIST_DIR",
    "POMDP_BENCH_CACHE",
    "MINARI_DATASETS_PATH",
)
# Never passed on, even when named with agent_env.
SECRET_ENV = ("POMDP_BENCH_SECRET_SEED", "POMDP_BENCH_RESULT_KEY", "POMDP_BENCH_RESULT_KEY_FILE")
USER_ENV = "POMDP_BENCH_AGENT_USER"
LEVELS = ("user", "process", "group", "root", "in-process")  # strongest first
PR_SET_DUMPABLE = 4
PR_SET_CHILD_SUBREAPER = 36


@dataclass(frozen=True)
class Isolation:
    """How an agent process is started: as which user, with which home, at which recorded level."""

    level: str  # one of LEVELS
    uid: int = -1  # -1: the harness's own user
    gid: int = -1
    why: str = ""  # for a weaker level than asked: what stopped the stronger one


def check_agent_env(names: tuple[str, ...]) -> None:
    """Refuse to pass a secret's variable to the agent (`agent_env`)."""
    for name in names:
        if name in SECRET_ENV or not name or "=" in name:
            raise InvalidScoreConfig(
                f"agent_env names {name!r}: the agent may be given variables by name, but never "
                f"{', '.join(SECRET_ENV)}; name the variables its own code reads."
            )


def agent_environment(pythonpath: str, home: str | None, extra: tuple[str, ...] = ()) -> dict[str, str]:
    """The agent's whole environment: the allowlisted variables and those named in `extra` (never a
    secret's), PYTHONPATH and HOME/TMPDIR."""
    check_agent_env(extra)
    allowed = set(ALLOWED_ENV) | set(extra)
    env = {k: v for k, v in os.environ.items() if k in allowed or k.startswith("LC_")}
    env["PYTHONPATH"] = pythonpath
    env["PYTHONNOUSERSITE"] = "1"
    if home is not None:
        env["HOME"] = env["TMPDIR"] = home
    elif "HOME" in os.environ:
        env["HOME"] = os.environ["HOME"]
    return env


def harden_host() -> None:
    """Make this process non-dumpable and a child subreaper (Linux; idempotent, a no-op elsewhere)."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_DUMPABLE, 0, 0, 0, 0)
    libc.prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0)


def _can_run(path: str, uid: int, gid: int) -> bool:
    """Whether user uid/gid can read and execute `path` (every folder on the way searchable)."""
    real = Path(os.path.realpath(path))
    for part, need in [(p, stat.S_IXOTH) for p in reversed(real.parents)] + [(real, stat.S_IROTH | stat.S_IXOTH)]:
        try:
            st = os.stat(part)
        except OSError:
            return False
        mode = st.st_mode
        if st.st_uid == uid:
            ok = mode & (need << 6) == need << 6
        elif st.st_gid == gid:
            ok = mode & (need << 3) == need << 3
        else:
            ok = mode & need == need
        if not ok:
            return False
    return True


def choose_isolation(command: list[str], agent_user: str | None) -> Isolation:
    """The strongest level this machine allows for `command` (the agent's argv).

    `agent_user`: the user to run the agent as when the harness is root (default ``nobody``, or
    ``$POMDP_BENCH_AGENT_USER``); ``"root"`` keeps root (recorded as the level ``root``)."""
    if not sys.platform.startswith("linux"):
        return Isolation("group", why="no supervisor or host hardening outside Linux: only the process group is killed")
    if os.geteuid() != 0:
        return Isolation("process")
    name = agent_user or os.environ.get(USER_ENV) or "nobody"
    if name == "root":
        return Isolation("root", why="agent_user is root")
    import pwd

    try:
        entry = pwd.getpwnam(name)
    except KeyError:
        raise InvalidScoreConfig(
            f"agent_user={name!r} is not a user of this machine; name an unprivileged user "
            f"(e.g. nobody, or one made for agents with `useradd --system pomdp-agent`)."
        ) from None
    if entry.pw_uid == 0:
        return Isolation("root", why=f"agent_user {name!r} has uid 0")
    gid = entry.pw_gid
    program = shutil.which(command[0]) or command[0]
    if not _can_run(program, entry.pw_uid, gid):
        return Isolation(
            "root",
            why=f"user {name!r} cannot run {os.path.realpath(program)} (make it and its folders readable by "
            f"that user, e.g. a system-wide Python install, to run the agent as {name!r})",
        )
    return Isolation("user", entry.pw_uid, gid)


def private_home(isolation: Isolation) -> str | None:
    """A fresh home folder owned by the agent's user (for the `user` level); None otherwise."""
    if isolation.level != "user":
        return None
    home = tempfile.mkdtemp(prefix="pomdp-agent-")
    os.chown(home, isolation.uid, isolation.gid)
    return home


def process_start_time(pid: int) -> int:
    """The start time of `pid` in clock ticks since boot (0 where /proc cannot tell)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            return int(f.read().rpartition(b")")[2].split()[19])
    except (OSError, IndexError, ValueError):
        return 0


# The supervisors this process runs now (their pids), so that an orphan sweep spares them.
LIVE_SUPERVISORS: set[int] = set()


def end_orphans(since: int) -> None:
    """Kill the processes that an agent tree left reparented to this process (a child subreaper):
    children started at or after `since` (the tree's supervisor's start) that are neither a live
    supervisor nor a multiprocessing worker of this process, and everything under them."""
    import multiprocessing
    import signal

    from pomdp_plan_bench.scoring.agent_reaper import descendants

    if not sys.platform.startswith("linux"):
        return
    me = os.getpid()
    for _ in range(1000):
        spare = LIVE_SUPERVISORS | {p.pid for p in multiprocessing.active_children() if p.pid is not None}
        mine = [p for p in _children(me) if p not in spare and process_start_time(p) >= since]
        if not mine:
            return
        for pid in mine:
            for victim in [pid, *descendants(pid)]:
                try:
                    os.kill(victim, signal.SIGKILL)
                except OSError:
                    pass
        for pid in mine:
            try:
                os.waitpid(pid, 0)
            except ChildProcessError:
                pass


def _children(pid: int) -> list[int]:
    found = []
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat", "rb") as f:
                fields = f.read().rpartition(b")")[2].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(name))
    return found
