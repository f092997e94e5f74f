"""`play`, `render` and `probe` turn bad input into one line naming the problem and the fix (exit 2)."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from pomdp_plan_bench.cli import app

CHECKPOINT = "baselines/checkpoints/blindcolormatching-null-x0.pt"


def _fails_cleanly(args: list[str], *words: str) -> str:
    result = CliRunner().invoke(app, args)
    text = result.output.strip()
    assert result.exit_code == 2, text
    assert "Traceback" not in text and len(text.splitlines()) == 1 and text.startswith("error:"), text
    for word in words:
        assert word in text, text
    return text


@pytest.mark.parametrize(
    "args, words",
    [
        (["play", "--seed", "-3", "--keys", "w"], ["seed=-3", ">= 0"]),
        (["play", "Nope-v0", "--keys", "w"], ["Nope-v0", "pomdp-bench list"]),
        (["play", "--keys", "w", "--context-delay", "-1"], ["context_delay", ">= 0"]),
        (["render", "MemoryMaze2D-9x9-v2", "--seed", "-3"], ["seed=-3"]),
        (["render", "MemoryMaze2D-9x9-v2", "--fps", "0"], ["fps=0", "> 0"]),
        (["render", "MemoryMaze2D-9x9-v2", "--max-frames", "0"], ["max_frames=0", "at least 1"]),
        (["render", "Nope-v0"], ["Nope-v0", "pomdp-bench list"]),
    ],
)
def test_play_and_render_reject_bad_arguments(tmp_path, args, words):
    _fails_cleanly([*args, *(["--out", str(tmp_path / "e.gif")] if args[0] == "render" else [])], *words)
    assert not list(tmp_path.iterdir())  # nothing written


def test_render_out_a_folder_fails_before_the_episode(tmp_path):
    _fails_cleanly(["render", "MemoryMaze2D-9x9-v2", "--out", str(tmp_path)], "is a folder", "episode.gif")
    assert not list(tmp_path.iterdir())  # no stray temporary file


@pytest.mark.parametrize("maps", ["0", "1000", "-1"])
def test_probe_test_maps_outside_the_test_split(maps):
    _fails_cleanly(["probe", "--checkpoint", CHECKPOINT, "--test-maps", maps], f"test_maps={maps}", "[1, 100]")


def test_probe_garbage_checkpoint(tmp_path):
    path = tmp_path / "model.pt"
    path.write_bytes(b"\x00garbage" * 300)
    _fails_cleanly(["probe", "--checkpoint", str(path)], str(path), "not a checkpoint", "model.pt")


def test_package_errors_are_mapped_to_one_line_in_one_place():
    import typer
    from typer.testing import CliRunner

    from pomdp_plan_bench.cli import _OneLineErrors
    from pomdp_plan_bench.errors import DatasetCardError

    app = typer.Typer(cls=_OneLineErrors)

    @app.command("boom")
    def boom() -> None:
        raise DatasetCardError("card x.toml is broken; fix it")

    @app.command("other")
    def other() -> None:
        raise ValueError("a bug stays a traceback")

    result = CliRunner().invoke(app, ["boom"])
    assert result.exit_code == 2 and result.output.strip() == "error: card x.toml is broken; fix it"
    result = CliRunner().invoke(app, ["other"])
    assert result.exit_code == 1 and isinstance(result.exception, ValueError)


def _error_classes() -> list[type]:
    from pomdp_plan_bench import errors

    found = [c for c in vars(errors).values() if isinstance(c, type) and issubclass(c, errors.PomdpBenchError)]
    assert {"InvalidEnvArgument", "InvalidDataArgument", "InvalidScoreConfig", "InvalidTrainConfig"} <= {
        c.__name__ for c in found
    }
    return found


@pytest.mark.parametrize("error", _error_classes(), ids=lambda c: c.__name__)
def test_every_domain_error_is_one_line_and_exit_2(error):
    import typer

    from pomdp_plan_bench.cli import _OneLineErrors

    app = typer.Typer(cls=_OneLineErrors)

    @app.command("boom")
    def boom() -> None:
        raise error(f"{error.__name__}: x=3 is bad;\n  use x=4")

    @app.command("other")
    def other() -> None:
        pass

    result = CliRunner().invoke(app, ["boom"])
    assert result.exit_code == 2, result.output
    assert result.output.strip() == f"error: {error.__name__}: x=3 is bad; use x=4"


def test_a_closed_pipe_ends_the_command_quietly():
    """`pomdp-bench list | head -1`: the reader leaving is not an error (no 'disk full' line, no traceback)."""
    import os
    import subprocess
    import sys

    read, write = os.pipe()
    os.close(read)  # the reader is gone before the command writes a byte
    cli = [sys.executable, "-c", "from pomdp_plan_bench.cli import main; main()", "list"]
    try:
        done = subprocess.run(cli, stdout=write, stderr=subprocess.PIPE, text=True, check=False)
    finally:
        os.close(write)
    assert done.returncode == 1 and done.stderr == "", done.stderr
