"""Re-save agent checkpoints, training states and run folders in the lean core's config schema (issue 33).

    PYTHONPATH=$PWD:$PWD/baselines python experiments/resave_checkpoints.py \
        'baselines/checkpoints/*.pt' 'experiments/runs/*/model*.pt' 'experiments/runs/*/train_state.pt'

Paths and globs (quoted or expanded by the shell). A file written by the old code stores, in its
`experiment` (the [data]/[model]/[train]/[plan] tables), keys the new schema refuses, and in its
`config` (the `__kind__`-tagged model config) fields of deleted ablations. This rewrites both:

* removed knobs (the dead ablations, and the ones now fixed constants: [train] betas,
  weight_decay, min_lr_ratio, ema_start, [data] min_std) are dropped, each only where it holds
  exactly its default or constant; any other value stops the script before it writes anything
  (such a file trained something the new code cannot rebuild);
* the run options ([train] device, out_dir, ..., [data] build, arrays) leave the experiment; the run
  folder's config.json keeps them under "run";
* [model] use_inverse_dynamics / inverse_dynamics_weight fold into [model.inverse_dynamics] (absent:
  off; `weight` where it is not 1), autoencoder_steps into [model.autoencoder] steps;
* [plan] samples, select, odometry, tolerance, critic move to [plan.selection], absent for plain
  sampling (one sample, "first").

Every other entry (state_dict, optimizer state, layout, goal statistics, step, ...) is written back
unchanged with the trainer's own save (an atomic rename of `torch.save`'s archive), read back and
compared tensor by tensor; the new experiment must load with the new code. A file already in the
new form is left byte-identical, so the script can run again over the same globs.

A card (baselines/checkpoints/*.json whose "checkpoint" names the file) gets the new sha256, the
same rewrite of its "experiment" copy, and its train_command's `--set` assignments of moved keys
renamed (json.dumps(indent=2) + newline, as ship_checkpoint.py writes cards). The config.json beside
a rewritten file (a run folder) is rewritten too.
"""

from __future__ import annotations

import argparse
import glob
import json
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import torch

from pomdiffuser.checkpoint_classes import load_checkpoint
from pomdiffuser.training.config import config_from_mapping, run_options_from_mapping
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
# the removed keys of the experiment tables (dotted paths), with the only value each may hold
REMOVED_EXPERIMENT_KEYS = {
    "data": {"plan_reaches_goal": False, "min_std": 0.01},
    "model": {"static_goal": True, "inpaint_goal": False},
    "model.memory_args": {"chunk": 64, "map_size": 0},
    "model.args": {"belief_loss_weight": 0.0, "belief_queries": 16, "belief_token_radius": 0},
    "train": {"betas": [0.9, 0.999], "weight_decay": 1e-4, "min_lr_ratio": 0.1, "ema_start": 0},
}
RUN_KEYS = {
    "train": (
        "device",
        "torch_threads",
        "num_workers",
        "max_minutes",
        "log_every",
        "checkpoint_every",
        "tensorboard",
        "out_dir",
        "micro_batches",
        "precision",
        "compile",
        "dist_timeout_minutes",
    ),
    "data": ("build", "arrays"),
}
SELECTION_KEYS = ("samples", "select", "odometry", "tolerance", "critic")
PLAIN_SELECTION = {"odometry": [], "tolerance": 0.5, "critic": []}  # what plain sampling held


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


@dataclass
class Rewritten:
    """An experiment in the new form, and the run options taken out of it."""

    experiment: dict
    run: dict = field(default_factory=dict)


def _table(d: dict, path: str) -> dict | None:
    for part in path.split("."):
        d = d.get(part) if isinstance(d, dict) else None
    return d if isinstance(d, dict) else None


def rewrite_experiment(experiment: dict, where: str, problems: list[str]) -> Rewritten:
    """`experiment` in the new schema (see the module docstring); a problem for each value it cannot drop."""
    out = json.loads(json.dumps(experiment))  # a deep copy of plain data
    for path, removed in REMOVED_EXPERIMENT_KEYS.items():
        table = _table(out, path)
        for key, default in removed.items():
            if table is not None and key in table:
                if not is_default(table[key], default):
                    problems.append(f"{where}.{path}.{key} = {table[key]!r} (not the fixed {default!r})")
                del table[key]
    run = {}
    for name, keys in RUN_KEYS.items():
        table = out.get(name, {})
        run.update({k: table.pop(k) for k in keys if k in table})
    model = out.get("model", {})
    weight = model.pop("inverse_dynamics_weight", 1.0)
    if "use_inverse_dynamics" in model:
        if model.pop("use_inverse_dynamics"):
            model["inverse_dynamics"] = {
                **model.get("inverse_dynamics", {}),
                **({} if weight == 1.0 else {"weight": weight}),
            }
        else:
            model.pop("inverse_dynamics", None)
    elif weight != 1.0:
        problems.append(f"{where}.model.inverse_dynamics_weight = {weight!r} without use_inverse_dynamics")
    if "autoencoder_steps" in model:
        steps = model.pop("autoencoder_steps")
        if model.get("autoencoder") is not None:
            model["autoencoder"] = {**model["autoencoder"], "steps": steps}
        elif steps != 0:
            problems.append(f"{where}.model.autoencoder_steps = {steps!r} without [model.autoencoder]")
    plan = out.get("plan", {})
    old = {k: plan.pop(k) for k in SELECTION_KEYS if k in plan}
    if old:
        if old.get("select", "first") == "first" and old.get("samples", 1) == 1:
            for key, default in PLAIN_SELECTION.items():
                if key in old and not is_default(old[key], default):
                    problems.append(f"{where}.plan.{key} = {old[key]!r} with plain sampling (not {default!r})")
        else:
            plan["selection"] = old
    try:
        canonical = config_from_mapping(out, where).to_dict()
    except Exception as e:  # noqa: BLE001 — reported with the others, before anything is written
        problems.append(f"{where}: the rewritten experiment does not load ({e})")
        return Rewritten(out, run)
    return Rewritten(canonical, run)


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


