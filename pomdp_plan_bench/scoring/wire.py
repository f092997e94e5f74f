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

# 2: every request carries an "id" that its reply repeats; 3: a plan request carries the context
# steps from "context_from" on, the agent holding the earlier ones of its episode (closed loop)
PROTOCOL_VERSION = 3
_KINDS = "biuf"
MAX_MESSAGE_BYTES = 256 << 20  # a line longer than this is a protocol error, not a memory hog
MAX_DEPTH = 32  # lists and objects nested deeper than this are refused
MAX_DIMS = 32  # numpy's own limit on an array's dimensions
_DTYPES = frozenset(f"{order}{kind}{size}" for order in "<|=" for kind in "iuf" for size in (1, 2, 4, 8)) | {
    "|b1",
    "<b1",
    "=b1",
}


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


def _shape(value: Any) -> tuple[int, ...]:
    """An array's shape from the wire: at most MAX_DIMS non-negative ints (no bools, floats or infs)."""
    if not isinstance(value, list) or len(value) > MAX_DIMS:
        raise WireError(f"array shape must be a list of at most {MAX_DIMS} ints, got {str(value)[:80]}.")
    if not all(type(n) is int and 0 <= n <= MAX_MESSAGE_BYTES for n in value):
        raise WireError(f"array shape {str(value)[:80]} must hold ints in 0..{MAX_MESSAGE_BYTES}.")
    return tuple(value)


def _array(value: dict) -> np.ndarray:
    """An encoded array, its dtype, shape and size checked before numpy sees the bytes."""
    dtype_name, data = value.get("dtype"), value.get("__ndarray__")
    if not isinstance(dtype_name, str) or dtype_name not in _DTYPES:
        raise WireError(
            f"array dtype {str(dtype_name)[:40]!r} is not bool, int, uint or float (e.g. '<f4', '<i8', '|u1', '|b1')."
        )
    if not isinstance(data, str):
        raise WireError("malformed array: __ndarray__ must be a base64 string; expected __ndarray__, dtype and shape.")
    shape = _shape(value.get("shape"))
    dtype = np.dtype(dtype_name)
    count = 1
    for n in shape:  # Python ints: no overflow
        count *= n
    if count * dtype.itemsize > MAX_MESSAGE_BYTES:
        raise WireError(f"array of shape {shape} and dtype {dtype} cannot hold the bytes sent.")
    try:
        raw = base64.b64decode(data, validate=True)
    except ValueError as e:
        raise WireError(f"malformed array ({e}); expected __ndarray__, dtype and shape.") from None
    if len(raw) != dtype.itemsize * count:
        raise WireError(f"array of shape {shape} and dtype {dtype} cannot hold {len(raw)} bytes.")
    return np.frombuffer(raw, dtype=dtype).reshape(shape).copy()


def decode(value: Any) -> Any:
    """The inverse of :func:`encode` (arrays come back as writable numpy arrays)."""
    if isinstance(value, dict):
        if "__ndarray__" in value:
            return _array(value)
        return {k: decode(v) for k, v in value.items()}
    if isinstance(value, list):
        return [decode(v) for v in value]
    return value


def numeric(value: Any, what: str) -> np.ndarray:
    """`value` (an array, or nested lists of numbers) as a bool/int/uint/float array; WireError if it
    is ragged, holds anything else, or a number no numpy dtype holds."""
    if isinstance(value, np.ndarray):
        arr = value
    else:
        try:
            arr = np.asarray(value)
        except (ValueError, TypeError, OverflowError) as e:
            raise WireError(f"{what} must be an array or a rectangular list of numbers ({e}).") from None
    if arr.dtype.kind not in _KINDS:
        raise WireError(f"{what} must be numbers, got dtype {arr.dtype}.")
    return arr


def dumps(message: dict) -> bytes:
    """One message as a line of bytes."""
    return json.dumps(message, separators=(",", ":"), allow_nan=False).encode() + b"\n"


