"""The `pomdp-bench` command line. Each command parses, calls one library function and prints."""

from __future__ import annotations

from typing import Annotated, Any

import typer
from typer.core import TyperGroup


class _OneLineErrors(TyperGroup):
    """Every command's package errors, in one place: one clear line on stderr (no traceback), exit 2."""

    def invoke(self, ctx: Any) -> Any:  # a click Context: click's own, or the copy newer typers vendor
        from pomdp_plan_bench.errors import PomdpBenchError

        try:
            return super().invoke(ctx)
        except PomdpBenchError as error:
            line = " ".join(str(error).split()) or type(error).__name__  # a message written over lines stays one
            typer.echo(f"error: {line}", err=True)
            raise typer.Exit(2) from None
        except BrokenPipeError:  # the reader went away (`pomdp-bench ... | head`): nothing to report to it
            import os
            import sys

            # point stdout at /dev/null so that the interpreter's flush at exit does not fail again
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            raise typer.Exit(1) from None
        except OSError as error:  # disk full, no permission, a read-only folder: nothing was published
            where = f" ({error.filename})" if error.filename else ""
            typer.echo(
                f"error: {error.strerror or error}{where}; no file was left half-written. Free space or choose a writable "
                f"folder, then run the command again.",
                err=True,
            )
            raise typer.Exit(2) from None


app = typer.Typer(
    cls=_OneLineErrors,
    help="pomdp-plan-bench: envs, datasets, scoring and baselines for long-memory planning in POMDPs.",
    no_args_is_help=True,
    add_completion=False,
)


@app.callback()
def _root() -> None:
    """pomdp-plan-bench: envs, datasets, scoring and baselines for long-memory planning in POMDPs."""


@app.command("list")
def list_envs() -> None:
    """Print every registered env id with its entry point and kwargs."""
    from pomdp_plan_bench.registration import ENTRIES

    width = max(len(e.id) for e in ENTRIES)
    for entry in ENTRIES:
        vector = " (native vector)" if entry.vector_entry_point else ""
        typer.echo(f"{entry.id:<{width}}  {entry.summary}{vector}")
        typer.echo(f"{'':<{width}}  entry_point={entry.entry_point} kwargs={entry.kwargs}")


@app.command("collect")
def collect_cmd(
    dataset: str = typer.Argument(..., help="card name (datasets/NAME.toml) or dataset id"),
    workers: int = typer.Option(1, "--workers", "-w", help="parallel shard builders (the bytes do not depend on it)"),
    overwrite: bool = typer.Option(False, "--overwrite", help="replace an existing dataset of this id"),
    executor: str = typer.Option("process", "--executor", help="process | ray"),
    address: str = typer.Option(None, "--address", help="Ray cluster address (with --executor ray)"),
    update_card: bool = typer.Option(False, "--update-card", help="write this build's checksum and size into the card"),
) -> None:
    """Build a Minari dataset from its card; resumes an interrupted build."""
    from pomdp_plan_bench.data import collect, find_card

    r = collect(
        find_card(dataset),
        workers=workers,
        overwrite=overwrite,
        executor=executor,
        address=address,
        update_card=update_card,
    )
    match = {None: "no-canonical-checksum", True: "matches-card", False: "DIFFERS-FROM-CARD"}[r.matches_card]
    typer.echo(
        f"dataset_id={r.dataset_id} path={r.path} episodes={r.num_episodes} steps={r.num_steps} "
        f"sha256={r.sha256} size_bytes={r.size_bytes} seconds={r.seconds:.1f} steps_per_s={r.steps_per_second:.0f} "
        f"shards_built={r.shards_built} shards_reused={r.shards_reused} card={match}{' card-updated' if r.card_updated else ''}"
    )
    if r.matches_card is False and not r.card_updated:
        # collect() publishes only a build whose merged file holds the card's episodes, so this one finished cleanly.
        typer.echo(
            "error: this build finished cleanly but differs from the card's canonical checksum; the env or the "
            "writer changed. Bump the env's version, or refresh the card with --update-card.",
            err=True,
        )
        raise typer.Exit(1)


