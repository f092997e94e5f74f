"""Experiment configs: frozen dataclasses read from a TOML file (baselines/configs/*.toml).

A config file has four experiment tables, and a fifth, [run], that says how it is trained::

    name = "memorymaze2d-9x9-ssm"        # the run's name (the default out dir is runs/NAME)

    [data]                               # DataConfig: which windows to train on
    dataset = "memorymaze2d-9x9"         # a dataset card name or dataset id
    context_length = 100                 # L
    horizon = 64                         # H (plan steps, the current observation included)

    [model]                              # ModelConfig: which model, and its sub-configs
    kind = "pomdiffuser"                 # a name in training.build.MODEL_KINDS: pomdiffuser | null | homogeneous | autoregressive
    memory = "ssm"                       # a name in pomdiffuser.components.MEMORIES: ssm | gru | transformer
    planner = "transformer"              # a name in PLANNERS: transformer | unet
    [model.memory_args]                  # fields of the memory's config class (SSMMemoryConfig here)
    d_model = 128

    [model.inverse_dynamics]             # InverseDynamicsConfig (+ weight); absent: no inverse dynamics
    d_model = 64

    [train]                              # TrainConfig: optimizer, schedule, budget, seed
    steps = 100000
    batch_size = 256

    [plan]                               # PlanConfig: how the agent samples at scoring time
    method = "ddim"
    steps = 20
    [plan.selection]                     # SelectionConfig (selection_config.py): best-of-N; absent: one sample
    samples = 32

    [run]                                # RunOptions (run_options.py): device, budget, logging, out dir
    device = "cpu"

The four experiment tables are what a checkpoint stores (`ExperimentConfig`); [run] changes how a
run goes, not what it trains, so it stays in the run folder (`ConfigFile`, `read_config`).

A config may start from another: `base = "_maze-9x9-cpu.toml"` (relative to its folder) merges
that file's tables under this one's, recursively, this file's keys winning; `name` is never
inherited (see `resolve_config_file`).

On the command line, ``pomdp-bench train CONFIG --set TABLE.KEY=VALUE`` overrides any key of the
merged file (see `apply_sets`); a run that differs from a shipped config in a few keys is that
config and its assignments, not a file of its own.

Every key is checked: an unknown or mistyped key raises `InvalidTrainConfig` naming the key, the
table it is in and the keys that table accepts.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn, get_type_hints

from pomdiffuser.components import MEMORIES, PLANNERS
from pomdiffuser.selection_config import SelectionConfig
from pomdiffuser.training.build import MODEL_KINDS
from pomdiffuser.training.run_options import RunOptions
from pomdp_plan_bench.errors import InvalidTrainConfig
from pomdp_plan_bench.fileio import read_toml

GOALS: tuple[str, ...] = ("dataset", "hindsight", "none")
PLAN_STARTS: tuple[str, ...] = ("any", "new_goal", "context_goal", "episode_end")


@dataclass(frozen=True)
class DataConfig:
    """The dataset and the windows cut from it."""

    dataset: str  # card name (datasets/NAME.toml) or dataset id
    context_length: int  # L
    horizon: int  # H
    goal: str = "dataset"  # "dataset" (the expert's goal field), "hindsight" (o_{t+H}) or "none"
    min_context: int = 1  # every window has at least this many real context steps
    episodes: int = 0  # > 0: use the card's first N episodes only (built on demand as card.subset(N))
    # goal = "dataset": end each plan where the expert reaches its goal (later steps hold there), as a
    # plan-mode episode ends; without it the rest of the window follows the next, unseen, goal
    stop_at_goal: bool = False
    # "any" step, or only "new_goal" steps where a fresh goal was just drawn, "context_goal": those
    # whose goal cell the context visited (the maze's plan-mode start), or "episode_end": the plan is
    # the episode's last H steps (Blind Color Matching's)
    plan_starts: str = "any"

    def __post_init__(self) -> None:
        _positive(self, "context_length", "horizon")
        if self.goal not in GOALS:
            _bad("data", "goal", self.goal, f"one of {GOALS}")
        if not 0 <= self.min_context <= self.context_length:
            _bad("data", "min_context", self.min_context, f"an int in [0, context_length={self.context_length}]")
        if self.stop_at_goal and self.goal != "dataset":
            _bad(
                "data",
                "stop_at_goal",
                self.stop_at_goal,
                "false unless goal = 'dataset' (it cuts plans where the dataset's goal changes)",
            )
        if self.plan_starts not in PLAN_STARTS:
            _bad("data", "plan_starts", self.plan_starts, f"one of {PLAN_STARTS}")
        if self.plan_starts in ("new_goal", "context_goal") and self.goal != "dataset":
            _bad(
                "data",
                "plan_starts",
                self.plan_starts,
                "'any' unless goal = 'dataset' (new goals are read from the dataset's goal field)",
            )
        if self.episodes < 0:
            _bad("data", "episodes", self.episodes, "0 (all episodes) or a positive number of episodes")


@dataclass(frozen=True)
class ModelConfig:
    """Which planning model to build; the `*_args` tables are passed to the model's own config classes."""

    kind: str = "pomdiffuser"
    memory: str = "ssm"  # a name in components.MEMORIES; kind = "pomdiffuser" only
    planner: str = "transformer"  # a name in components.PLANNERS; kind = "pomdiffuser" / "null"
    memory_args: dict = field(default_factory=dict)  # fields of the memory's config class
    planner_args: dict = field(default_factory=dict)  # fields of the planner's config class
    diffusion: dict = field(default_factory=dict)  # DiffusionConfig
    # InverseDynamicsConfig and `weight`, its loss weight (default 1); absent: no inverse dynamics
    # (a model that plans its actions itself)
    inverse_dynamics: dict | None = None
    # AutoencoderConfig and `steps`, stage 1's autoencoder-only training steps: set for latent-level
    # planning (section 3.4)
    autoencoder: dict | None = None
    args: dict = field(default_factory=dict)  # extra fields of the model config (homogeneous / autoregressive)

    def __post_init__(self) -> None:
        # the tables as they are now: a kind or memory registered before the config is read is allowed
        if self.kind not in MODEL_KINDS:
            _bad("model", "kind", self.kind, f"one of {tuple(MODEL_KINDS)}")
        kind = MODEL_KINDS[self.kind]
        if self.memory not in MEMORIES:
            _bad("model", "memory", self.memory, f"one of {tuple(MEMORIES)}")
        if self.planner not in PLANNERS:
            _bad("model", "planner", self.planner, f"one of {tuple(PLANNERS)}")
        if self.inverse_dynamics is not None:
            weight = self.inverse_dynamics.get("weight", 1.0)
            if not _type_ok(weight, float) or not 0 <= weight < math.inf:
                _bad("model.inverse_dynamics", "weight", weight, "a non-negative loss weight")
        if self.autoencoder is not None and not kind.latent_planning:
            _bad(
                "model",
                "autoencoder",
                self.autoencoder,
                f"unset: latent planning needs kind {_either(MODEL_KINDS.names_where(lambda k: k.latent_planning))}, "
                f"not {self.kind!r}",
            )
        if self.autoencoder is not None:
            steps = self.autoencoder.get("steps", 0)
            if not _type_ok(steps, int) or not 1 <= steps <= MAX_CONFIG_INT:
                _bad(
                    "model.autoencoder",
                    "steps",
                    steps,
                    "a positive number of stage-1 steps (the autoencoder alone, then frozen)",
                )

    @property
    def inverse_dynamics_weight(self) -> float:
        """The inverse dynamics loss weight ([model.inverse_dynamics] weight, default 1)."""
        return float((self.inverse_dynamics or {}).get("weight", 1.0))

    @property
    def autoencoder_steps(self) -> int:
        """Stage 1's autoencoder-only steps ([model.autoencoder] steps; 0 without an autoencoder)."""
        return int((self.autoencoder or {}).get("steps", 0))


