"""Ship a trained run as a small checkpoint with its card: baselines/checkpoints/NAME.pt and NAME.json.

    python experiments/ship_checkpoint.py runs/ssm-x0-6k --score ssm-x0-6k-500.json --name memorymaze2d-9x9-ssm-x0 \
        --command "pomdp-bench train baselines/configs/memorymaze2d-9x9-ssm-cpu.toml --steps 6000 --out runs/ssm-x0-6k"

The checkpoint is the run's model.pt (the EMA weights the agent plays, with the model and
experiment configs, the dataset id and the observation layout). The card records what a user needs
to reproduce the row: the training command, config, dataset, steps, training minutes, the commit,
the scoring command and its metrics with standard errors, and the first episodes' per-episode
metrics, which `tests/baselines/test_shipped_checkpoints.py` re-scores and compares exactly.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import subprocess
from pathlib import Path

import torch

from pomdp_plan_bench.fileio import file_sha256

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "baselines" / "checkpoints"
CHECKED_EPISODES = 5  # the first episodes the test re-scores


def git_commit() -> str:
    return subprocess.run(
        ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.strip()


def train_minutes(run: Path) -> float | None:
    log = run / "log.csv"
    if not log.exists():
        return None
    seconds = [float(r["seconds"]) for r in csv.DictReader(open(log, newline=""))]
    # a resumed run restarts its clock: add up the segments (each ends where the clock falls back)
    total = sum(a for a, b in zip(seconds, seconds[1:]) if b < a) + (seconds[-1] if seconds else 0.0)
    return round(total / 60, 1) if seconds else None


def score_command(score: dict, name: str) -> str:
    """The `pomdp-bench score` command that reproduces the score file of the shipped checkpoint."""
    import gymnasium

    import pomdp_plan_bench  # noqa: F401 (registers the ids)
    from pomdp_plan_bench.scoring.tasks import task_for

    episodes = len(score["episodes"])
    public = task_for(score["env_id"]).public_test_episodes(gymnasium.spec(score["env_id"]).kwargs)
    flags = f" --replan-every {score['replan_every']}" if score.get("replan_every") else ""
    if public is not None and episodes > public:  # each test map or configuration more than once
        flags += " --allow-repeat"
    return (
        f"pomdp-bench score {score['env_id']} --agent pomdiffuser.agent:load "
        f"--checkpoint baselines/checkpoints/{name}.pt --episodes {episodes} --seed {score['seed']}{flags}"
    )


def card(run: Path, score: dict, name: str, command: str, note: str, commit: str, checked: int) -> dict:
    blob = torch.load(run / "model.pt", map_location="cpu", weights_only=True)
    return {
        "name": name,
        "checkpoint": f"baselines/checkpoints/{name}.pt",
        "sha256": file_sha256(run / "model.pt"),
        "env_id": score["env_id"],
        "dataset_id": blob["dataset_id"],
        "model_class": blob["class"],
        "steps": int(blob["step"]),
        "train_minutes": train_minutes(run),
        "train_command": command,
        "experiment": blob["experiment"],
        "commit": commit,
        "score_command": score_command(score, name),
        "metrics": score["metrics"],
        "seed": score["seed"],
        "replan_every": score.get("replan_every"),
        "first_episodes": [{"seed": e["seed"], "metrics": e["metrics"]} for e in score["episodes"][:checked]],
        "hardware": score.get("hardware"),
        "note": note,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="the run's out dir (holds model.pt and log.csv)")
    ap.add_argument("--score", type=Path, required=True, help="the score JSON of run/model.pt")
    ap.add_argument("--name", required=True)
    ap.add_argument("--command", required=True, help="the exact training command")
    ap.add_argument("--note", default="")
    ap.add_argument(
        "--checked-episodes",
        type=int,
        default=CHECKED_EPISODES,
        help=f"how many first episodes the card keeps for the replay test (default {CHECKED_EPISODES}; "
        "BlindColorMatching: 2, at seconds an episode)",
    )
    ap.add_argument("--commit", help="the commit whose code trained the run (default: HEAD)")
    ap.add_argument(
        "--train-minutes",
        type=float,
        help="the training minutes, where the run has no log.csv (a copy of a shipped run's weights with other [plan])",
    )
    args = ap.parse_args()
    score = json.loads(args.score.read_text())
    if score.get("checkpoint_sha256") != file_sha256(args.run / "model.pt"):
        raise SystemExit(f"{args.score} scored another checkpoint than {args.run / 'model.pt'} (sha256 differs).")
    OUT.mkdir(parents=True, exist_ok=True)
    info = card(args.run, score, args.name, args.command, args.note, args.commit or git_commit(), args.checked_episodes)
    if args.train_minutes is not None:
        info["train_minutes"] = args.train_minutes
    shutil.copyfile(args.run / "model.pt", OUT / f"{args.name}.pt")
    (OUT / f"{args.name}.json").write_text(json.dumps(info, indent=2) + "\n")
    print(f"wrote {OUT / args.name}.pt ({(OUT / f'{args.name}.pt').stat().st_size / 1e6:.2f} MB) and its card")


if __name__ == "__main__":
    main()