datasets_app = typer.Typer(help="Dataset cards and built datasets: list | show ID | verify ID.", no_args_is_help=True)
app.add_typer(datasets_app, name="datasets")


@datasets_app.command("list")
def datasets_list() -> None:
    """Print every dataset card, and whether its dataset is built here ("-", building, broken (why), built)."""
    from pomdp_plan_bench.data import list_cards
    from pomdp_plan_bench.data.checks import dataset_status

    rows = [(c, dataset_status(c)) for c in list_cards()]
    table = [("card", "dataset id", "split", "episodes x steps", "canonical", "built here")] + [
        (
            c.name,
            c.dataset_id,
            c.split,
            f"{c.num_episodes}x{c.episode_length}",
            "checksum" if c.sha256 else "no-checksum",
            built,
        )
        for c, built in rows
    ]
    widths = [max(len(row[i]) for row in table) for i in range(5)]
    for row in table:
        typer.echo(" ".join(f"{cell:<{w}}" for cell, w in zip(row[:5], widths)) + f" {row[5]}")


@datasets_app.command("show")
def datasets_show(dataset: str = typer.Argument(..., help="card name or dataset id")) -> None:
    """Print a card's fields (and its build's metadata if built)."""
    from dataclasses import asdict

    from pomdp_plan_bench.data import dataset_dir, find_card
    from pomdp_plan_bench.data.checks import dataset_status
    from pomdp_plan_bench.data.storage import read_metadata

    card = find_card(dataset)
    status = dataset_status(card)
    data = dataset_dir(card.dataset_id) / "data"
    meta = read_metadata(data) if status == "built" else {}
    for key, value in asdict(card).items():
        typer.echo(f"{key} = {value}")
    if status == "built":
        typer.echo(
            f"built = {data.parent}  total_episodes={meta['total_episodes']} total_steps={meta['total_steps']} "
            f"sha256={meta['pomdp_plan_bench']['checksum']['sha256']}"
        )
    else:
        typer.echo(f"built = {'no' if status == '-' else status}")


@datasets_app.command("verify")
def datasets_verify(dataset: str = typer.Argument(..., help="card name or dataset id")) -> None:
    """Recompute checksums and check spaces, episode boundaries and split overlap; exit 1 on failure."""
    from pomdp_plan_bench.data import find_card, verify

    report = verify(find_card(dataset))
    for c in report.checks:
        typer.echo(f"{'ok  ' if c.ok else 'FAIL'} {c.name}: {c.detail}")
    if not report.ok:
        raise typer.Exit(1)


