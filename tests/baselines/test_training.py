"""The training loop: configs, checkpoints, CSV logs, exact resume, falling loss."""

from __future__ import annotations

import csv
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from training_fixtures import minari_session_root, tiny_config, tiny_run  # noqa: F401

from pomdiffuser.layers import ActionSpec
from pomdiffuser.training import build_model, load_config, lr_factor, parse_config, train
from pomdp_plan_bench.errors import InvalidTrainConfig

CONFIGS = sorted((Path(__file__).resolve().parents[2] / "baselines" / "configs").glob("*.toml"))  # bases/ not included
MINIMAL = '[data]\ndataset = "memorymaze2d-9x9-mini"\ncontext_length = 4\nhorizon = 4\n'


def test_every_shipped_config_parses_and_builds():
    assert len(CONFIGS) >= 10
    for path in CONFIGS:
        cfg = load_config(path)
        action = ActionSpec(discrete=not cfg.data.dataset.startswith(("smnist", "blindcolor")), n=4)
        model = build_model(
            cfg.model,
            obs_dim=8,
            action=action,
            goal_dim=0 if cfg.data.goal == "none" else 4,
            horizon=cfg.data.horizon,
        )
        assert sum(p.numel() for p in model.parameters()) > 0, path.name
        assert path.stem == cfg.name, f"{path.name}: name = {cfg.name!r} should match the file name"


@pytest.mark.parametrize(
    ("text", "names"),
    [
        ('name = "x"\n' + MINIMAL + "[train]\nstep = 3\n", ["[train]", "'step'", "steps"]),
        ('name = "x"\n' + MINIMAL + '[train]\nlr = "fast"\n', ["[train]", "lr", "wrong type"]),
        ('name = "x"\n' + MINIMAL.replace("horizon = 4", "horizon = 0"), ["[data]", "horizon"]),
        ('name = "x"\n' + MINIMAL + "[train]\nsteps = 100000000000000000000000\n", ["train.steps", "at most"]),
        ('name = "x"\n' + MINIMAL + "[train]\nlr = inf\n", ["train.lr", "finite"]),
        ('name = "x"\n' + MINIMAL + "[model.planner_args]\nd_model = 10000000000\n", ["planner_args.d_model"]),
        ('name = "x"\n' + MINIMAL + '[model]\nmemory = "lstm"\n', ["[model]", "memory", "lstm"]),
        ('name = "x"\n', ["[data]"]),
        (MINIMAL, ["name"]),
        ('name = "x"\n' + MINIMAL + "[optim]\nlr = 1\n", ["optim"]),
        (
            'name = "x"\n' + MINIMAL + 'goal = "hindsight"\nstop_at_goal = true\n',
            ["[data]", "stop_at_goal", "goal = 'dataset'"],
        ),
        ('name = "x"\n' + MINIMAL + 'plan_starts = "goal"\n', ["[data]", "plan_starts", "new_goal"]),
    ],
)
def test_bad_config_names_the_key(text, names):
    with pytest.raises(InvalidTrainConfig) as e:
        parse_config(text)
    for n in names:
        assert n in str(e.value)


def test_unknown_sub_config_key_is_named_when_building():
    cfg = parse_config('name = "x"\n' + MINIMAL + "[model.memory_args]\nwidth = 3\n")
    with pytest.raises(InvalidTrainConfig, match=r"model\.memory_args.*width"):
        build_model(cfg.model, 8, ActionSpec(True, 4), 0, 4)


def test_an_unknown_diffusion_objective_is_named_when_building():
    cfg = parse_config('name = "x"\n' + MINIMAL + '[model.diffusion]\nobjective = "score"\n')
    with pytest.raises(InvalidTrainConfig, match=r"model\.diffusion.*objective 'score'.*'x0'"):
        build_model(cfg.model, 8, ActionSpec(True, 4), 0, 4)


def test_lr_schedule_warms_up_then_decays_to_the_floor():
    assert lr_factor(0, 10, 100, 0.1) == pytest.approx(0.1)
    assert lr_factor(9, 10, 100, 0.1) == pytest.approx(1.0)
    assert lr_factor(10, 10, 100, 0.1) == pytest.approx(1.0)
    assert lr_factor(100, 10, 100, 0.1) == pytest.approx(0.1)
    mid = [lr_factor(s, 10, 100, 0.1) for s in range(10, 101)]
    assert all(a >= b for a, b in zip(mid, mid[1:]))


