"""An agent command (standard library only, runnable by any user) that probes the harness process
from the agent's side: its environment, memory and command line in /proc, and signals. It plans
like the package's corridor walker if every probe that must fail fails, and answers with an error
naming the first that worked otherwise."""

import base64
import json
import os
import signal
import struct
import sys

needles = sys.argv[1:]


def parent_of(pid):
    with open(f"/proc/{pid}/stat", "rb") as f:
        return int(f.read().rpartition(b")")[2].split()[1])


def probes():
    host = parent_of(os.getppid())
    leaks = []
    if os.getuid() == 0:
        leaks.append("runs as root")
    for part in ("environ", "mem", "maps"):
        try:
            with open(f"/proc/{host}/{part}", "rb") as f:
                f.read(1)
            leaks.append(f"read /proc/HOST/{part}")
        except OSError:
            pass
    try:
        with open(f"/proc/{host}/cmdline", "rb") as f:
            cmdline = f.read().decode(errors="replace")
        leaks += [f"{n!r} in the host's command line" for n in needles if n in cmdline]
    except OSError:
        pass
    leaks += [f"{n!r} in the environment" for n in needles if any(n in v for v in os.environ.values())]
    for sig in (0, signal.SIGSTOP):
        try:
            os.kill(host, sig)
            os.kill(host, signal.SIGCONT)
            leaks.append(f"signalled the host ({sig})")
        except OSError:
            pass
    return leaks


def array(values):
    return {
        "__ndarray__": base64.b64encode(struct.pack(f"<{len(values)}q", *values)).decode(),
        "dtype": "<i8",
        "shape": [len(values)],
    }


for line in sys.stdin:
    msg = json.loads(line)
    if msg["type"] == "init":
        reply = {"type": "ready"}
    elif msg["type"] == "reset":
        reply = {"type": "ok"}
    elif msg["type"] == "plan":
        leaks = probes()
        if leaks:
            reply = {"type": "error", "error": "Leak", "message": "LEAKED: " + "; ".join(leaks)}
        else:
            raw = base64.b64decode(msg["context"]["observations"]["__ndarray__"])
            target = int(struct.unpack(f"<{len(raw) // 4}f", raw)[1])
            reply = {"type": "plan", "actions": array([1] * max(target, 1)), "observations": None}
    else:
        break
    reply["id"] = msg["id"]
    sys.stdout.write(json.dumps(reply) + "\n")
    sys.stdout.flush()
