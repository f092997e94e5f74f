"""The agent in its own process: the client the harness talks to, and the Python agent host.

The harness starts ``python -m pomdp_plan_bench.scoring.agent_process`` (or any command that speaks
the same protocol, e.g. an agent in another language or a container), writes one JSON message per
line to its stdin and reads one reply per line from its stdout (``scoring.wire``). The host runs the
agent's own code with stdout redirected to stderr, so a print cannot corrupt the stream. The env,
the metrics code and the registry never enter this process; it gets copies of the context,
observation and goal, and the task spec.

Every request has a deadline (:class:`Limits`); an agent that overruns it, exits, or whose process
dies is killed (with its process group) and the episode is recorded as failed with the reason.
"""

from __future__ import annotations

import importlib
import os
import select
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from typing import IO, Any

import numpy as np

from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.errors import AgentError
from pomdp_plan_bench.scoring import agent_reaper, wire
from pomdp_plan_bench.scoring.isolation import (
    LIVE_SUPERVISORS,
    Isolation,
    agent_environment,
    choose_isolation,
    end_orphans,
    harden_host,
    private_home,
    process_start_time,
)
from pomdp_plan_bench.scoring.protocol import Plan, TaskSpec, declared_replan_every, readonly_copy


@dataclass(frozen=True)
class Limits:
    """Time and memory limits of an agent process (seconds; None: no limit)."""

    plan_s: float | None = 60.0  # one plan() call
    episode_s: float | None = 600.0  # all calls of one episode (reset and every plan)
    startup_s: float | None = 300.0  # starting the process and building the agent (imports, checkpoint)
    memory_mb: int | None = None  # the process's address-space limit (RLIMIT_AS); None: unlimited


class AgentFailure(Exception):
    """The agent process failed a request; `reason` says how (for the episode record)."""

    def __init__(self, reason: str, fatal: bool) -> None:
        super().__init__(reason)
        self.reason = reason
        self.fatal = fatal  # the process is gone or unusable: start a fresh one for the next episode