@dataclass(frozen=True)
class TrainConfig:
    """Optimizer, schedule, budget and seed of one training run (AdamW's other settings: training.loop)."""

    steps: int = 10_000
    batch_size: int = 64
    lr: float = 2e-4
    warmup_steps: int = 500  # then a cosine decays the rate to lr * loop.MIN_LR_RATIO at `steps`
    grad_clip: float = 1.0  # max global gradient norm (0 disables clipping)
    ema_decay: float = 0.995  # the EMA weights are what the agent plays (0 disables the EMA)
    seed: int = 0

    def __post_init__(self) -> None:
        _positive(self, "steps", "batch_size")
        if self.lr <= 0:
            _bad("train", "lr", self.lr, "a positive learning rate")
        if not 0 <= self.ema_decay < 1:
            _bad("train", "ema_decay", self.ema_decay, "a float in [0, 1)")
        if self.warmup_steps < 0 or self.grad_clip < 0:
            _bad("train", "warmup_steps/grad_clip", (self.warmup_steps, self.grad_clip), "non-negative values")


@dataclass(frozen=True)
class PlanConfig:
    """How the trained agent samples a plan (GaussianDiffusion.sample options) and which one it plays."""

    method: str = "ddim"
    steps: int = 20  # denoising steps (<= the model's diffusion num_steps)
    eta: float = 0.0
    temperature: float = 1.0
    selection: SelectionConfig | None = None  # best-of-N ([plan.selection]); None: play the one sample

    def __post_init__(self) -> None:
        if self.method not in ("ddim", "ddpm"):
            _bad("plan", "method", self.method, "'ddim' or 'ddpm'")
        _positive(self, "steps")


