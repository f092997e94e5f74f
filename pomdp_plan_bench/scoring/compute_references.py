"""Recompute the reference scores: ``python -m pomdp_plan_bench.scoring.compute_references
[--results-dir DIR] [--workers N] [IDS...]`` prints ``REFERENCE_SCORES`` for references.py and, with
--results-dir, keeps each run's result JSON (the input of docs/leaderboard.md)."""

from __future__ import annotations

import sys

from pomdp_plan_bench.scoring.references import compute_reference_scores


def main(argv: list[str]) -> None:
    """Recompute the table for IDS (default: every registered id) and print it as Python."""
    import argparse

    from pomdp_plan_bench.registration import ENTRIES

    parser = argparse.ArgumentParser(prog="python -m pomdp_plan_bench.scoring.compute_references")
    parser.add_argument("ids", nargs="*")
    parser.add_argument("--results-dir", default=None)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    table = {}
    for env_id in args.ids or [e.id for e in ENTRIES]:
        try:
            table[env_id] = compute_reference_scores(env_id, workers=args.workers, results_dir=args.results_dir)
        except Exception as e:  # noqa: BLE001 (an env that does not work yet: say so, keep going)
            print(f"{env_id}: not computed ({type(e).__name__}: {e})", file=sys.stderr)
    print("REFERENCE_SCORES: dict[str, dict[str, dict[str, float]]] = {")
    for env_id, agents in table.items():
        print(f"    {env_id!r}: {{")
        for agent, metrics in agents.items():
            print(f"        {agent!r}: {{{', '.join(f'{k!r}: {v!r}' for k, v in metrics.items())}}},")
        print("    },")
    print("}")


if __name__ == "__main__":
    main(sys.argv[1:])