class AgentClient:
    """The harness's side of one agent process."""

    def __init__(
        self,
        agent: str,
        factory: str,
        task: TaskSpec | None,
        checkpoint: str | None,
        seed: int,
        limits: Limits,
        references: dict[str, str] | None = None,
        command: list[str] | None = None,
        agent_user: str | None = None,
        agent_env: tuple[str, ...] = (),
    ) -> None:
        self.agent, self.factory, self.task, self.checkpoint, self.seed = agent, factory, task, checkpoint, seed
        self.limits, self.references = limits, dict(references or {})
        self.command, self.agent_user, self.agent_env = command, agent_user, tuple(agent_env)
        self.isolation: Isolation | None = None  # chosen at the first spawn
        self._proc: subprocess.Popen | None = None
        self._buffer = b""
        self._home: str | None = None
        self._reaped = False
        self._started = 0
        self._next_id = 0
        self.declared_replan_every: int | None = None  # what the agent's "ready" reply declared
        self._pending_reset: int | None = None  # the id of a reset whose "ok" is not read yet

    # -- lifecycle -------------------------------------------------------------------------------
    def spawn(self) -> None:
        """Start the process (its imports run while the harness prepares the run); `start` then builds the agent."""
        if self.alive:
            return
        harden_host()
        command = self.command or [sys.executable, "-m", "pomdp_plan_bench.scoring.agent_process"]
        if self.isolation is None:
            self.isolation = choose_isolation(command, self.agent_user)
        self._home = private_home(self.isolation)
        # The agent's module is found where the caller found its own (tests add folders to sys.path).
        env = agent_environment(os.pathsep.join(p for p in sys.path if p), self._home, self.agent_env)
        self._reaped = sys.platform.startswith("linux")
        if self._reaped:  # the supervisor that kills the whole tree (and drops to the agent's user)
            iso = self.isolation
            command = [sys.executable, "-I", "-S", agent_reaper.__file__, str(os.getpid()), str(iso.uid), str(iso.gid)]
            command += ["--", *(self.command or [sys.executable, "-m", "pomdp_plan_bench.scoring.agent_process"])]
        memory = self.limits.memory_mb

        def limit() -> None:  # runs in the child before exec
            if memory is not None:
                import resource

                resource.setrlimit(resource.RLIMIT_AS, (memory << 20, memory << 20))

        self._proc = subprocess.Popen(
            command,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=env,
            start_new_session=True,
            preexec_fn=limit if memory is not None else None,
        )
        self._started = process_start_time(self._proc.pid)
        if self._reaped:
            LIVE_SUPERVISORS.add(self._proc.pid)
        os.set_blocking(self._pipe("stdin").fileno(), False)
        os.set_blocking(self._pipe("stdout").fileno(), False)
        self._buffer = b""
        self._pending_reset = None
        self._context_len = 0  # context steps the agent holds of this episode (sent in earlier requests)
        if self.command is None:
            self._preload()

    def _preload(self) -> None:
        """Have the Python host import the factory's module now (torch, for a model), while the harness
        prepares the run, rather than at `init`. No reply; a process that already died is `start`'s to report."""
        try:
            self._send({"type": "preload", "agent": self.factory}, time.monotonic() + 5.0, "starting")
        except AgentFailure:
            pass

    def start(self) -> None:
        """Start the process (unless spawned) and build the agent; AgentFailure if either fails."""
        self.spawn()
        if self.task is None:
            raise AgentFailure(
                f"agent {self.agent!r}: no task to start the agent with; set AgentClient.task first.", True
            )
        try:
            reply = self.request(
                {
                    "type": "init",
                    "protocol": wire.PROTOCOL_VERSION,
                    "agent": self.factory,
                    "name": self.agent,
                    "checkpoint": self.checkpoint,
                    "seed": int(self.seed),
                    "task": wire.encode_task(self.task, self.references),
                },
                self.limits.startup_s,
                "starting",
            )
        except AgentFailure as e:
            self.kill()
            reason = e.reason.replace("starting raised", "building the agent raised")
            if self.isolation is not None and self.isolation.level == "user":
                import pwd

                user = pwd.getpwuid(self.isolation.uid).pw_name
                reason += (
                    f" (the agent runs as user {user!r}, uid {self.isolation.uid}: its modules, its checkpoint and "
                    f"their folders must be readable by that user; or pass --agent-user root, recorded as "
                    f"the weakest isolation)"
                )
            raise AgentFailure(reason, True) from None
        if reply["type"] != "ready":
            self.kill()
            raise AgentFailure(f"agent {self.agent!r} answered init with {reply['type']!r}, expected 'ready'.", True)
        try:
            self.declared_replan_every = declared_replan_every(reply.get("replan_every"), self.agent)
        except AgentError as e:
            self.kill()
            raise AgentFailure(str(e), True) from None

    def _pipe(self, name: str) -> IO[bytes]:
        """The running process's stdin or stdout."""
        pipe = getattr(self._proc, name, None)
        if pipe is None:
            raise AgentFailure(f"agent {self.agent!r}: the agent process is not running.", True)
        return pipe

    @property
    def alive(self) -> bool:
        """Whether the process runs."""
        return self._proc is not None and self._proc.poll() is None

    def kill(self) -> None:
        """Kill the process and everything it started; return once all of it is gone."""
        proc = self._proc
        if proc is None:
            return
        if self._reaped and proc.poll() is None:
            try:  # the supervisor SIGKILLs the whole tree, reaps it and exits
                os.kill(proc.pid, signal.SIGCONT)
                os.kill(proc.pid, signal.SIGTERM)
                proc.wait(timeout=5.0)
            except (ProcessLookupError, PermissionError):
                pass
            except subprocess.TimeoutExpired:
                pass
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        proc.wait()
        if self._reaped and proc.returncode < 0:
            # The supervisor did not end the tree itself (it was killed): end what came back to us.
            end_orphans(self._started)
        for stream in (proc.stdin, proc.stdout):
            try:
                if stream is not None:
                    stream.close()
            except OSError:
                pass
        self._proc = None
        LIVE_SUPERVISORS.discard(proc.pid)
        if self._home is not None:
            shutil.rmtree(self._home, ignore_errors=True)
            self._home = None

    def close(self) -> None:
        """Ask the agent to exit, then make sure it did."""
        if self.alive:
            try:
                self._send({"type": "close"}, time.monotonic() + 1.0, "closing")
                if self._proc is not None:
                    self._proc.wait(timeout=2.0)
            except (AgentFailure, subprocess.TimeoutExpired):
                pass
        self.kill()

    # -- requests --------------------------------------------------------------------------------
    def reset(self, seed: int, deadline: float) -> None:
        """Send the episode's reset; its reply is read before the next plan's (one round trip saved)."""
        if not self.alive:
            raise AgentFailure(f"agent {self.agent!r} is not running.", True)
        self._pending_reset = self._send({"type": "reset", "seed": int(seed)}, deadline, "reset(seed)")
        self._context_len = 0  # the agent drops its episode's context on reset

    def _finish_reset(self, deadline: float) -> None:
        if self._pending_reset is None:
            return
        rid, self._pending_reset = self._pending_reset, None
        reply = self._receive(rid, deadline, "reset(seed)", True)
        if reply["type"] == "error":
            raise AgentFailure(
                f"agent {self.agent!r}: reset(seed) raised {_text(reply.get('error', 'an error'))}: "
                f"{_text(reply.get('message', ''), 2000)}",
                False,
            )
        if reply["type"] != "ok":
            raise AgentFailure(
                f"agent {self.agent!r} answered reset with {_text(reply['type'])!r}, expected 'ok'.", True
            )

    def plan(self, context: Context, observation: Any, goal: Any, deadline: float) -> Plan:
        """One plan (unvalidated), within the per-plan limit and `deadline` (the episode's)."""
        self._finish_reset(deadline)
        per_plan = self.limits.plan_s if self.limits.plan_s is not None else np.inf
        timeout = min(per_plan, deadline - time.monotonic())
        # Within an episode the harness's contexts only grow (closed loop appends the steps played):
        # send the new steps only, so a request costs the steps since the last one, not the episode.
        start = self._context_len if self._context_len <= len(context) else 0
        self._context_len = len(context)
        reply = self.request(
            wire.encode_request(context, observation, goal, start), timeout, "plan()", episode_bound=timeout < per_plan
        )
        if reply["type"] != "plan":
            raise AgentFailure(f"agent {self.agent!r} answered a plan request with {_text(reply['type'])!r}.", True)
        try:
            return wire.decode_plan(reply)
        except wire.WireError as e:
            raise AgentFailure(f"agent {self.agent!r} sent a malformed plan: {e}", False) from None

    def request(self, message: dict, timeout: float | None, what: str, episode_bound: bool = False) -> dict:
        """Send `message`, wait for the reply; AgentFailure on a timeout, a death or an error reply."""
        if not self.alive:
            raise AgentFailure(f"agent {self.agent!r} is not running.", True)
        deadline = time.monotonic() + (timeout if timeout is not None else 1e9)
        rid = self._send(message, deadline, what)
        reply = self._receive(rid, deadline, what, episode_bound)
        if reply["type"] == "error":
            raise AgentFailure(
                f"agent {self.agent!r}: {what} raised {_text(reply.get('error', 'an error'))}: "
                f"{_text(reply.get('message', ''), 2000)}",
                False,
            )
        return reply

    def _timeout(self, what: str, deadline: float, episode_bound: bool) -> AgentFailure:
        self.kill()
        if what == "starting":
            limit = f"the startup time limit ({self.limits.startup_s:g} s)"
        elif episode_bound or self.limits.plan_s is None:
            limit = f"the episode time limit ({self.limits.episode_s:g} s)"
        else:
            limit = f"the per-plan time limit ({self.limits.plan_s:g} s)"
        return AgentFailure(f"agent {self.agent!r}: {what} exceeded {limit}; the agent process was killed.", True)

    def _died(self, what: str) -> AgentFailure:
        code = None
        if self._proc is not None:
            try:
                code = self._proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                code = None
        self.kill()
        if code is not None and self._reaped and code > 128:
            code = 128 - code  # the supervisor exits with 128 + the signal that killed the agent
        how = (
            f"was killed by signal {-code}"
            if code is not None and code < 0
            else f"exited with code {code}"
            if code is not None
            else "closed its output"
        )
        return AgentFailure(f"agent {self.agent!r}: the agent process {how} during {what}.", True)

    def _send(self, message: dict, deadline: float, what: str) -> int:
        """Write `message` with a fresh request id (returned), before `deadline`."""
        self._next_id += 1
        data = memoryview(wire.dumps({**message, "id": self._next_id}))
        fd = self._pipe("stdin").fileno()
        while data:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise self._timeout(what, deadline, what != "starting")
            _, ready, _ = select.select([], [fd], [], remaining)
            if not ready:
                continue
            try:
                n = os.write(fd, data)
            except BrokenPipeError:
                raise self._died(what) from None
            except BlockingIOError:
                continue
            data = data[n:]
        return self._next_id

    def _receive(self, rid: int, deadline: float, what: str, episode_bound: bool) -> dict:
        """The reply to request `rid`, read by `deadline` on this process's clock (a reply that is
        there only after the deadline is late, however long this process itself was stopped)."""
        fd = self._pipe("stdout").fileno()
        parts, size = [self._buffer], len(self._buffer)
        while b"\n" not in parts[-1]:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise self._timeout(what, deadline, episode_bound)
            ready, _, _ = select.select([fd], [], [], remaining)
            if not ready:
                continue
            try:
                chunk = os.read(fd, 1 << 20)
            except BlockingIOError:
                continue
            if not chunk:
                raise self._died(what)
            parts.append(chunk)
            size += len(chunk)
            if size > wire.MAX_MESSAGE_BYTES:
                self.kill()
                raise AgentFailure(
                    f"agent {self.agent!r}: a reply to {what} exceeded {wire.MAX_MESSAGE_BYTES:,} bytes.", True
                )
        if time.monotonic() > deadline:
            raise self._timeout(what, deadline, episode_bound)
        line, _, self._buffer = b"".join(parts).partition(b"\n")
        try:
            reply = wire.loads(line)
        except wire.WireError as e:
            self.kill()
            raise AgentFailure(f"agent {self.agent!r} broke the message protocol during {what}: {e}", True) from None
        if reply.get("id") != rid:
            self.kill()
            raise AgentFailure(
                f"agent {self.agent!r} broke the message protocol during {what}: the reply carries id "
                f"{_text(reply.get('id'))}, expected {rid} (every reply repeats the id of its request).",
                True,
            )
        return reply