@dataclass(frozen=True)
class ExperimentConfig:
    """One experiment: what to train on, what to train, how, and how it plans."""

    name: str
    data: DataConfig
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    plan: PlanConfig = field(default_factory=PlanConfig)

    def to_dict(self) -> dict:
        """Plain dict (TOML/JSON-able, tuples as lists), the inverse of `config_from_mapping`."""
        return _plain(dataclasses.asdict(self))

    def with_overrides(self, **tables: dict) -> ExperimentConfig:
        """A copy with some fields replaced, e.g. with_overrides(train={"steps": 10})."""
        d = self.to_dict()
        for table, values in tables.items():
            if table == "name":
                d["name"] = values
                continue
            if table not in d or not isinstance(d[table], dict):
                raise InvalidTrainConfig(
                    f"override table {table!r} is not one of {sorted(k for k in d if k != 'name')}."
                )
            d[table] = {**d[table], **values}
        return config_from_mapping(d)


@dataclass(frozen=True)
class ConfigFile:
    """What a config file says: the experiment, and the [run] options it is trained with."""

    experiment: ExperimentConfig
    run: RunOptions

    def with_overrides(self, **tables: dict) -> ConfigFile:
        """A copy with some keys replaced, e.g. with_overrides(train={"steps": 10}, run={"device": "cpu"})."""
        run = tables.pop("run", None)
        experiment = self.experiment.with_overrides(**tables) if tables else self.experiment
        options = run_options_from_mapping({**dataclasses.asdict(self.run), **run}) if run else self.run
        return ConfigFile(experiment, options)


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items() if v is not None}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def _either(names: tuple[str, ...]) -> str:
    """Names as a message lists the allowed ones: 'a' or 'b'."""
    return " or ".join(repr(n) for n in names)


def _bad(table: str, key: str, value: Any, expected: str) -> NoReturn:
    raise InvalidTrainConfig(f"[{table}] {key} = {value!r} is invalid: expected {expected}.")


