"""`train` refuses a run folder it cannot resume: another model's run, a lost or garbled
train_state.pt; and a context longer than the dataset's episodes (one line, exit 2)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

sys.path.insert(0, str(Path(__file__).resolve().parent))
from training_fixtures import minari_session_root, tiny_config_text  # noqa: F401

from pomdp_plan_bench.cli import app


def _config(tmp_path: Path, name: str = "tiny.toml", **replace: str) -> Path:
    text = tiny_config_text(tmp_path / "unused", steps=2)
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / name
    path.write_text(text)
    return path


def _train(config: Path, out: Path):
    return CliRunner().invoke(app, ["train", str(config), "--out", str(out)])


def _fails_cleanly(result, *words: str) -> None:
    text = result.output.strip()
    assert result.exit_code == 2, text
    assert "Traceback" not in text and len(text.splitlines()) == 1 and text.startswith("error:"), text
    for word in words:
        assert word in text, text


@pytest.fixture()
def finished_run(tmp_path, minari_session_root):
    config, out = _config(tmp_path), tmp_path / "run"
    result = _train(config, out)
    assert result.exit_code == 0, result.output
    return config, out


def test_training_another_model_into_a_run_folder_is_refused(tmp_path, finished_run):
    _, out = finished_run
    other = _config(
        tmp_path, "other.toml", **{"[model.planner_args]\nd_model = 32": "[model.planner_args]\nd_model = 48"}
    )
    before = (out / "model.pt").read_bytes()
    _fails_cleanly(_train(other, out), "another model", "planner_args", "fresh --out")
    assert (out / "model.pt").read_bytes() == before


def test_a_missing_train_state_does_not_restart_over_model_pt(finished_run):
    config, out = finished_run
    (out / "train_state.pt").unlink()
    before = (out / "model.pt").read_bytes()
    _fails_cleanly(_train(config, out), "train_state.pt", "step 0")
    assert (out / "model.pt").read_bytes() == before


def test_a_garbage_train_state_is_refused(finished_run):
    config, out = finished_run
    (out / "train_state.pt").write_bytes(b"\x00not a state" * 100)
    _fails_cleanly(_train(config, out), "train_state.pt", "not a training state")


def test_the_same_config_still_resumes(finished_run):
    config, out = finished_run
    result = CliRunner().invoke(app, ["train", str(config), "--out", str(out), "--steps", "3"])
    assert result.exit_code == 0 and "step=3" in result.output, result.output


def test_a_context_longer_than_the_episodes_is_refused(tmp_path, minari_session_root):
    config = _config(tmp_path, **{"context_length = 12": "context_length = 100000"})
    _fails_cleanly(_train(config, tmp_path / "run"), "context_length=100000", "1000 steps")
    assert not (tmp_path / "run").exists()


class _RunsCode:
    """A pickled object whose unpickling would run a command: what a hostile run folder could hold."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def test_a_train_state_that_pickles_code_is_refused_without_running_it(finished_run, tmp_path):
    import torch

    config, out = finished_run
    marker = tmp_path / "code-ran"
    state = torch.load(out / "train_state.pt", weights_only=True)
    state["sampler"] = _RunsCode(marker)
    torch.save(state, out / "train_state.pt")
    _fails_cleanly(_train(config, out), "train_state.pt", "not a training state")
    assert not marker.exists()


def test_a_full_disk_during_train_is_one_line_and_writes_no_checkpoint(tmp_path, minari_session_root, monkeypatch):
    import errno
    import os

    from pomdp_plan_bench import fileio

    def full(path):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(fileio, "_fsync_file", full)
    out = tmp_path / "run"
    result = _train(_config(tmp_path), out)
    text = result.output.strip()  # (after the progress bar, when the failing write is a log line)
    assert result.exit_code == 2 and "Traceback" not in text and len(text.splitlines()) == 1, text
    assert "error:" in text and "No space left on device" in text, text
    written = [p.name for p in out.iterdir()] if out.exists() else []
    assert not [n for n in written if n in ("model.pt", "train_state.pt") or ".tmp" in n], written