def _depth_ok(value: Any) -> bool:
    todo = [(value, 0)]
    while todo:
        item, depth = todo.pop()
        if depth > MAX_DEPTH:
            return False
        if isinstance(item, dict):
            todo.extend((v, depth + 1) for v in item.values())
        elif isinstance(item, list):
            todo.extend((v, depth + 1) for v in item)
    return True


def loads(line: bytes) -> dict:
    """One received line as a message dict with a "type" (at most MAX_MESSAGE_BYTES, nested at most MAX_DEPTH)."""
    if len(line) > MAX_MESSAGE_BYTES:
        raise WireError(f"a message of {len(line)} bytes exceeds {MAX_MESSAGE_BYTES >> 20} MiB.")
    try:
        message = json.loads(line, parse_constant=_no_constant)
    except (UnicodeDecodeError, RecursionError, ValueError) as e:  # JSONDecodeError is a ValueError
        what = "nests too deep" if isinstance(e, RecursionError) else str(e)[:200]
        raise WireError(f"not a JSON line ({what}): {line[:80]!r}") from None
    if not _depth_ok(message):
        raise WireError(f"a message nests lists or objects more than {MAX_DEPTH} deep.")
    if not isinstance(message, dict) or not isinstance(message.get("type"), str):
        raise WireError(f"a message must be a JSON object with a string 'type', got {line[:80]!r}")
    return message


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON; send finite numbers")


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
    actions = numeric(decode(message["actions"]), "plan actions")
    observations = decode(message.get("observations"))
    if isinstance(observations, dict):
        observations = {str(k): numeric(v, f"plan observations[{str(k)[:40]!r}]") for k, v in observations.items()}
    elif observations is not None:
        observations = numeric(observations, "plan observations")
    return Plan(actions=actions, observations=observations)


def context_steps(context: Context, start: int) -> Context:
    """Steps `start:` of a context (its observations dict or array, and its actions)."""
    obs = context.observations
    sliced = {k: np.asarray(v)[start:] for k, v in obs.items()} if isinstance(obs, dict) else np.asarray(obs)[start:]
    return Context(observations=sliced, actions=np.asarray(context.actions)[start:])


def join_context(held: Context | None, start: int, steps: Context) -> Context:
    """The context a plan request stands for: the `start` steps the agent holds from its episode's
    earlier requests, then the steps the request carries; WireError if the agent holds another count."""
    if start == 0:
        return steps
    if held is None or len(held) != start:
        have = 0 if held is None else len(held)
        raise WireError(f"a plan request sent context steps from {start}, but the agent holds {have} of this episode.")
    if isinstance(held.observations, dict):
        if not isinstance(steps.observations, dict) or steps.observations.keys() != held.observations.keys():
            raise WireError("a plan request's context observations have other keys than the episode's.")
        obs: Any = {k: np.concatenate([v, steps.observations[k]]) for k, v in held.observations.items()}
    else:
        obs = np.concatenate([held.observations, steps.observations])
    return Context(observations=obs, actions=np.concatenate([held.actions, steps.actions]))


def encode_request(context: Context, observation: Any, goal: Any, context_from: int = 0) -> dict:
    """A plan request carrying the context's steps from `context_from` on (the agent holds the rest)."""
    steps = context_steps(context, context_from) if context_from else context
    return {
        "type": "plan",
        "context_from": context_from,
        "context": encode(steps),
        "observation": encode(observation),
        "goal": encode(goal),
    }


def decode_request(message: dict, held: Context | None = None) -> tuple[Context, Any, Any]:
    """(context, observation, goal) of a plan request, its context joined to the `held` earlier steps."""
    ctx, start = message["context"], message.get("context_from", 0)
    if type(start) is not int or start < 0:
        raise WireError(f"context_from must be a non-negative int, got {str(start)[:40]}.")
    steps = Context(observations=decode(ctx["observations"]), actions=decode(ctx["actions"]))
    return join_context(held, start, steps), decode(message["observation"]), decode(message.get("goal"))
