"""Provenance read, not asked: the training datasets a checkpoint names, checked before scoring.

A checkpoint written by ``pomdp-bench train`` stores its experiment config, whose ``[data] dataset``
names the card it was trained on. ``score`` reads it (and any ``--dataset-id``), refuses a dataset
no card describes, one collected on the split scoring evaluates (:class:`SplitLeak`), and one made
for another env id than the one scored.
"""

from __future__ import annotations

import pickle
import zipfile
from dataclasses import dataclass
from pathlib import Path

from pomdp_plan_bench.errors import AgentError, DatasetCardError
from pomdp_plan_bench.scoring.splits import (
    CardSplit,
    check_dataset_version,
    check_test_split_unused,
    default_cards_dir,
    read_card_splits,
)


@dataclass(frozen=True)
class Provenance:
    """What a checkpoint says about how it was trained."""

    datasets: tuple[str, ...]  # card names or dataset ids, as the checkpoint's config names them
    readable: bool  # False where the file is not a checkpoint this package can read (a user's format)


# torch's legacy (non-zip) format opens with its magic number, pickled (protocol 2) as a 10-byte LONG1.
_LEGACY_HEAD = b"\x80\x02\x8a\x0a" + (0x1950A86A20F9469CFC6C).to_bytes(10, "little")


def _torch_format(path: Path) -> str | None:
    """ "zip" (torch.save's default), "legacy" (``_use_new_zipfile_serialization=False``: a pickle) or None."""
    try:
        with open(path, "rb") as f:
            head = f.read(len(_LEGACY_HEAD))
    except OSError:
        return None
    if zipfile.is_zipfile(path):
        return "zip"
    return "legacy" if head == _LEGACY_HEAD else None


def checkpoint_provenance(path: str | Path) -> Provenance:
    """The training datasets a `pomdp-bench train` checkpoint names (a torch file, zip or legacy format,
    whose dict holds an "experiment"), read with ``weights_only=True``. A torch file that only loads
    with pickled code is refused (AgentError): its provenance cannot be read safely. A file that is
    no torch file at all (the agent's own format) has none to read."""
    path = Path(path)
    fmt = None if path.is_dir() else _torch_format(path)
    if fmt is None:
        return Provenance((), False)
    with zipfile.ZipFile(path) as archive:  # a TorchScript policy (torch.jit.save, d3rlpy) names no dataset
        if any(name.endswith("/constants.pkl") for name in archive.namelist()):
            return Provenance((), False)
    try:
        import torch
    except ImportError:
        return Provenance((), False)
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True, mmap=fmt == "zip")
    except pickle.UnpicklingError:
        raise AgentError(
            f"checkpoint {path} is a torch file that loads only with weights_only=False (it pickles objects "
            f"other than tensors and plain data), so its training data cannot be read safely; save a dict of "
            f"tensors and plain data (e.g. a state_dict and the experiment config as a dict)."
        ) from None
    except Exception:  # noqa: BLE001 (a pickle or zip that is not a torch checkpoint: nothing to read)
        return Provenance((), False)
    experiment = blob.get("experiment") if isinstance(blob, dict) else None
    data = experiment.get("data") if isinstance(experiment, dict) else None
    if not isinstance(data, dict):
        return Provenance((), False)
    names = data.get("datasets", data.get("dataset"))
    names = [names] if isinstance(names, str) else list(names or [])
    return Provenance(tuple(str(n) for n in names), True)


def _find_card(name: str, cards: list[CardSplit]) -> CardSplit | None:
    return next((c for c in cards if name in (c.dataset_id, c.path.stem)), None)


def check_provenance(
    env_id: str, dataset_ids: list[str], cards_dir: str | Path | None = None, allow_other_env: bool = False
) -> list[str]:
    """Check every training dataset named (by the checkpoint or --dataset-id); return their dataset ids.

    Raises DatasetCardError for a name no card has, SplitLeak for a test dataset, EnvVersionMismatch
    for another version of the env and AgentError for another env (unless `allow_other_env`).
    """
    from pomdp_plan_bench.scoring.tasks import resolve_spec

    folder = Path(cards_dir) if cards_dir is not None else default_cards_dir()
    cards = read_card_splits(folder)
    check_test_split_unused(env_id, None, folder)
    ids = []
    for name in dict.fromkeys(dataset_ids):
        card = _find_card(name, cards)
        if card is None:
            raise DatasetCardError(
                f"dataset {name!r} has no card in {folder}; pass a dataset id or card name that "
                f"`pomdp-bench datasets list` shows (the training data must be known to be checked)."
            )
        check_test_split_unused(env_id, name, folder)
        check_dataset_version(env_id, name, folder)
        try:
            trained_on = resolve_spec(card.env_id).id
        except Exception:  # noqa: BLE001 (a card of an env not registered here)
            trained_on = card.env_id
        if trained_on != env_id and not allow_other_env:
            raise AgentError(
                f"the agent was trained on {name!r}, a dataset of {card.env_id}, but is scored on {env_id}; "
                f"score it on {card.env_id}, or pass --allow-other-env if the transfer is intended."
            )
        ids.append(card.dataset_id)
    return ids