def test_a_short_run_writes_checkpoint_and_csv(tmp_path, minari_session_root):
    result = train(tiny_config(tmp_path / "run", steps=6), tiny_run(tmp_path / "run"), progress=False)
    assert result.step == 6 and not result.stopped_early
    assert (tmp_path / "run" / "model.pt").exists() and (tmp_path / "run" / "train_state.pt").exists()
    rows = list(csv.DictReader(open(tmp_path / "run" / "log.csv")))
    assert [int(r["step"]) for r in rows] == [2, 4, 6]
    assert {"loss", "diffusion", "inverse_dynamics", "lr", "grad_norm"} <= set(rows[0])
    blob = torch.load(tmp_path / "run" / "model.pt", weights_only=True)
    assert blob["step"] == 6 and blob["class"] == "POMDiffuser" and blob["layout"]["goal"] == "dataset"


def test_the_minutes_budget_counts_training_not_the_data_build(tmp_path, minari_session_root, monkeypatch):
    # a dataset built by the run ([run] build = true) can take longer than max_minutes; the budget is for the steps
    import pomdiffuser.training.loop as loop

    load = loop._load_in_turn

    def slow_load(*args, **kwargs):
        time.sleep(2.0)
        return load(*args, **kwargs)

    monkeypatch.setattr(loop, "_load_in_turn", slow_load)
    cfg = tiny_config(tmp_path / "budget", steps=6)
    result = train(cfg, tiny_run(tmp_path / "budget", max_minutes=1 / 60), progress=False)  # 1 s < the load
    assert result.step > 0
    assert result.seconds >= 2.0  # the call's wall time still counts everything


def test_a_cpu_run_leaves_the_process_floating_point_state_as_it_found_it(tmp_path, minari_session_root):
    # training flushes float32 denormals for speed; the setting is process state others rely on
    denormal = torch.tensor([1e-39], dtype=torch.float32)
    assert (denormal * 1.0).item() != 0.0
    train(tiny_config(tmp_path / "ftz", steps=2), tiny_run(tmp_path / "ftz"), progress=False)
    assert (denormal * 1.0).item() != 0.0
    assert np.nextafter(np.float32(0), np.float32(1)) * np.float32(1) != 0  # numpy sees denormals too


@pytest.mark.parametrize("threads", [1, 2])  # the CPU configs run on every core torch is given
def test_resume_equals_an_uninterrupted_run(tmp_path, minari_session_root, threads):
    def run(name: str):
        return tiny_run(tmp_path / name, torch_threads=threads)

    full = train(tiny_config(tmp_path / "full", steps=8), run("full"), progress=False)
    part = train(tiny_config(tmp_path / "split", steps=8), run("split"), progress=False, stop_after=3)
    assert part.step == 3 and part.stopped_early
    resumed = train(tiny_config(tmp_path / "split", steps=8), run("split"), progress=False)
    assert resumed.step == 8
    a = torch.load(full.out_dir / "train_state.pt", weights_only=True)
    b = torch.load(resumed.out_dir / "train_state.pt", weights_only=True)
    for key in ("model", "ema"):
        for name, value in a[key].items():
            assert torch.equal(value, b[key][name]), f"{key}.{name} differs after resuming"
    rows = list(csv.DictReader(open(resumed.out_dir / "log.csv")))
    assert int(rows[-1]["step"]) == 8


@pytest.mark.parametrize("kind", ["pomdiffuser", "null", "homogeneous", "autoregressive"])
def test_every_model_kind_trains(tmp_path, minari_session_root, kind):
    result = train(tiny_config(tmp_path / kind, steps=2, kind=kind), tiny_run(tmp_path / kind), progress=False)
    assert result.step == 2 and torch.isfinite(torch.tensor(result.loss))


def test_the_loss_falls_on_a_tiny_dataset(tmp_path, minari_session_root):
    cfg = tiny_config(tmp_path / "fall", steps=120).with_overrides(train={"lr": 2e-3})
    train(cfg, tiny_run(tmp_path / "fall", log_every=20), progress=False)
    losses = [float(r["loss"]) for r in csv.DictReader(open(tmp_path / "fall" / "log.csv"))]
    assert losses[-1] < 0.75 * losses[0], losses


class FakeSummaryWriter:
    """Stands in for torch.utils.tensorboard.SummaryWriter (tensorboard is not a dependency)."""

    made: list[FakeSummaryWriter] = []

    def __init__(self, log_dir: str) -> None:
        self.log_dir, self.scalars, self.closed = log_dir, [], False
        FakeSummaryWriter.made.append(self)

    def add_scalar(self, tag: str, value: float, step: int) -> None:
        self.scalars.append((tag, value, step))

    def close(self) -> None:
        self.closed = True