MAX_CONFIG_INT = 10**9  # a count above this is a typo, not a run: refused before anything loops on it


def _positive(cfg: Any, *names: str) -> None:
    table = {DataConfig: "data", TrainConfig: "train", PlanConfig: "plan"}.get(type(cfg), type(cfg).__name__)
    for n in names:
        v = getattr(cfg, n)
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            _bad(table, n, v, "a positive integer")
        if v > MAX_CONFIG_INT:
            _bad(table, n, v, f"a positive integer up to {MAX_CONFIG_INT:,}")


def _other_table(table: str, key: str) -> str | None:
    """The table that has `key`, when it is not `table` (a key written in the wrong table)."""
    tables = {
        "data": DataConfig,
        "model": ModelConfig,
        "train": TrainConfig,
        "plan": PlanConfig,
        "plan.selection": SelectionConfig,
        "run": RunOptions,
    }
    return next(
        (t for t, cls in tables.items() if t != table and key in {f.name for f in dataclasses.fields(cls)}), None
    )


def _check_types(cls: type, table: str, raw: dict) -> dict:
    """Reject unknown keys and values of the wrong type, naming the key and the table."""
    hints = get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    out = {}
    for key, value in raw.items():
        if key not in hints:
            other = _other_table(table, key)
            if other is not None:
                raise InvalidTrainConfig(f"[{table}] has no key {key!r}: it is a key of [{other}]; write it there.")
            raise InvalidTrainConfig(f"[{table}] has unknown key {key!r}; expected some of {names}.")
        want = hints[key]
        ok = _type_ok(value, want)
        if not ok:
            raise InvalidTrainConfig(f"[{table}] {key} = {value!r} has the wrong type: expected {want}.")
        if want == (SelectionConfig | None) and value is not None:
            value = SelectionConfig(**_check_types(SelectionConfig, f"{table}.{key}", value))
        elif want in (float, float | None) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        out[key] = value
    return out


def _type_ok(value: Any, want: Any) -> bool:
    if want is bool:
        return isinstance(value, bool)
    if want is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if want is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if want is str:
        return isinstance(value, str)
    if want is dict:
        return isinstance(value, dict)
    if want in (dict | None, SelectionConfig | None):
        return value is None or isinstance(value, dict)
    return True


def _check_numbers(raw: Any, source: str, where: str = "") -> None:
    """Every number of a config, in any table, bounded: ints up to MAX_CONFIG_INT in size (seeds up to
    2**63), floats finite; a config is untrusted input, and a typo must not become a run that never ends."""
    items = raw.items() if isinstance(raw, dict) else enumerate(raw) if isinstance(raw, list) else []
    for key, value in items:
        name = f"{where}.{key}" if where else str(key)
        if isinstance(value, (dict, list)):
            _check_numbers(value, source, name)
        elif isinstance(value, bool):
            continue
        elif isinstance(value, int):
            bound = 2**63 - 1 if "seed" in str(key) else MAX_CONFIG_INT
            if abs(value) > bound:
                raise InvalidTrainConfig(f"{source}: {name} = {value} is out of range; expected at most {bound:,}.")
        elif isinstance(value, float) and not math.isfinite(value):
            raise InvalidTrainConfig(f"{source}: {name} = {value} is not a finite number; give a finite one.")


