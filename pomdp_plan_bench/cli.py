"""The `pomdp-bench` command line. Each command parses, calls one library function and prints."""
from __future__ import annotations

import typer

app = typer.Typer(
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


def main() -> None:
    app()


if __name__ == "__main__":
    main()
