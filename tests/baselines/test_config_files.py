"""Config files: `base` inheritance (merge, chains, cycles) and the shipped configs in baselines/configs/."""

import re
import textwrap
import tomllib
from pathlib import Path

import pytest

from pomdiffuser.training import load_config, parse_config, read_config
from pomdiffuser.training.config import resolve_config_file
from pomdp_plan_bench.errors import InvalidTrainConfig

CONFIG_DIR = Path(__file__).resolve().parents[2] / "baselines" / "configs"
CONFIGS = sorted(CONFIG_DIR.glob("*.toml"))
BASES = sorted((CONFIG_DIR / "bases").glob("*.toml"))
DOCS = Path(__file__).resolve().parents[2] / "docs"
DATA = '[data]\ndataset = "memorymaze2d-9x9-mini"\ncontext_length = 4\nhorizon = 4\n'


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_a_child_overrides_its_base_table_by_table(tmp_path: Path) -> None:
    write(
        tmp_path,
        "bases/maze.toml",
        'name = "base"\n'
        + DATA
        + "[model.planner_args]\nd_model = 32\nnum_layers = 2\n[train]\nsteps = 5\nlr = 0.01\n",
    )
    child = write(
        tmp_path,
        "child.toml",
        'base = "bases/maze.toml"\nname = "child"\n[model.planner_args]\nnum_layers = 3\n[train]\nsteps = 7\n',
    )
    cfg = load_config(child)
    assert cfg.name == "child"
    assert cfg.model.planner_args == {"d_model": 32, "num_layers": 3}
    assert (cfg.train.steps, cfg.train.lr, cfg.data.horizon) == (7, 0.01, 4)


def test_bases_chain_and_name_is_never_inherited(tmp_path: Path) -> None:
    write(tmp_path, "a.toml", 'name = "a"\n' + DATA + "[train]\nsteps = 1\nseed = 3\n")
    write(tmp_path, "sub/b.toml", 'base = "../a.toml"\nname = "b"\n[train]\nsteps = 2\n')
    c = write(tmp_path, "sub/c.toml", 'base = "b.toml"\n[train]\nbatch_size = 4\n')
    raw = resolve_config_file(c)
    assert "name" not in raw and "base" not in raw
    assert raw["train"] == {"steps": 2, "seed": 3, "batch_size": 4}
    with pytest.raises(InvalidTrainConfig, match="missing top-level key 'name'"):
        load_config(c)


def test_a_base_cycle_is_one_line_naming_the_chain(tmp_path: Path) -> None:
    write(tmp_path, "a.toml", 'base = "b.toml"\nname = "a"\n' + DATA)
    write(tmp_path, "b.toml", 'base = "c.toml"\n')
    write(tmp_path, "c.toml", 'base = "a.toml"\n')
    with pytest.raises(InvalidTrainConfig) as e:
        load_config(tmp_path / "a.toml")
    message = str(e.value)
    assert "\n" not in message and "a.toml -> b.toml -> c.toml -> a.toml" in message and "cycle" in message


@pytest.mark.parametrize(
    ("base", "names"),
    [('"missing.toml"', ["missing.toml", "does not exist"]), ("3", ["base = 3", "relative to"])],
)
def test_a_bad_base_names_itself(tmp_path: Path, base: str, names: list[str]) -> None:
    path = write(tmp_path, "x.toml", f'base = {base}\nname = "x"\n' + DATA)
    with pytest.raises(InvalidTrainConfig) as e:
        load_config(path)
    assert all(n in str(e.value) for n in names), str(e.value)


def test_a_config_string_cannot_name_a_base() -> None:
    with pytest.raises(InvalidTrainConfig, match="load_config"):
        parse_config('base = "x.toml"\nname = "x"\n' + DATA)


def test_the_configs_stay_few_and_every_base_is_used() -> None:
    # one paper-scale and one CPU config per reported (task, model with a memory); a variant (the
    # null-Diffuser, a longer context, a smaller batch) is a shipped config and its `--set` keys,
    # written in its card's train_command, or a `base = ...` override on its docs page
    assert len(CONFIGS) < 30, [p.name for p in CONFIGS]
    named = {(p.parent / base_of(p)).resolve() for p in CONFIGS if base_of(p)}
    assert {p.resolve() for p in BASES} <= named, "a file in baselines/configs/bases/ that no config names"


def base_of(path: Path) -> str:
    return tomllib.loads(path.read_text()).get("base", "")


def test_every_config_loads() -> None:
    for path in CONFIGS:
        assert load_config(path).name == path.stem, path.name


@pytest.mark.parametrize(
    ("name", "values"),
    [
        # the learning-curve runs train from these right now: what they resolve to must not move
        (
            "memorymaze2d-9x9-tf-odometry-cpu",
            {"plan_starts": "context_goal", "steps": 24000, "batch": 32, "lr": 1e-3, "memory": "transformer"},
        ),
        ("memorymaze2d-9x9-ssm-cpu", {"plan_starts": "context_goal", "steps": 24000, "batch": 32, "memory": "ssm"}),
        ("memorymaze2d-9x9-ssm", {"plan_starts": "context_goal", "steps": 100000, "batch": 256}),
        ("smnist-1.5k-tf-carry-cpu", {"horizon": 784, "batch": 8, "goal": "none"}),
        ("blindcolormatching-ssm-cpu", {"batch": 8, "memory": "ssm"}),
    ],
)
def test_shipped_configs_resolve_to_their_known_values(name: str, values: dict) -> None:
    cfg = load_config(CONFIG_DIR / f"{name}.toml")
    got = {
        "plan_starts": cfg.data.plan_starts,
        "horizon": cfg.data.horizon,
        "goal": cfg.data.goal,
        "steps": cfg.train.steps,
        "batch": cfg.train.batch_size,
        "lr": cfg.train.lr,
        "memory": cfg.model.memory,
        "kind": cfg.model.kind,
    }
    assert {k: got[k] for k in values} == values