def _inline_toml(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_inline_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_inline_toml(v)}" for k, v in value.items()) + "}"
    return repr(value)


def rewrite_command(command: str, old_experiment: dict, where: str, problems: list[str]) -> str:
    """A card's train_command with its `--set` assignments of moved keys in the new form."""
    run = "|".join(RUN_KEYS["train"])
    command = re.sub(rf"--set (['\"]?)train\.({run})=", r"--set \1run.\2=", command)
    command = re.sub(r"--set (['\"]?)data\.(build|arrays)=", r"--set \1run.\2=", command)
    command = re.sub(rf"--set (['\"]?)plan\.({'|'.join(SELECTION_KEYS)})=", r"--set \1plan.selection.\2=", command)
    table = old_experiment.get("model", {}).get("inverse_dynamics", {})
    command = command.replace(
        "--set model.use_inverse_dynamics=true", f"--set 'model.inverse_dynamics={_inline_toml(table)}'"
    )
    for key in ("use_inverse_dynamics", "inverse_dynamics_weight", "autoencoder_steps"):
        if f"model.{key}=" in command:
            problems.append(f"{where}: train_command sets model.{key}; write it in the new form by hand")
    return command


@dataclass
class Plan:
    """What to write for one file: the new blob, and its card's and run folder's new contents."""

    path: Path
    blob: dict
    new: dict
    card: Path | None = None
    card_info: dict | None = None
    run_config: tuple[Path, dict] | None = None


def plan_file(path: Path, problems: list[str]) -> Plan:
    """The rewrite of one checkpoint or training state, with its card and its run folder's config.json."""
    blob = torch.load(path, map_location="cpu", weights_only=True)
    new = dict(blob)
    if "config" in blob:
        new["config"] = clean_config(blob["config"], f"{path}:config", problems)
    if "experiment" in blob:
        new["experiment"] = rewrite_experiment(blob["experiment"], f"{path}:experiment", problems).experiment
    plan = Plan(path, blob, new)
    plan.card = card_of(path)
    if plan.card is not None:
        info = json.loads(plan.card.read_text())
        if "experiment" in info:
            old = info["experiment"]
            info["experiment"] = rewrite_experiment(old, f"{plan.card}:experiment", problems).experiment
            info["train_command"] = rewrite_command(info.get("train_command", ""), old, str(plan.card), problems)
        plan.card_info = info
    folder_config = path.parent / "config.json"
    if folder_config.is_file():
        old = json.loads(folder_config.read_text())
        if "run" not in old:
            done = rewrite_experiment(old, str(folder_config), problems)
            run_options_from_mapping(done.run, str(folder_config))
            plan.run_config = (folder_config, {**done.experiment, "run": done.run})
    return plan


def write(plan: Plan) -> None:
    """Write one planned rewrite, read it back and check it (see the module docstring)."""
    path, blob, new = plan.path, plan.blob, plan.new
    if same(new, blob):
        print(f"{path}: already in the new form, left as it is")
    else:
        old_sha = file_sha256(path)
        _save(new, path)
        back = torch.load(path, map_location="cpu", weights_only=True)
        assert same(back, new), f"{path}: what was read back differs from what was written"
        assert list(back) == list(blob), f"{path}: its entries changed"
        for key in blob:
            if key not in ("config", "experiment"):
                assert same(back[key], blob[key]), f"{path}: {key} changed"
        if "class" in back:
            load_checkpoint(path)  # the model config loads, the state_dict fits
        if "experiment" in back:
            config_from_mapping(back["experiment"], str(path))
        print(f"{path}: {old_sha} -> {file_sha256(path)}")
    if plan.card is not None and plan.card_info is not None:
        plan.card_info["sha256"] = file_sha256(path)
        text = json.dumps(plan.card_info, indent=2) + "\n"
        if text != plan.card.read_text():
            plan.card.write_text(text)
            print(f"  {plan.card}: sha256, experiment and train_command updated")
    if plan.run_config is not None and plan.run_config[0].exists():
        folder_config, content = plan.run_config
        if "run" not in json.loads(folder_config.read_text()):
            folder_config.write_text(json.dumps(content, indent=2))
            print(f"  {folder_config}: experiment rewritten, run options under 'run'")


def expand(patterns: list[str]) -> list[Path]:
    """The files the paths and globs name, each once, in order."""
    paths: list[Path] = []
    for pattern in patterns:
        matches = sorted(glob.glob(pattern)) if glob.has_magic(pattern) else [pattern]
        paths += [Path(m) for m in matches if Path(m) not in paths]
    return paths


def main() -> None:
    ap = argparse.ArgumentParser(description=str(__doc__).splitlines()[0])
    ap.add_argument("paths", nargs="+", help="checkpoints, training states, or globs of them")
    args = ap.parse_args()
    problems: list[str] = []
    plans = [plan_file(path, problems) for path in expand(args.paths)]  # 1. plan all, write nothing yet
    if problems:
        sys.exit("not re-saved: a removed knob holds a value the lean core cannot serve:\n  " + "\n  ".join(problems))
    for plan in plans:  # 2. write, read back, compare, load with the new code
        write(plan)


if __name__ == "__main__":
    main()