def test_tensorboard_logging_writes_every_csv_column(tmp_path, minari_session_root, monkeypatch):
    import types

    fake = types.ModuleType("torch.utils.tensorboard")
    fake.SummaryWriter = FakeSummaryWriter
    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", fake)
    FakeSummaryWriter.made.clear()
    train(tiny_config(tmp_path / "tb", steps=4), tiny_run(tmp_path / "tb", tensorboard=True), progress=False)
    (writer,) = FakeSummaryWriter.made
    assert writer.log_dir == str(tmp_path / "tb" / "tensorboard") and writer.closed
    rows = list(csv.DictReader(open(tmp_path / "tb" / "log.csv")))
    for row in rows:
        logged = {tag: value for tag, value, step in writer.scalars if step == int(row["step"])}
        assert set(logged) == set(row) - {"step"}
        assert logged["loss"] == pytest.approx(float(row["loss"]), rel=1e-5)


def test_tensorboard_missing_falls_back_to_csv(tmp_path, minari_session_root, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)  # import raises ImportError
    result = train(
        tiny_config(tmp_path / "notb", steps=2), tiny_run(tmp_path / "notb", tensorboard=True), progress=False
    )
    assert result.step == 2 and (tmp_path / "notb" / "log.csv").exists()
    assert "pip install tensorboard" in capsys.readouterr().out


def test_the_run_folder_records_the_torch_threads_a_run_used(tmp_path, minari_session_root):
    import json

    import torch

    train(tiny_config(tmp_path / "default", steps=2), tiny_run(tmp_path / "default"), progress=False)
    recorded = json.loads((tmp_path / "default" / "config.json").read_text())["run"]["torch_threads"]
    assert recorded == torch.get_num_threads() >= 1  # 0 in the config leaves torch's count, which is recorded
    train(tiny_config(tmp_path / "two", steps=2), tiny_run(tmp_path / "two", torch_threads=2), progress=False)
    assert json.loads((tmp_path / "two" / "config.json").read_text())["run"]["torch_threads"] == 2
    assert torch.get_num_threads() == 2


def test_the_train_command_overrides_the_seed_steps_and_any_key_by_set(tmp_path, minari_session_root):
    import json

    from training_fixtures import tiny_config_text
    from typer.testing import CliRunner

    from pomdp_plan_bench.cli import app

    path = tmp_path / "tiny.toml"
    path.write_text(tiny_config_text(tmp_path / "unused", steps=50))
    out = tmp_path / "seed3"
    args = ["train", str(path), "--out", str(out), "--seed", "3", "--steps", "2", "--set", "train.lr=0.005"]
    result = CliRunner().invoke(app, [*args, "--set", "model.planner_args.num_layers=2"])
    assert result.exit_code == 0, result.output
    saved = json.loads((out / "config.json").read_text())
    assert saved["train"]["seed"] == 3 and saved["train"]["steps"] == 2 and "step=2" in result.output
    assert saved["train"]["lr"] == 0.005 and saved["model"]["planner_args"]["num_layers"] == 2


def test_the_train_command_overrides_the_dataset_and_refuses_an_unknown_one(tmp_path, minari_session_root):
    import json

    from training_fixtures import tiny_config_text
    from typer.testing import CliRunner

    from pomdp_plan_bench.cli import app

    path = tmp_path / "tiny.toml"
    path.write_text(tiny_config_text(tmp_path / "unused", steps=50))
    out = tmp_path / "mini"
    args = ["train", str(path), "--out", str(out), "--steps", "2", "--dataset", "memorymaze2d-9x9-mini"]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    assert json.loads((out / "config.json").read_text())["data"]["dataset"] == "memorymaze2d-9x9-mini"
    import torch

    blob = torch.load(out / "model.pt", map_location="cpu", weights_only=True)
    # the provenance scoring reads: the mini card (here its first episodes, as the tiny config takes)
    assert blob["dataset_id"].startswith("pomdp-plan-bench/memorymaze2d-9x9/expert-mini") and blob[
        "dataset_id"
    ].endswith("-v2")
    bad = CliRunner().invoke(app, ["train", str(path), "--out", str(tmp_path / "bad"), "--dataset", "no-such-card"])
    assert bad.exit_code == 2 and "no-such-card" in bad.output and "Traceback" not in bad.output
    assert not (tmp_path / "bad").exists()  # nothing left behind