@app.command("score")
def score_cmd(
    env_id: str = typer.Argument(..., help="registered env id, e.g. MemoryMaze2D-9x9-v2 (a plug-in's: module:EnvId)"),
    agent: str = typer.Option(
        ...,
        help="random | oracle | context-oracle | memoryless | walker; another library's saved policy with "
        "--checkpoint: sb3:ALGO (e.g. sb3:PPO), torchscript[:flat], d3rlpy[:flat]; or module:factory",
    ),
    checkpoint: str = typer.Option(None, help="checkpoint path handed to the agent factory"),
    episodes: int = typer.Option(100, help="test episodes; episode i is reset(seed=i)"),
    seed: int = typer.Option(0, help="run seed (the agent's per-episode seeds derive from it)"),
    workers: int = typer.Option(
        1, help="parallel worker processes, or Ray tasks with --executor ray (same numbers as 1)"
    ),
    executor: str = typer.Option(
        "process", "--executor", help="process (local workers) | ray (one Ray task per worker)"
    ),
    address: str = typer.Option(
        None,
        "--address",
        help="Ray cluster address, e.g. auto or HOST:6379 (with --executor ray; default: start a local Ray)",
    ),
    replan_every: int = typer.Option(
        None, help="closed loop: re-plan every k steps (default: the agent's declared replan_every, else open loop)"
    ),
    dataset_id: str = typer.Option(
        None, help="training dataset id, checked with the checkpoint's own against the test split"
    ),
    out: str = typer.Option(None, help="write the JSON result here (atomically)"),
    label: str = typer.Option(None, help="the method's name on the leaderboard (default: the agent string)"),
    secret_seed_file: str = typer.Option(
        None,
        help="hidden test episodes from the secret in this file ('-': stdin; default: $POMDP_BENCH_SECRET_SEED; "
        "unset: the public test seeds)",
        show_default=False,
    ),
    secret_seed: str = typer.Option(
        None, hidden=True, help="refused: a command line is public; see --secret-seed-file"
    ),
    agent_env: Annotated[
        list[str] | None,
        typer.Option(help="an environment variable the agent gets, by name (repeat it; never the secret or the key)"),
    ] = None,
    agent_user: str = typer.Option(
        None,
        help="when score runs as root: the unprivileged user the agent runs as (default: $POMDP_BENCH_AGENT_USER, "
        "else nobody; root: keep root, recorded as the weakest isolation)",
    ),
    plan_timeout: float = typer.Option(60.0, help="seconds one plan() may take"),
    episode_timeout: float = typer.Option(600.0, help="seconds all of an episode's agent calls may take"),
    startup_timeout: float = typer.Option(300.0, help="seconds to start the agent process and build the agent"),
    agent_memory_mb: int = typer.Option(None, help="address-space limit of the agent process in MB (default: none)"),
    allow_repeat: bool = typer.Option(
        False, "--allow-repeat", help="score more episodes than the public test split has"
    ),
    allow_other_env: bool = typer.Option(
        False, "--allow-other-env", help="score a checkpoint trained on another env id"
    ),
    agent_command: str = typer.Option(
        None,
        help="run this command as the agent process (it speaks the protocol of "
        "docs/agent_protocol.md; any language); --agent then only names it",
    ),
) -> None:
    """Score an agent on the test episodes of ENV_ID; print a table, optionally write JSON. Exits 1 if any
    episode failed (the agent raised, hung, died or planned badly)."""
    import shlex

    from pomdp_plan_bench.errors import InvalidScoreConfig
    from pomdp_plan_bench.scoring.harness import (
        ScoreConfig,
        failure_summary,
        format_table,
        score_to_file,
    )

    if secret_seed is not None:
        raise InvalidScoreConfig(
            "--secret-seed puts the secret on the command line, which every process of this machine (the agent's "
            "included) can read in /proc; write it to a file and pass --secret-seed-file FILE (or '-' for stdin), "
            "or set $POMDP_BENCH_SECRET_SEED."
        )
    config = ScoreConfig(
        env_id=env_id,
        agent=agent,
        checkpoint=checkpoint,
        episodes=episodes,
        seed=seed,
        workers=workers,
        executor=executor,
        address=address,
        replan_every=replan_every,
        dataset_id=dataset_id,
        label=label,
        secret_seed_file=secret_seed_file,
        agent_user=agent_user,
        agent_env=tuple(agent_env or ()),
        plan_timeout_s=plan_timeout,
        episode_timeout_s=episode_timeout,
        startup_timeout_s=startup_timeout,
        agent_memory_mb=agent_memory_mb,
        allow_repeat=allow_repeat,
        allow_other_env=allow_other_env,
        agent_command=tuple(shlex.split(agent_command)) if agent_command else None,
    )
    result = score_to_file(config, out)
    typer.echo(format_table(result))
    if result.limits.get("isolation") == "root":
        typer.echo(
            f"warning: the agent ran as root, so nothing of this process was hidden from it "
            f"({result.limits.get('isolation_note', '')}); the result records isolation 'root'.",
            err=True,
        )
    if out:
        typer.echo(f"wrote {out}")
    if result.failed:
        typer.echo(f"error: {failure_summary(result)}", err=True)
        raise typer.Exit(1)