def config_from_mapping(raw: dict, source: str = "<dict>") -> ExperimentConfig:
    """Validate a parsed TOML mapping into an `ExperimentConfig`; raise InvalidTrainConfig naming the bad key."""
    tables = {"data": DataConfig, "model": ModelConfig, "train": TrainConfig, "plan": PlanConfig}
    unknown = set(raw) - set(tables) - {"name"}
    if unknown:
        raise InvalidTrainConfig(
            f"{source}: unknown top-level key(s) {sorted(unknown)}; expected 'name' and the tables {sorted(tables)}."
        )
    _check_numbers(raw, source)
    if "name" not in raw or not isinstance(raw["name"], str) or not raw["name"]:
        raise InvalidTrainConfig(
            f"{source}: missing top-level key 'name' (a string naming the run, e.g. name = \"maze-ssm\")."
        )
    if "data" not in raw:
        raise InvalidTrainConfig(f"{source}: missing table [data] (dataset, context_length, horizon).")
    built: dict[str, Any] = {"name": raw["name"]}
    for table, cls in tables.items():
        values = raw.get(table, {})
        if not isinstance(values, dict):
            raise InvalidTrainConfig(f"{source}: '{table}' must be a table ([{table}]), got {type(values).__name__}.")
        try:
            kwargs = _check_types(cls, table, values)
        except InvalidTrainConfig as e:
            raise InvalidTrainConfig(f"{source}: {e}") from None
        required = [
            f.name
            for f in dataclasses.fields(cls)
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        ]
        missing = [r for r in required if r not in kwargs]
        if missing:
            raise InvalidTrainConfig(f"{source}: [{table}] is missing required key(s) {missing}.")
        try:
            built[table] = cls(**kwargs)
        except InvalidTrainConfig as e:
            raise InvalidTrainConfig(f"{source}: {e}") from None
    return ExperimentConfig(**built)


def run_options_from_mapping(raw: Any, source: str = "<dict>") -> RunOptions:
    """Validate a config file's [run] table into `RunOptions`; raise InvalidTrainConfig naming the bad key."""
    if not isinstance(raw, dict):
        raise InvalidTrainConfig(f"{source}: 'run' must be a table ([run]), got {type(raw).__name__}.")
    _check_numbers(raw, source, "run")
    try:
        return RunOptions(**_check_types(RunOptions, "run", raw))
    except InvalidTrainConfig as e:
        raise InvalidTrainConfig(f"{source}: {e}") from None


def config_file_from_mapping(raw: dict, source: str = "<dict>") -> ConfigFile:
    """Validate a config file's mapping: the experiment tables and its [run] table (default options)."""
    experiment = {k: v for k, v in raw.items() if k != "run"}
    return ConfigFile(config_from_mapping(experiment, source), run_options_from_mapping(raw.get("run", {}), source))


def read_config(path: str | Path, sets: Sequence[str] = ()) -> ConfigFile:
    """Read and validate a TOML config file, its `base` chain merged in (see `resolve_config_file`):
    a path, or the name of a shipped config (``memorymaze2d-9x9-ssm-cpu.toml`` or
    ``baselines/configs/memorymaze2d-9x9-ssm-cpu.toml`` where no such file is here: the copy in the
    installed wheel). `sets`: the command line's ``--set TABLE.KEY=VALUE`` assignments, applied
    over the file before it is validated (see `apply_sets`)."""
    path = shipped_config(path)
    return config_file_from_mapping(apply_sets(resolve_config_file(path), sets), str(path))


def load_config(path: str | Path, sets: Sequence[str] = ()) -> ExperimentConfig:
    """The experiment of a config file (its [run] table validated too, then left out; see `read_config`)."""
    return read_config(path, sets).experiment


_BARE_WORD = re.compile(r"[A-Za-z0-9_.:/+-]+")


