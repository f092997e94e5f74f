"""Checks `train` makes before it touches a run folder: a resume must be this config's own run.

A folder that holds another model's run (a model config or dataset that differs), a model.pt
whose train_state.pt is missing (training would restart at step 0 over it), or a state file that
does not load is refused with `RunFolderError`; a context longer than the dataset's episodes with
`InvalidTrainConfig`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from pomdiffuser.training.config import ExperimentConfig
from pomdiffuser.training.data import TrainingData, resolve_card
from pomdp_plan_bench.errors import InvalidTrainConfig, RunFolderError

MODEL_FILE = "model.pt"
STATE_FILE = "train_state.pt"
_STATE_KEYS = ("step", "model", "ema", "optimizer", "scheduler", "experiment")


def check_run_start(cfg: ExperimentConfig, out: Path, data: TrainingData | None = None) -> None:
    """Raise before training if `cfg`'s context cannot fit its data or its out dir `out` holds another run."""
    check_context_length(cfg, data)
    check_run_folder(cfg, out)


def check_context_length(cfg: ExperimentConfig, data: TrainingData | None = None) -> None:
    """A context longer than every episode is all padding (and windows of that length may not fit in memory)."""
    if data is not None:
        longest, what = int(data.arrays.lengths.max(initial=0)), f"dataset {data.dataset_id}"
    else:
        card = resolve_card(cfg.data)
        if card is None:
            return
        longest, what = card.episode_length, f"card {card.name}"
    if cfg.data.context_length > longest:
        raise InvalidTrainConfig(
            f"[data] context_length={cfg.data.context_length} is longer than the episodes of {what} ({longest} "
            f"steps): every window would be mostly padding. Use a context_length <= {longest}."
        )


def check_run_folder(cfg: ExperimentConfig, out: Path) -> None:
    """Refuse an out dir `out` whose files are not a resumable run of this config (see the module doc)."""
    state_path, model_path = out / STATE_FILE, out / MODEL_FILE
    if not state_path.exists():
        if model_path.exists():
            raise RunFolderError(
                f"{out} holds {MODEL_FILE} but no {STATE_FILE}, so the run cannot resume: training would start "
                f"again at step 0 and overwrite {MODEL_FILE}. Restore {STATE_FILE}, or train into a fresh --out."
            )
        return
    state = _load_state(state_path)
    saved = state["experiment"]
    mine = cfg.to_dict()
    differences = [
        f"model.{k}"
        for k in sorted(set(saved.get("model", {})) | set(mine["model"]))
        if saved.get("model", {}).get(k) != mine["model"].get(k)
    ]
    if saved.get("data", {}).get("dataset") != mine["data"]["dataset"]:
        differences.append("data.dataset")
    if differences:
        raise RunFolderError(
            f"{out} holds the run of another model (its {STATE_FILE} differs in {', '.join(differences)}); "
            f"resuming it with this config would mix two runs. Train into a fresh --out, or pass the config "
            f"that run was made with."
        )


def _load_state(path: Path) -> dict[str, Any]:
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)  # a run folder may be untrusted
    except Exception as e:  # noqa: BLE001 — a truncated or foreign file: torch raises pickle, zip or runtime errors
        raise RunFolderError(
            f"{path} is not a training state written by `pomdp-bench train` (reading it raised "
            f"{type(e).__name__}); delete it to restart the run at step 0, or train into a fresh --out."
        ) from None
    if not isinstance(state, dict) or any(k not in state for k in _STATE_KEYS):
        raise RunFolderError(
            f"{path} is not a training state written by `pomdp-bench train` (expected the keys "
            f"{', '.join(_STATE_KEYS)}); delete it to restart at step 0, or train into a fresh --out."
        )
    return state