@app.command("leaderboard")
def leaderboard_cmd(
    results: Annotated[
        list[str] | None,
        typer.Argument(help="result JSON files written by `pomdp-bench score --out` (none: the shipped board)"),
    ] = None,
    format: str = typer.Option(
        None, "--format", help="text | md | csv | json (default: text for the shipped board, md for files)"
    ),
    markdown: str = typer.Option(None, help="write the Markdown leaderboard here"),
    csv: str = typer.Option(None, help="write the CSV (long format) here"),
    figure: str = typer.Option(None, help="write the PNG figure here"),
    keep: Annotated[
        list[str] | None, typer.Option(help="of two results for one method and env, show this file")
    ] = None,
) -> None:
    """Aggregate score results into a Markdown table (Table 1 layout), a CSV and a figure; edited or
    inconsistent result files are refused. With no files, print the shipped board: the trained
    baselines first, the reference agents after."""
    from pomdp_plan_bench.scoring.board import BoardSection, render_sections, shipped_board
    from pomdp_plan_bench.scoring.leaderboard import load_entries, write_leaderboard

    if not results:
        typer.echo(render_sections(shipped_board(), format or "text"), nl=False)
        return
    md = write_leaderboard(results, markdown=markdown, csv_path=csv, figure=figure, keep=keep or [])
    if format in (None, "md"):
        typer.echo(md)
    else:
        section = BoardSection("results", "Leaderboard", load_entries(results, keep or []))
        typer.echo(render_sections([section], format), nl=False)


@app.command("play")
def play_cmd(
    env_id: str = typer.Argument("MemoryMaze2D-9x9-v2", help="a MemoryMaze2D id"),
    seed: int = typer.Option(0, help="episode seed (with the test split: test map SEED, as `score` plays it)"),
    show_map: bool = typer.Option(False, "--show-map", help="also draw the whole map (the agent never sees it)"),
    mode: str = typer.Option("plan", help="plan (the scored task, after the burn-in) | explore"),
    split: str = typer.Option("test", help="train | validation | test"),
    keys: str = typer.Option(None, help="scripted keys instead of the terminal, e.g. wwdds (w/a/s/d, q quits)"),
    context_delay: float = typer.Option(None, help="seconds per replayed burn-in step (0 skips the replay)"),
) -> None:
    """Play a maze yourself: arrow keys or WASD move, q quits; prints the return at the end."""
    from pomdp_plan_bench.play import play, tokenize

    play(
        env_id,
        seed=seed,
        keys=None if keys is None else tokenize(keys),
        show_map=show_map,
        mode=mode,
        split=split,
        context_delay=context_delay,
    )


@app.command("render")
def render_cmd(
    env_id: str = typer.Argument(..., help="registered env id, e.g. MemoryMaze2D-9x9-v2"),
    seed: int = typer.Option(0, help="episode seed (episode SEED of `pomdp-bench score`)"),
    agent: str = typer.Option(
        "oracle", help="random | oracle | context-oracle | memoryless | walker, or module:factory"
    ),
    checkpoint: str = typer.Option(None, help="checkpoint path handed to the agent factory"),
    out: str = typer.Option("episode.gif", help="the GIF to write"),
    every: int = typer.Option(1, help="keep a frame every k steps"),
    fps: float = typer.Option(8.0, help="GIF frames per second"),
    max_frames: int = typer.Option(300, help="at most this many frames"),
) -> None:
    """Write a GIF of AGENT's episode on ENV_ID, with the plan it imagined beside what happened."""
    from pomdp_plan_bench.render_episode import render_episode

    rec = render_episode(
        env_id, out, seed=seed, agent=agent, checkpoint=checkpoint, every=every, fps=fps, max_frames=max_frames
    )
    typer.echo(
        f"wrote {out}: {len(rec.frames)} frames, {rec.steps} steps, return {rec.total_return:.3f}, "
        f"plan length {rec.plan_length}"
    )


