"""Re-save agent checkpoints written before issue 33's lean core, without the removed config keys.

    PYTHONPATH=$PWD:$PWD/baselines python /tmp/resave.py baselines/checkpoints/*.pt \
        experiments/runs/*/model-*.pt [--run-config experiments/runs/NAME/config.json ...]

The lean core deleted knobs whose every shipped value was the default. A checkpoint written by the
old code still stores them in its `config` (the model config, `__kind__`-tagged dicts) and its
`experiment` (the [data]/[model]/[train]/[plan] tables), and the new code refuses unknown keys. This
removes exactly those keys, each only where it holds the removed knob's default; any other value
stops the script before it writes anything (such a checkpoint trained a deleted ablation and cannot
be served by the new code). Everything else (the state_dict, layout, goal statistics, step, ...)
is written back unchanged, with the trainer's own save (`pomdiffuser.training.loop._save`: an
atomic rename of `torch.save`'s zip archive), then read back and compared tensor by tensor.

A card beside it (baselines/checkpoints/*.json whose "checkpoint" names the file) gets the new
sha256 and the same keys removed from its "experiment" copy (it is written as ship_checkpoint.py
writes cards: json.dumps(indent=2) + newline). `--run-config` cleans a run folder's config.json
(the experiment dict as the trainer wrote it: json.dumps(indent=2)).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

from pomdiffuser.checkpoint_classes import load_checkpoint
from pomdiffuser.training.config import config_from_mapping
from pomdiffuser.training.loop import _save
from pomdp_plan_bench.fileio import file_sha256

ROOT = Path.cwd()
CARDS = ROOT / "baselines" / "checkpoints"

# the removed fields of the model configs, by config class (`__kind__`), with their defaults
REMOVED_CONFIG_FIELDS = {
    "POMDiffuserConfig": {
        "goal_inpaint_columns": [],
        "belief_loss_weight": 0.0,
        "belief_queries": 16,
        "belief_token_radius": 0,
    },
    "SSMMemoryConfig": {"chunk": 64, "map_size": 0},
}
# the removed keys of the experiment tables (dotted paths), with their defaults
REMOVED_EXPERIMENT_KEYS = {
    "data": {"plan_reaches_goal": False},
    "model": {"static_goal": True, "inpaint_goal": False},
    "model.memory_args": {"chunk": 64, "map_size": 0},
    "model.args": {"belief_loss_weight": 0.0, "belief_queries": 16, "belief_token_radius": 0},
}


def is_default(value: object, default: object) -> bool:
    """value == default, with bools kept apart from numbers (0 is not False) and lists compared as lists."""
    if isinstance(value, tuple):
        value = list(value)
    return value == default and isinstance(value, bool) == isinstance(default, bool)


def clean_config(d: object, where: str, problems: list[str]) -> object:
    """A `__kind__`-tagged config tree without the removed fields (recursively)."""
    if isinstance(d, list):
        return [clean_config(v, f"{where}[{i}]", problems) for i, v in enumerate(d)]
    if not isinstance(d, dict):
        return d
    removed = REMOVED_CONFIG_FIELDS.get(d.get("__kind__"), {}) if "__kind__" in d else {}
    out = {}
    for key, value in d.items():
        if key in removed:
            if not is_default(value, removed[key]):
                problems.append(f"{where}.{key} = {value!r} (not the default {removed[key]!r})")
            continue
        out[key] = clean_config(value, f"{where}.{key}", problems)
    return out


def clean_experiment(experiment: dict, where: str, problems: list[str]) -> dict:
    """An experiment dict without the removed keys of its tables."""
    out = json.loads(json.dumps(experiment))  # a deep copy of plain data
    for path, removed in REMOVED_EXPERIMENT_KEYS.items():
        table = out
        for part in path.split("."):
            table = table.get(part) if isinstance(table, dict) else None
        if not isinstance(table, dict):
            continue
        for key, default in removed.items():
            if key in table:
                if not is_default(table[key], default):
                    problems.append(f"{where}.{path}.{key} = {table[key]!r} (not the default {default!r})")
                del table[key]
    return out


def same_tensor(a: torch.Tensor, b: torch.Tensor) -> bool:
    """Bit-identical: dtype, shape, strides and bytes."""
    if a.dtype != b.dtype or a.shape != b.shape or a.stride() != b.stride():
        return False
    return torch.equal(a.reshape(-1).view(torch.uint8), b.reshape(-1).view(torch.uint8)) if a.numel() else True


def same(a: object, b: object) -> bool:
    if isinstance(a, torch.Tensor) or isinstance(b, torch.Tensor):
        return isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor) and same_tensor(a, b)
    if isinstance(a, dict) and isinstance(b, dict):
        return list(a) == list(b) and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return type(a) is type(b) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return type(a) is type(b) and a == b


def card_of(path: Path) -> Path | None:
    for card in sorted(CARDS.glob("*.json")):
        info = json.loads(card.read_text())
        if isinstance(info, dict) and (ROOT / str(info.get("checkpoint", ""))).resolve() == path.resolve():
            return card
    return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="*", type=Path)
    ap.add_argument("--run-config", nargs="*", type=Path, default=[], help="run folders' config.json files")
    args = ap.parse_args()

    # 1. plan every change, and stop before writing anything if a value is not the default
    problems: list[str] = []
    plans = []
    for path in args.checkpoints:
        blob = torch.load(path, map_location="cpu", weights_only=True)
        new = dict(blob)
        if "config" in blob:
            new["config"] = clean_config(blob["config"], f"{path}:config", problems)
        if "experiment" in blob:
            new["experiment"] = clean_experiment(blob["experiment"], f"{path}:experiment", problems)
        card = card_of(path)
        card_info = json.loads(card.read_text()) if card is not None else None
        if card_info is not None and "experiment" in card_info:
            card_info["experiment"] = clean_experiment(card_info["experiment"], f"{card}:experiment", problems)
        plans.append((path, blob, new, card, card_info))
    configs = []
    for path in args.run_config:
        configs.append((path, clean_experiment(json.loads(path.read_text()), str(path), problems)))
    if problems:
        sys.exit("not re-saved: a removed knob holds a value the lean core cannot serve:\n  " + "\n  ".join(problems))

    # 2. write, read back, compare, load with the new code
    for path, blob, new, card, card_info in plans:
        if same(new, blob):
            print(f"{path}: nothing to remove, left as it is")
            continue
        old_sha = file_sha256(path)
        _save(new, path)
        back = torch.load(path, map_location="cpu", weights_only=True)
        assert same(back, new), f"{path}: what was read back differs from what was written"
        assert list(back) == list(blob), f"{path}: its entries changed"
        for key in blob:
            if key not in ("config", "experiment"):
                assert same(back[key], blob[key]), f"{path}: {key} changed"
        load_checkpoint(path)  # the model config loads, the state_dict fits
        if "experiment" in back:
            config_from_mapping(back["experiment"], str(path))
        sha = file_sha256(path)
        print(f"{path}: {old_sha} -> {sha}")
        if card is not None and card_info is not None:
            card_info["sha256"] = sha
            card.write_text(json.dumps(card_info, indent=2) + "\n")
            print(f"  {card}: sha256 and experiment updated")
    for path, experiment in configs:
        config_from_mapping(experiment, str(path))
        path.write_text(json.dumps(experiment, indent=2))
        print(f"{path}: removed keys dropped")


if __name__ == "__main__":
    main()
