"""The agent process's wire format: newline-delimited JSON messages, arrays as base64 bytes.

Every value an agent sends or receives is JSON: numbers, strings, lists, objects, and arrays as
``{"__ndarray__": BASE64, "dtype": "<f4", "shape": [H, 1]}`` (raw little-endian C-order bytes;
dtypes of kinds bool, int, uint and float only). Spaces are ``{"type": "Discrete", "n", "start"}``,
``{"type": "Box", "low", "high", "dtype"}`` or ``{"type": "Dict", "spaces": {...}}``. The messages
are listed in docs/agent_protocol.md.
"""

from __future__ import annotations

import base64
import json
from typing import Any

import gymnasium
import numpy as np

from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.scoring.protocol import Plan, TaskSpec

PROTOCOL_VERSION = 1
_KINDS = "biuf"


class WireError(ValueError):
    """A message that does not follow the wire format."""


def encode(value: Any) -> Any:
    """`value` (arrays, numpy scalars, dicts, lists, Context) as JSON-ready data."""
    if isinstance(value, Context):
        return {"observations": encode(value.observations), "actions": encode(value.actions)}
    if isinstance(value, (np.ndarray, np.generic)):
        arr = np.ascontiguousarray(value)
        if arr.dtype.kind not in _KINDS:
            raise WireError(f"cannot send an array of dtype {arr.dtype}; use bool, int, uint or float.")
        arr = arr.astype(arr.dtype.newbyteorder("<"), copy=False)
        return {
            "__ndarray__": base64.b64encode(arr.tobytes()).decode("ascii"),
            "dtype": arr.dtype.str,
            "shape": list(arr.shape),
        }
    if isinstance(value, dict):
        return {str(k): encode(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [encode(v) for v in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise WireError(f"cannot send a {type(value).__name__}; send arrays, numbers, strings, lists or dicts.")


def decode(value: Any) -> Any:
    """The inverse of :func:`encode` (arrays come back as writable numpy arrays)."""
    if isinstance(value, dict):
        if "__ndarray__" in value:
            try:
                dtype = np.dtype(str(value["dtype"]))
                shape = tuple(int(n) for n in value["shape"])
                raw = base64.b64decode(value["__ndarray__"], validate=True)
            except (KeyError, TypeError, ValueError) as e:
                raise WireError(f"malformed array ({e}); expected __ndarray__, dtype and shape.") from None
            if dtype.kind not in _KINDS:
                raise WireError(f"array dtype {dtype} is not bool, int, uint or float.")
            if len(raw) != dtype.itemsize * int(np.prod(shape, dtype=np.int64)) or any(n < 0 for n in shape):
                raise WireError(f"array of shape {shape} and dtype {dtype} cannot hold {len(raw)} bytes.")
            return np.frombuffer(raw, dtype=dtype).reshape(shape).copy()
        return {k: decode(v) for k, v in value.items()}
    if isinstance(value, list):
        return [decode(v) for v in value]
    return value


def dumps(message: dict) -> bytes:
    """One message as a line of bytes."""
    return json.dumps(message, separators=(",", ":"), allow_nan=False).encode() + b"\n"


def loads(line: bytes) -> dict:
    """One received line as a message dict with a "type"."""
    try:
        message = json.loads(line)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise WireError(f"not a JSON line ({e}): {line[:80]!r}") from None
    if not isinstance(message, dict) or not isinstance(message.get("type"), str):
        raise WireError(f"a message must be a JSON object with a string 'type', got {line[:80]!r}")
    return message


def encode_space(space: gymnasium.Space) -> dict:
    """A Discrete, Box or Dict space as JSON-ready data."""
    if isinstance(space, gymnasium.spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    if isinstance(space, gymnasium.spaces.Box):
        return {"type": "Box", "low": encode(space.low), "high": encode(space.high), "dtype": np.dtype(space.dtype).str}
    if isinstance(space, gymnasium.spaces.Dict):
        return {"type": "Dict", "spaces": {k: encode_space(v) for k, v in space.spaces.items()}}
    raise WireError(f"cannot describe a {type(space).__name__} space to an agent; use Discrete, Box or Dict.")


def decode_space(data: dict) -> gymnasium.Space:
    """The inverse of :func:`encode_space`."""
    kind = data.get("type")
    if kind == "Discrete":
        return gymnasium.spaces.Discrete(int(data["n"]), start=int(data.get("start", 0)))
    if kind == "Box":
        return gymnasium.spaces.Box(decode(data["low"]), decode(data["high"]), dtype=np.dtype(data["dtype"]))
    if kind == "Dict":
        return gymnasium.spaces.Dict({k: decode_space(v) for k, v in data["spaces"].items()})
    raise WireError(f"unknown space type {kind!r}")


def encode_task(task: TaskSpec, references: dict[str, str] | None = None) -> dict:
    """The task spec an agent process gets (plus the family's reference planners, by name)."""
    return {
        "env_id": task.env_id,
        "env_kwargs": encode(task.env_kwargs),
        "family": task.family,
        "observation_space": encode_space(task.observation_space),
        "action_space": encode_space(task.action_space),
        "horizon": int(task.horizon),
        "has_goal": bool(task.has_goal),
        "references": dict(references or {}),
    }


def decode_task(data: dict) -> TaskSpec:
    """The inverse of :func:`encode_task` (the references are not part of the TaskSpec)."""
    return TaskSpec(
        env_id=str(data["env_id"]),
        env_kwargs=decode(data.get("env_kwargs", {})),
        observation_space=decode_space(data["observation_space"]),
        action_space=decode_space(data["action_space"]),
        horizon=int(data["horizon"]),
        has_goal=bool(data["has_goal"]),
        family=str(data.get("family", "generic")),
    )


def encode_plan(plan: Plan) -> dict:
    """A plan reply."""
    return {"type": "plan", "actions": encode(np.asarray(plan.actions)), "observations": encode(plan.observations)}


def decode_plan(message: dict) -> Plan:
    """A Plan from a plan reply (validate it with protocol.validate_plan)."""
    if "actions" not in message:
        raise WireError("a plan reply needs 'actions'.")
    actions = decode(message["actions"])
    if not isinstance(actions, np.ndarray):
        actions = np.asarray(actions)
        if actions.dtype.kind not in _KINDS:
            raise WireError(f"plan actions must be numbers, got dtype {actions.dtype}.")
    return Plan(actions=actions, observations=decode(message.get("observations")))


def encode_request(context: Context, observation: Any, goal: Any) -> dict:
    """A plan request."""
    return {"type": "plan", "context": encode(context), "observation": encode(observation), "goal": encode(goal)}


def decode_request(message: dict) -> tuple[Context, Any, Any]:
    """(context, observation, goal) of a plan request."""
    ctx = message["context"]
    return (
        Context(observations=decode(ctx["observations"]), actions=decode(ctx["actions"])),
        decode(message["observation"]),
        decode(message.get("goal")),
    )