@app.command("train")
def train_cmd(
    config: str = typer.Argument(..., help="experiment config, e.g. baselines/configs/memorymaze2d-9x9-ssm-cpu.toml"),
    out: str = typer.Option(
        None, help="output folder (default: [run] out_dir, else runs/NAME); resumes if it holds a run"
    ),
    steps: int = typer.Option(None, help="override [train] steps"),
    minutes: float = typer.Option(None, help="override [run] max_minutes (stop and checkpoint after this budget)"),
    device: str = typer.Option(None, help="override [run] device (auto | cpu | cuda)"),
    seed: int = typer.Option(None, help="override [train] seed (a training seed; use a fresh --out per seed)"),
    nproc: int = typer.Option(1, help="data-parallel ranks on this machine (torchrun; one per GPU, gloo on CPU)"),
    precision: str = typer.Option(None, help="override [run] precision (auto | fp32 | bf16)"),
    compile: bool = typer.Option(None, "--compile/--no-compile", help="override [run] compile (torch.compile)"),
    dataset: str = typer.Option(
        None, help="override [data] dataset: a card name or dataset id, e.g. memorymaze2d-9x9-mini"
    ),
    sets: list[str] = typer.Option(
        None,
        "--set",
        help="override any config key, TABLE.KEY=VALUE with a TOML value (repeatable), e.g. --set train.batch_size=2",
    ),
) -> None:
    """Train a baseline from a TOML config; writes model.pt, train_state.pt and log.csv."""

    from pomdiffuser.train import configured
    from pomdiffuser.train import overrides as train_overrides
    from pomdiffuser.training import read_config, train

    sets = sets or []
    read = read_config(config, sets)
    cfg = read.experiment
    overrides = train_overrides(out, steps, minutes, device, seed, precision=precision, compile=compile)
    if nproc != 1:  # the same training, one torchrun rank per process; rank 0 prints the summary
        from pomdiffuser.training.distributed import launch, rank_options

        launch(config, nproc, rank_options(overrides, sets) + (["--dataset", dataset] if dataset else []))
        return
    run = configured(read, overrides, dataset)
    result = train(run.experiment, run.run)
    typer.echo(
        f"trained {cfg.name}: step={result.step} loss={result.loss:.4f} seconds={result.seconds:.0f} "
        f"checkpoint={result.checkpoint}{' (stopped early; run again to resume)' if result.stopped_early else ''}"
    )


@app.command("quickstart")
def quickstart_cmd(
    out: str = typer.Option("runs/quickstart", help="output folder"),
    minutes: float = typer.Option(10.0, help="training budget in minutes"),
    steps: int = typer.Option(None, help="training steps (default: the embedded config's)"),
    episodes: int = typer.Option(100, help="test episodes to score each agent on"),
    tiny: bool = typer.Option(False, "--tiny", help="a seconds-long smoke run (tiny model, few steps and episodes)"),
) -> None:
    """Build the mini maze dataset, train SSM-POMDiffuser on CPU, score it against the references."""

    from pomdiffuser.quickstart import quickstart

    result = quickstart(out=out, minutes=minutes, steps=steps, episodes=episodes, tiny=tiny)
    typer.echo(result.leaderboard)
    typer.echo(f"figure: {result.figure}\ncheckpoint: {result.checkpoint}")


@app.command("probe")
def probe_cmd(
    checkpoint: str = typer.Option(..., help="a model.pt written by `pomdp-bench train` (maze data)"),
    steps: int = typer.Option(2000, help="probe decoder training steps"),
    train_windows: int = typer.Option(4096, help="(belief, layout) pairs from the training dataset"),
    test_maps: int = typer.Option(100, help="test-split maps to evaluate on"),
    seed: int = typer.Option(0, help="seed of the probe (windows, decoder init)"),
    decoder: str = typer.Option("transformer", help="probe decoder: transformer (the paper's) or mlp"),
    out: str = typer.Option(None, help="write the JSON result here"),
) -> None:
    """Belief probing (paper 5.6 / appendix C): decode the maze layout from the frozen memory."""

    from pomdiffuser.probing import probe

    result = probe(
        checkpoint, steps=steps, train_windows=train_windows, test_maps=test_maps, seed=seed, decoder=decoder, out=out
    )
    typer.echo(result.summary())


def main() -> None:
    app()


if __name__ == "__main__":
    main()