def _text(value: Any, limit: int = 200) -> str:
    """A value from the agent, shortened for a failure reason."""
    return str(value)[:limit]


# -- the Python agent host (the child process) --------------------------------------------------------
def _error(e: BaseException) -> dict:
    return {"type": "error", "error": type(e).__name__, "message": str(e)[:2000]}


def _preload(message: dict) -> None:
    """Import the module of the factory that `init` will name (no reply). An import that fails here
    fails again at `init`, which reports it."""
    module = str(message.get("agent", "")).partition(":")[0]
    if module:
        try:
            importlib.import_module(module)
        except BaseException:  # noqa: BLE001 (init imports it again and sends the error)
            pass


def _build(message: dict) -> Any:
    from pathlib import Path

    from pomdp_plan_bench.scoring.loading import build_agent

    task = wire.decode_task(message["task"])
    checkpoint = message.get("checkpoint")
    return build_agent(
        str(message.get("name") or message["agent"]),
        str(message["agent"]),
        task,
        Path(checkpoint) if checkpoint is not None else None,
        int(message.get("seed", 0)),
    )


class _Episode:
    """What the agent host keeps of the current episode: the context steps sent so far."""

    context: Context | None = None


def _handle(agent: Any, message: dict, episode: _Episode) -> dict:
    kind = message["type"]
    if kind == "reset":
        episode.context = None
        reset = getattr(agent, "reset", None)
        if callable(reset):
            reset(int(message["seed"]))
        return {"type": "ok"}
    if kind == "plan":
        context, observation, goal = wire.decode_request(message, episode.context)
        episode.context = context
        plan = agent.plan(readonly_copy(context), readonly_copy(observation), readonly_copy(goal))
        if not isinstance(plan, Plan):
            return {
                "type": "error",
                "error": "AgentError",
                "message": f"plan() returned a {type(plan).__name__}, expected a pomdp_plan_bench.scoring.Plan.",
            }
        return wire.encode_plan(plan)
    return {"type": "error", "error": "ProtocolError", "message": f"unknown message type {kind!r}"}


