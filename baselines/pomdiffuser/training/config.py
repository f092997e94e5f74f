"""Experiment configs: frozen dataclasses read from a TOML file (baselines/configs/*.toml).

A config file has four tables::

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

    [train]                              # TrainConfig: optimizer, schedule, budget, logging
    steps = 100000
    batch_size = 256

    [plan]                               # PlanConfig: how the agent samples at scoring time
    method = "ddim"
    steps = 20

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
from pomdiffuser.memory.odometry import odometry_rows
from pomdiffuser.plan_critic import FEATURES
from pomdiffuser.training.build import MODEL_KINDS
from pomdp_plan_bench.errors import InvalidModelConfig, InvalidTrainConfig
from pomdp_plan_bench.fileio import read_toml

GOALS: tuple[str, ...] = ("dataset", "hindsight", "none")
PLAN_STARTS: tuple[str, ...] = ("any", "new_goal", "context_goal", "episode_end")
DEVICES: tuple[str, ...] = ("auto", "cpu", "cuda", "mps")
PRECISIONS: tuple[str, ...] = ("auto", "fp32", "bf16")
ARRAYS: tuple[str, ...] = ("auto", "memory", "mmap")


@dataclass(frozen=True)
class DataConfig:
    """The dataset and the windows cut from it."""

    dataset: str  # card name (datasets/NAME.toml) or dataset id
    context_length: int  # L
    horizon: int  # H
    goal: str = "dataset"  # "dataset" (the expert's goal field), "hindsight" (o_{t+H}) or "none"
    min_context: int = 1  # every window has at least this many real context steps
    episodes: int = 0  # > 0: use the card's first N episodes only (built on demand as card.subset(N))
    build: bool = False  # build a missing (non-mini) dataset instead of failing; -mini cards always build
    min_std: float = 1e-2  # floor of the per-dimension std used to normalize observations
    # goal = "dataset": end each plan where the expert reaches its goal (later steps hold there), as a
    # plan-mode episode ends; without it the rest of the window follows the next, unseen, goal
    stop_at_goal: bool = False
    # "any" step, or only "new_goal" steps where a fresh goal was just drawn, "context_goal": those
    # whose goal cell the context visited (the maze's plan-mode start), or "episode_end": the plan is
    # the episode's last H steps (Blind Color Matching's)
    plan_starts: str = "any"
    # where the flat training arrays live: "memory" (read into each process), "mmap" (a cached
    # flat copy, memory-mapped, so the ranks of one machine share one page cache), "auto" (mmap
    # when several ranks train, else memory)
    arrays: str = "auto"

    def __post_init__(self) -> None:
        _positive(self, "context_length", "horizon")
        if self.arrays not in ARRAYS:
            _bad("data", "arrays", self.arrays, f"one of {ARRAYS}")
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
    inverse_dynamics: dict = field(default_factory=dict)  # InverseDynamicsConfig
    use_inverse_dynamics: bool = True
    inverse_dynamics_weight: float = 1.0
    autoencoder: dict | None = None  # AutoencoderConfig: set for latent-level planning (section 3.4)
    autoencoder_steps: int = 0  # stage 1 of latent planning: autoencoder-only training steps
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
        if self.autoencoder is not None and not kind.latent_planning:
            _bad(
                "model",
                "autoencoder",
                self.autoencoder,
                f"unset: latent planning needs kind {_either(MODEL_KINDS.names_where(lambda k: k.latent_planning))}, "
                f"not {self.kind!r}",
            )
        if self.autoencoder is not None and self.autoencoder_steps < 1:
            _bad(
                "model",
                "autoencoder_steps",
                self.autoencoder_steps,
                ">= 1 when [model.autoencoder] is set (stage 1 trains it)",
            )


@dataclass(frozen=True)
class TrainConfig:
    """Optimizer, schedule, budget, seed, device and logging of one training run."""

    steps: int = 10_000
    batch_size: int = 64
    lr: float = 2e-4
    weight_decay: float = 1e-4
    betas: tuple[float, float] = (0.9, 0.999)
    warmup_steps: int = 500
    min_lr_ratio: float = 0.1  # the cosine decays to lr * min_lr_ratio at `steps`
    grad_clip: float = 1.0  # max global gradient norm (0 disables clipping)
    ema_decay: float = 0.995  # the EMA weights are what the agent plays (0 disables the EMA)
    ema_start: int = 0  # the EMA copies the weights until this step, then averages
    seed: int = 0
    device: str = "auto"  # "auto": cuda if available, else cpu
    torch_threads: int = 0  # > 0: torch.set_num_threads (CPU runs on shared machines)
    num_workers: int = 0  # DataLoader workers; 0 samples in the training process (exact resume)
    max_minutes: float = 0.0  # > 0: stop (and checkpoint) after this many minutes of training (not data loading)
    log_every: int = 50
    checkpoint_every: int = 1000
    tensorboard: bool = False  # also log to TensorBoard (if the package is installed)
    out_dir: str = ""  # default runs/NAME
    # the global batch (`batch_size`) is split over ranks x micro_batches window streams; a rank
    # accumulates its micro-batches' gradients, so one process with micro_batches = N computes
    # the step N ranks compute
    micro_batches: int = 1
    precision: str = "auto"  # "auto": bf16 autocast (and TF32 matmuls) on CUDA, fp32 elsewhere; "fp32"; "bf16"
    compile: bool = False  # torch.compile the training loss (the first steps compile)
    dist_timeout_minutes: float = 10.0  # a collective waiting longer (a dead or stuck rank) fails the run

    def __post_init__(self) -> None:
        _positive(self, "steps", "batch_size", "log_every", "checkpoint_every", "micro_batches")
        if self.precision not in PRECISIONS:
            _bad("train", "precision", self.precision, f"one of {PRECISIONS}")
        if self.dist_timeout_minutes <= 0:
            _bad("train", "dist_timeout_minutes", self.dist_timeout_minutes, "a positive number of minutes")
        if self.lr <= 0:
            _bad("train", "lr", self.lr, "a positive learning rate")
        if not 0 <= self.ema_decay < 1:
            _bad("train", "ema_decay", self.ema_decay, "a float in [0, 1)")
        if not 0 <= self.min_lr_ratio <= 1:
            _bad("train", "min_lr_ratio", self.min_lr_ratio, "a float in [0, 1]")
        if self.warmup_steps < 0 or self.grad_clip < 0 or self.num_workers < 0 or self.max_minutes < 0:
            _bad(
                "train",
                "warmup_steps/grad_clip/num_workers/max_minutes",
                (self.warmup_steps, self.grad_clip, self.num_workers, self.max_minutes),
                "non-negative values",
            )
        if self.device not in DEVICES and not self.device.startswith("cuda:"):
            _bad("train", "device", self.device, f"one of {DEVICES} or 'cuda:N'")


@dataclass(frozen=True)
class PlanConfig:
    """How the trained agent samples a plan (GaussianDiffusion.sample options)."""

    method: str = "ddim"
    steps: int = 20  # denoising steps (<= the model's diffusion num_steps)
    eta: float = 0.0
    temperature: float = 1.0
    # Best-of-N (pomdiffuser/plan_selection.py): sample `samples` plans and play the one the agent's
    # own context contradicts least ("consistent"; needs `odometry`, one displacement per action),
    # the one a critic fitted on the training maps scores highest ("learned"; pomdiffuser/plan_critic.py,
    # its [bias, weights...] in `critic`), or the first ("first", plain sampling).
    samples: int = 1
    select: str = "first"
    odometry: tuple[tuple[float, ...], ...] = ()
    tolerance: float = 0.5  # RMS difference, in normalized units, below which two observations match
    critic: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.method not in ("ddim", "ddpm"):
            _bad("plan", "method", self.method, "'ddim' or 'ddpm'")
        _positive(self, "steps", "samples")
        if self.select not in ("first", "consistent", "learned"):
            _bad("plan", "select", self.select, "'first', 'consistent' or 'learned'")
        try:
            object.__setattr__(self, "odometry", odometry_rows(self.odometry))
        except (TypeError, ValueError, InvalidModelConfig) as e:
            _bad("plan", "odometry", self.odometry, f"rows of numbers, one per discrete action ({e})")
        if self.select in ("consistent", "learned") and not self.odometry:
            _bad(
                "plan",
                "odometry",
                self.odometry,
                f"one displacement per discrete action when select = {self.select!r} "
                "(the maze's [[-1, 0], [1, 0], [0, -1], [0, 1]])",
            )
        object.__setattr__(self, "critic", _critic_values(self.critic, self.select))
        if not self.tolerance > 0:
            _bad("plan", "tolerance", self.tolerance, "a positive number")


@dataclass(frozen=True)
class ExperimentConfig:
    """One experiment: what to train on, what to train, how, and how it plans."""

    name: str
    data: DataConfig
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    plan: PlanConfig = field(default_factory=PlanConfig)

    @property
    def out_dir(self) -> Path:
        return Path(self.train.out_dir) if self.train.out_dir else Path("runs") / self.name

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


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items() if v is not None}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    return x


def _either(names: tuple[str, ...]) -> str:
    """Names as a message lists the allowed ones: 'a' or 'b'."""
    return " or ".join(repr(n) for n in names)


def _critic_values(critic: Any, select: str) -> tuple[float, ...]:
    """[plan] critic as floats: [bias, one weight per plan_critic.FEATURES] when select = 'learned', else empty."""
    want = len(FEATURES) + 1
    fit = "fit one with benchmarks/plan_critic.py CHECKPOINT --write OUT.pt"
    if not isinstance(critic, (list, tuple)):
        _bad("plan", "critic", critic, f"a list of {want} numbers ({fit})")
    if select != "learned":
        if critic:
            _bad("plan", "critic", critic, f"no critic unless select = 'learned' ({fit})")
        return ()
    try:
        values = tuple(float(v) for v in critic)
    except (TypeError, ValueError):
        _bad("plan", "critic", critic, f"{want} numbers ({fit})")
    if len(values) != want or not all(math.isfinite(v) for v in values):
        _bad("plan", "critic", critic, f"{want} finite numbers, [bias, one weight per feature of {FEATURES}] ({fit})")
    return values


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


def _check_types(cls: type, table: str, raw: dict) -> dict:
    """Reject unknown keys and values of the wrong type, naming the key and the table."""
    hints = get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    out = {}
    for key, value in raw.items():
        if key not in hints:
            raise InvalidTrainConfig(f"[{table}] has unknown key {key!r}; expected some of {names}.")
        want = hints[key]
        ok = _type_ok(value, want)
        if not ok:
            raise InvalidTrainConfig(f"[{table}] {key} = {value!r} has the wrong type: expected {want}.")
        if key == "betas":
            value = tuple(float(v) for v in value)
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
    if want == (dict | None):
        return value is None or isinstance(value, dict)
    if want == tuple[float, float]:
        return isinstance(value, (list, tuple)) and len(value) == 2 and all(_type_ok(v, float) for v in value)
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
        kwargs = _check_types(cls, table, values)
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


def load_config(path: str | Path, sets: Sequence[str] = ()) -> ExperimentConfig:
    """Read and validate a TOML experiment config, its `base` chain merged in (see `resolve_config_file`):
    a path, or the name of a shipped config (``memorymaze2d-9x9-ssm-cpu.toml`` or
    ``baselines/configs/memorymaze2d-9x9-ssm-cpu.toml`` where no such file is here: the copy in the
    installed wheel). `sets`: the command line's ``--set TABLE.KEY=VALUE`` assignments, applied
    over the file before it is validated (see `apply_sets`)."""
    path = shipped_config(path)
    return config_from_mapping(apply_sets(resolve_config_file(path), sets), str(path))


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


def parse_config(text: str, source: str = "<string>") -> ExperimentConfig:
    """Validate a TOML string (e.g. the quickstart's embedded config)."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InvalidTrainConfig(f"{source} is not valid TOML: {e}.") from None
    if "base" in raw:
        raise InvalidTrainConfig(
            f"{source}: base = {raw['base']!r} needs a config file to be relative to; load the file with load_config."
        )
    return config_from_mapping(raw, source)
