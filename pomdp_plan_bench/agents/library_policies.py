"""Policies saved by other libraries, scored closed loop without glue: SB3 models, TorchScript, d3rlpy.

    pomdp-bench score MemoryMaze2D-9x9-v2 --agent sb3:PPO --checkpoint model.zip
    pomdp-bench score MemoryMaze2D-9x9-v2 --agent torchscript --checkpoint policy.pt
    pomdp-bench score MemoryMaze2D-9x9-v2 --agent d3rlpy --checkpoint policy.pt

Each goes through `RecurrentPolicyAgent` (one action a step, ``replan_every = 1``). The observation
preprocessing is declared and checked when the agent is built, before any episode:

* **sb3:ALGO** (any algorithm class of Stable-Baselines3 or sb3-contrib, e.g. ``sb3:PPO``,
  ``sb3:RecurrentPPO``, ``sb3:DQN``): the model's saved observation space declares it. A maze
  ``obs_format`` space, or a flat `Box` of the scored env's flat size (a `FlattenObservation`-style
  model, in the layout its bounds name: [0, 1] is ``flat_float``), is converted to; anything else is
  refused. A recurrent model's memory is fed the burn-in first.
* **torchscript[:LAYOUT]**: a module saved by ``torch.jit.save`` that maps a (1, D) float32 batch of
  observations in the flat layout LAYOUT (`pomdp_plan_bench.flat_layout`: sorted keys; ``flat_float``,
  the default, scales uint8 to [0, 1]; ``flat`` keeps 0..255) to actions, (1,) or (1, A), or for a
  `Discrete` action space to (1, n) action scores (the argmax is played). It is called once on a
  sample observation when loaded: a module that fails on (1, D) or answers no valid action is refused.
* **d3rlpy[:LAYOUT]**: the TorchScript file d3rlpy's ``algo.save_policy("policy.pt")`` writes (the
  policy with its observation scaler), trained on `offline_arrays` in the same LAYOUT; checked the
  same way.

TorchScript and d3rlpy policies are memoryless: they act on the current observation only.
"""

from __future__ import annotations

import warnings
import zipfile
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from pomdp_plan_bench.errors import AgentError
from pomdp_plan_bench.flat_layout import LAYOUTS, flat_keys, flat_size, flat_vector
from pomdp_plan_bench.scoring.protocol import TaskSpec

from .recurrent_policy import RecurrentPolicyAgent, SB3Policy, preprocess_for

_SB3_MODULES = ("stable_baselines3", "sb3_contrib")


def archive_kind(path: Path) -> str:
    """What a checkpoint file is: "sb3" (an SB3 .zip), "torchscript" (a torch.jit.save archive), or "other"."""
    if not zipfile.is_zipfile(path):
        return "other"
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
    if "data" in names and "policy.pth" in names:
        return "sb3"
    if any(n.endswith("/constants.pkl") or "/code/" in n for n in names):
        return "torchscript"
    return "other"


def _need_checkpoint(agent: str, checkpoint: Path | None, what: str) -> Path:
    if checkpoint is None:
        raise AgentError(f"agent {agent!r} needs --checkpoint FILE ({what}).")
    return checkpoint


def sb3_agent(algorithm: str, task: TaskSpec, checkpoint: Path | None, seed: int) -> RecurrentPolicyAgent:
    """Factory of ``sb3:ALGO``: the SB3 model saved at `checkpoint` (``model.save``), closed loop."""
    agent = f"sb3:{algorithm}"
    path = _need_checkpoint(agent, checkpoint, "a model saved with model.save, e.g. model.zip")
    kind = archive_kind(path)
    if kind != "sb3":
        hint = "a TorchScript file: use --agent torchscript" if kind == "torchscript" else "not an SB3 model .zip"
        raise AgentError(f"agent {agent!r}: {path} is {hint}.")
    algo = None
    for module_name in _SB3_MODULES:
        try:
            module = __import__(module_name)
        except ImportError:
            continue
        algo = getattr(module, algorithm, None)
        if algo is not None:
            break
    if algo is None:
        raise AgentError(
            f"agent {agent!r}: no algorithm {algorithm!r} in {' or '.join(_SB3_MODULES)} (installed: the "
            f'sb3 extra, pip install ".[sb3]"); name its class, e.g. sb3:PPO, sb3:RecurrentPPO, sb3:DQN.'
        )
    model = algo.load(path, device="cpu")
    return RecurrentPolicyAgent(SB3Policy(model), preprocess=preprocess_for(model.observation_space, task))