def main() -> None:
    """Serve one agent over stdin/stdout until "close" or end of input."""
    out = os.fdopen(os.dup(1), "wb", buffering=0)
    os.dup2(2, 1)  # the agent's prints go to stderr, never into the message stream
    sys.stdout = sys.stderr
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C in the terminal stops the harness, which stops us
    agent, episode = None, _Episode()
    for line in sys.stdin.buffer:
        try:
            message = wire.loads(line)
        except wire.WireError as e:
            out.write(wire.dumps(_error(e)))
            continue
        rid = message.get("id")
        if message["type"] == "close":
            break
        if message["type"] == "preload":
            _preload(message)
            continue
        try:
            if message["type"] == "init":
                agent = _build(message)
                reply: dict[str, Any] = {"type": "ready"}
                declared = getattr(agent, "replan_every", None)
                if declared is not None:  # the harness checks it (protocol.declared_replan_every)
                    reply["replan_every"] = (
                        declared if isinstance(declared, (int, float, str, bool)) else repr(declared)
                    )
            elif agent is None:
                reply = {"type": "error", "error": "ProtocolError", "message": "send 'init' first"}
            else:
                reply = _handle(agent, message, episode)
            data = wire.dumps({**reply, "id": rid})
        except BaseException as e:  # noqa: BLE001 (SystemExit, KeyboardInterrupt: the episode fails, we go on)
            data = wire.dumps({**_error(e), "id": rid})
        out.write(data)
    out.close()
    os._exit(0)  # no atexit handlers of the agent's code


if __name__ == "__main__":
    main()
