"""Recompute the reference scores: ``python -m pomdp_plan_bench.scoring.compute_references
[--results-dir DIR] [--workers N] [IDS...]`` prints ``REFERENCE_SCORES`` for references.py and, with
--results-dir, keeps each run's result JSON (the input of docs/leaderboard.md)."""

from __future__ import annotations

import sys
from pathlib import Path

from pomdp_plan_bench.errors import AgentError
from pomdp_plan_bench.scoring.harness import ScoreConfig, score
from pomdp_plan_bench.scoring.references import REFERENCE_AGENT_NAMES, REFERENCE_PROTOCOL, reference_episodes


def compute_reference_scores(
    env_id: str,
    episodes: int | None = None,
    workers: int = 1,
    agents: tuple[str, ...] = REFERENCE_AGENT_NAMES,
    results_dir: str | Path | None = None,
) -> dict[str, dict[str, float]]:
    """Score each reference agent on `env_id` under the reference protocol; agent -> metric -> mean.

    An agent with no planner for the env (it raises AgentError) is left out.
    With `results_dir`, each run's JSON is written there as ``{env_id}__{agent}.json``.
    """
    n = reference_episodes(env_id) if episodes is None else episodes
    out: dict[str, dict[str, float]] = {}
    for agent in agents:
        try:
            result = score(
                ScoreConfig(env_id=env_id, agent=agent, episodes=n, seed=REFERENCE_PROTOCOL["seed"], workers=workers)
            )
        except AgentError as e:
            print(f"{env_id}: {agent} skipped ({e})", file=sys.stderr)
            continue
        if results_dir is not None:
            result.write(Path(results_dir) / f"{result.env_id}__{agent}.json")
        out[agent] = {name: s.mean for name, s in result.metrics.items()}
    return out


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