def apply_sets(raw: dict, sets: Sequence[str]) -> dict:
    """`raw` with each ``TABLE.KEY=VALUE`` assignment applied in order (``--set train.batch_size=2``).

    VALUE is TOML (``2``, ``true``, ``[1, 2]``, ``{dim = 32}``, ``"text"``); a bare word such as
    ``smnist-3.5k`` is read as a string. An assignment replaces the key's value, a table included;
    ``model.memory_args.d_model=32`` sets one key of a table and keeps the rest. The result is
    validated like a file, so an unknown key is refused naming the keys its table accepts.
    """
    out = _merge_tables({}, raw)
    for item in sets:
        key, sep, text = item.partition("=")
        path = key.strip().split(".")
        if not sep or not all(path):
            raise InvalidTrainConfig(
                f"--set {item!r} is invalid: expected TABLE.KEY=VALUE, e.g. --set train.batch_size=2."
            )
        value = _set_value(item, text.strip())
        table = out
        for i, part in enumerate(path[:-1]):
            inner = table.get(part)
            if inner is None:
                inner = table[part] = {}
            elif not isinstance(inner, dict):
                where = ".".join(path[: i + 1])
                raise InvalidTrainConfig(f"--set {item!r} is invalid: {where} is a value, not a table.")
            else:
                inner = table[part] = dict(inner)
            table = inner
        table[path[-1]] = value
    return out


def _set_value(item: str, text: str) -> Any:
    """The value of one --set assignment: TOML, or a bare word as a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if _BARE_WORD.fullmatch(text):
            return text
        raise InvalidTrainConfig(
            f"--set {item!r} is invalid: {text!r} is not a TOML value; quote a string "
            f"(--set 'data.dataset=\"smnist-3.5k\"') or write a number, true/false, [list] or {{table}}."
        ) from None


def resolve_config_file(path: str | Path) -> dict:
    """The raw mapping of a config file with its `base` chain merged in, `base` itself removed.

    `base = "other.toml"` (relative to the file's folder) names the config this one overrides: tables
    merge recursively and the file's own keys win; `name` is never inherited. Bases may have bases;
    a cycle is refused, naming the chain.
    """
    chain: list[Path] = []
    layers: list[dict] = []
    here = Path(path)
    while True:
        key = here.resolve()
        if key in chain:
            names = " -> ".join(p.name for p in [*chain, key])
            raise InvalidTrainConfig(f"{path}: the base chain {names} is a cycle; remove one of its `base` keys.")
        chain.append(key)
        raw = read_toml(
            here,
            InvalidTrainConfig,
            "config file" if len(chain) == 1 else f"base config of {path}",
            missing="see baselines/configs/ for the shipped configs",
        )
        layers.append(raw)
        base = raw.get("base")
        if base is None:
            break
        if not isinstance(base, str) or not base:
            raise InvalidTrainConfig(
                f"{here}: base = {base!r} is invalid: expected a config file name relative to {here.parent}."
            )
        here = here.parent / base
    merged: dict = {}
    for raw in reversed(layers[1:]):
        merged = _merge_tables(merged, {k: v for k, v in raw.items() if k not in ("base", "name")})
    merged = _merge_tables(merged, {k: v for k, v in layers[0].items() if k != "base"})
    return merged


def _merge_tables(base: dict, child: dict) -> dict:
    """`base` with `child`'s keys over it; a table in both merges recursively."""
    out = dict(base)
    for key, value in child.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _merge_tables(out[key], value)
        else:
            out[key] = value
    return out


def shipped_config(path: str | Path) -> Path:
    """`path` if it exists, else the shipped config of that file name (with or without .toml), if any."""
    from pomdp_plan_bench.resources import shipped

    path = Path(path)
    if path.exists():
        return path
    name = path.name if path.suffix == ".toml" else f"{path.name}.toml"
    candidate = shipped("configs") / name
    return candidate if candidate.is_file() else path


def parse_config_file(text: str, source: str = "<string>") -> ConfigFile:
    """Validate a TOML string (e.g. the quickstart's embedded config), its [run] table included."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InvalidTrainConfig(f"{source} is not valid TOML: {e}.") from None
    if "base" in raw:
        raise InvalidTrainConfig(
            f"{source}: base = {raw['base']!r} needs a config file to be relative to; load the file with load_config."
        )
    return config_file_from_mapping(raw, source)


def parse_config(text: str, source: str = "<string>") -> ExperimentConfig:
    """The experiment of a TOML string (see `parse_config_file`)."""
    return parse_config_file(text, source).experiment