def _override_snippets() -> list:
    found = []
    for page in sorted(DOCS.glob("*.md")):
        for i, body in enumerate(re.findall(r"```toml\n(.*?)```", page.read_text(), re.S)):
            if "base = " in body:
                found.append(pytest.param(textwrap.dedent(body), id=f"{page.name}#{i}"))
    return found


@pytest.mark.parametrize("snippet", _override_snippets())
def test_the_documented_overrides_load_beside_the_shipped_configs(snippet: str, tmp_path: Path) -> None:
    raw = tomllib.loads(snippet)
    text = snippet.replace(f'"{raw["base"]}"', f'"{(CONFIG_DIR / raw["base"]).as_posix()}"')
    cfg = load_config(write(tmp_path, f"{raw['name']}.toml", text))
    assert cfg.name == raw["name"]


def test_set_assigns_keys_over_the_file_and_a_table_value_replaces_the_table(tmp_path: Path) -> None:
    path = write(tmp_path, "x.toml", 'name = "x"\n' + DATA + "[model.planner_args]\nd_model = 32\nnum_layers = 2\n")
    cfg = load_config(
        path,
        [
            "train.batch_size=2",
            "data.dataset=smnist-3.5k",
            "model.planner_args.num_layers=3",
            "model.memory_args={d_model = 16, num_layers = 1}",
            "plan.selection.odometry=[[-1, 0], [1, 0]]",
            "run.compile=true",
        ],
    )
    assert (cfg.train.batch_size, cfg.data.dataset) == (2, "smnist-3.5k")
    assert read_config(path, ["run.compile=true"]).run.compile
    assert cfg.model.planner_args == {"d_model": 32, "num_layers": 3}
    assert cfg.model.memory_args == {"d_model": 16, "num_layers": 1}
    assert cfg.plan.selection is not None and cfg.plan.selection.odometry == ((-1.0, 0.0), (1.0, 0.0))
    cfg = load_config(path, ["model.planner_args={num_layers = 1}"])
    assert cfg.model.planner_args == {"num_layers": 1}


@pytest.mark.parametrize(
    ("item", "names"),
    [
        ("train", ["TABLE.KEY=VALUE"]),
        ("train.=3", ["TABLE.KEY=VALUE"]),
        ("data.dataset=a b", ["'a b'", "not a TOML value", "quote a string"]),
        ("train.steps.x=1", ["train.steps is a value, not a table"]),
        ("train.bogus=1", ["unknown key 'bogus'", "batch_size"]),
        ("train.batch_size=x", ["batch_size = 'x'", "wrong type"]),
    ],
)
def test_a_bad_set_is_one_line_naming_it(tmp_path: Path, item: str, names: list[str]) -> None:
    path = write(tmp_path, "x.toml", 'name = "x"\n' + DATA + "[train]\nsteps = 5\n")
    with pytest.raises(InvalidTrainConfig) as e:
        load_config(path, [item])
    message = str(e.value)
    assert "\n" not in message and all(n in message for n in names), message


@pytest.mark.parametrize(
    ("item", "fix"),
    [
        ("train.device=cpu", "[train] has no key 'device': it is a key of [run]"),
        ("data.build=true", "[data] has no key 'build': it is a key of [run]"),
        ("plan.samples=4", "[plan] has no key 'samples': it is a key of [plan.selection]"),
        ("run.steps=5", "[run] has no key 'steps': it is a key of [train]"),
        ("model.use_inverse_dynamics=false", "[model] has unknown key 'use_inverse_dynamics'; expected some of"),
        ("train.betas=[0.9, 0.99]", "[train] has unknown key 'betas'"),
        ("run.devices=cpu", "[run] has unknown key 'devices'"),
    ],
)
def test_a_key_in_the_wrong_table_names_the_right_one(item: str, fix: str, tmp_path: Path) -> None:
    path = write(tmp_path, "x.toml", 'name = "x"\n' + DATA)
    with pytest.raises(InvalidTrainConfig, match=re.escape(fix)) as e:
        read_config(path, [item])
    assert "\n" not in str(e.value)


def test_run_options_come_from_the_run_table_and_stay_out_of_the_experiment(tmp_path: Path) -> None:
    path = write(tmp_path, "x.toml", 'name = "x"\n' + DATA + '[run]\ndevice = "cpu"\ncheckpoint_every = 7\n')
    config = read_config(path, ["run.micro_batches=2"])
    assert (config.run.device, config.run.checkpoint_every, config.run.micro_batches) == ("cpu", 7, 2)
    assert "run" not in config.experiment.to_dict() and load_config(path) == config.experiment