class TorchScriptPolicy:
    """A TorchScript module as a memoryless `RecurrentPolicy` on flat vectors (see the module docstring)."""

    def __init__(self, module: Any, action_space: gym.Space) -> None:
        self.module = module
        self.action_space = action_space

    def act(self, observation: np.ndarray, state: Any) -> tuple[Any, Any]:
        """The module's action for one (D,) float32 vector; no memory."""
        import torch

        with torch.no_grad():
            out = self.module(torch.as_tensor(observation, dtype=torch.float32)[None])
        if isinstance(out, tuple | list):  # e.g. (action, value): the action comes first
            out = out[0]
        values = np.asarray(out.detach().cpu().numpy() if hasattr(out, "detach") else out)
        return self._action(values), ()

    def _action(self, values: np.ndarray) -> Any:
        space = self.action_space
        if isinstance(space, gym.spaces.Discrete):
            if values.size == 1:
                return np.int64(np.asarray(values).reshape(()))
            if values.shape == (1, space.n):  # action scores (logits, Q-values): the greedy action
                return np.int64(values[0].argmax())
            raise AgentError(
                f"the policy answered an array of shape {values.shape}; for {space} it must answer (1,) actions "
                f"or (1, {space.n}) action scores."
            )
        shape = tuple(space.shape or ())
        if values.shape in ((1, *shape), shape):
            return values.reshape(shape).astype(space.dtype)
        raise AgentError(
            f"the policy answered an array of shape {values.shape}; for {space} it must answer (1, *{shape})."
        )


def torchscript_agent(
    library: str, layout: str, task: TaskSpec, checkpoint: Path | None, seed: int
) -> RecurrentPolicyAgent:
    """Factory of ``torchscript[:LAYOUT]`` and ``d3rlpy[:LAYOUT]``: the TorchScript policy at `checkpoint`."""
    import torch

    agent = library if layout == "flat_float" else f"{library}:{layout}"
    saved_by = "d3rlpy's algo.save_policy('policy.pt')" if library == "d3rlpy" else "torch.jit.save"
    path = _need_checkpoint(agent, checkpoint, f"a TorchScript policy saved by {saved_by}")
    if path.suffix == ".onnx":
        raise AgentError(f"agent {agent!r}: {path} is ONNX; save the policy as TorchScript (a .pt file) instead.")
    if archive_kind(path) == "sb3":
        raise AgentError(f"agent {agent!r}: {path} is an SB3 model; use --agent sb3:ALGO (e.g. sb3:PPO).")
    try:
        with warnings.catch_warnings():  # torch 2.13 deprecates TorchScript; d3rlpy and many exports still write it
            warnings.simplefilter("ignore", DeprecationWarning)
            module = torch.jit.load(str(path), map_location="cpu")
    except Exception as e:
        raise AgentError(
            f"agent {agent!r}: {path} is not a TorchScript file ({type(e).__name__}: {e}); save it with {saved_by}."
        ) from e
    module.eval()
    space = task.observation_space
    keys = ", ".join(str(k) for k in flat_keys(space))
    declared = f"(1, {flat_size(space)}) float32 batches in layout {layout!r} (keys {keys}, in this order)"
    preprocess = partial(flat_vector, space=space, layout=layout)
    policy = TorchScriptPolicy(module, task.action_space)
    sample = space.sample()
    try:
        action, _ = policy.act(preprocess(sample), None)
    except AgentError as e:
        raise AgentError(f"agent {agent!r}: {path} takes {declared}, but {e}") from e
    except Exception as e:
        raise AgentError(
            f"agent {agent!r}: {path} does not take {declared} ({type(e).__name__}: {_last_line(e)}); "
            f"train it on offline_arrays(..., layout={layout!r}) or name the layout it takes ({', '.join(LAYOUTS)})."
        ) from e
    if not task.action_space.contains(action):
        raise AgentError(f"agent {agent!r}: on {declared} the policy answered {action!r}, not in {task.action_space}.")
    return RecurrentPolicyAgent(policy, preprocess=preprocess, feed_context=False)


def _last_line(error: Exception) -> str:
    """The cause of a TorchScript error: its last non-empty line (the first says only where it failed)."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    return lines[-1] if lines else type(error).__name__


def __getattr__(name: str) -> Any:
    """The factories the agent strings resolve to: ``sb3_ALGO``, ``torchscript_LAYOUT``, ``d3rlpy_LAYOUT``."""
    library, _, arg = name.partition("_")
    if library == "sb3" and arg.isidentifier():
        return partial(sb3_agent, arg)
    for prefix in ("torchscript", "d3rlpy"):
        if name.startswith(prefix + "_") and name[len(prefix) + 1 :] in LAYOUTS:
            return partial(torchscript_agent, prefix, name[len(prefix) + 1 :])
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
