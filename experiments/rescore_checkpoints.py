"""Score every shipped checkpoint's result files again, as they were scored, and say what changed.

A score file pins the sha256 of the checkpoint it scored; a checkpoint re-saved (its stored config
rewritten, its tensors the same) needs its files scored again. Each file is re-run with its own
env id, agent, episodes, seed, label and closed-loop setting, against the shipped checkpoint of
the card it belongs to (``results/NAME-N.json`` and ``results/hidden/NAME-secret-N.json`` belong
to ``NAME.pt``), and replaced only when the run succeeds; the old and new metrics are compared
number for number:

    python experiments/rescore_checkpoints.py --secret-seed-file SECRET [--shard 1/2] [--dry-run]

Two shards (``--shard 1/2`` and ``--shard 2/2``, in two shells) split the files by their recorded
wall time. Hidden files need the secret their rows were scored with; without one they are skipped.
Each card then takes its metrics and first episodes from its public score file again
(``--cards-only`` does only that, e.g. once both shards are done).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHECKPOINTS = ROOT / "baselines" / "checkpoints"
RESULTS = CHECKPOINTS / "results"
NAME = re.compile(r"^(?P<name>.+?)(?:-secret)?-(?P<n>\d+)\.json$")


def checkpoint_of(score_file: Path) -> Path | None:
    """The shipped checkpoint a score file belongs to, by its file name; None for references."""
    m = NAME.match(score_file.name)
    if m is None:
        return None
    path = CHECKPOINTS / f"{m['name']}.pt"
    return path if path.exists() else None


def score_command(score_file: Path, checkpoint: Path, out: Path, secret: Path | None) -> list[str]:
    d = json.loads(score_file.read_text())
    n = d["metrics"][d["primary_metric"]]["n"] + d["failed"]
    cmd = ["pomdp-bench", "score", d["env_id"], "--agent", d["agent"], "--checkpoint", str(checkpoint)]
    cmd += ["--episodes", str(n), "--seed", str(d["seed"]), "--allow-repeat", "--out", str(out)]
    cmd += ["--label", d["label"]]
    if d["replan_every"] is not None:
        cmd += ["--replan-every", str(d["replan_every"])]
    if d["protocol"] != "public-test":
        assert secret is not None
        cmd += ["--secret-seed-file", str(secret)]
    return cmd


def differences(old: dict, new: dict) -> list[str]:
    """Every metric (mean, stderr, n) and per-episode value that is not the same number."""
    diffs = []
    for key, value in old["metrics"].items():
        if new["metrics"].get(key) != value:
            diffs.append(f"{key}: {value} -> {new['metrics'].get(key)}")
    if old.get("episodes") != new.get("episodes"):
        changed = sum(a != b for a, b in zip(old.get("episodes") or [], new.get("episodes") or []))
        diffs.append(f"per-episode records: {changed} of {len(old.get('episodes') or [])} differ")
    return diffs


def refresh_cards() -> int:
    """Each card's metrics, first episodes and hardware from its public score file; the cards changed."""
    changed = 0
    for path in sorted(CHECKPOINTS.glob("*.json")):
        card = json.loads(path.read_text())
        episodes = re.search(r"--episodes (\d+)", card.get("score_command", ""))
        score_file = RESULTS / f"{path.stem}-{episodes[1]}.json" if episodes else None
        if score_file is None or not score_file.exists():
            continue
        score = json.loads(score_file.read_text())
        if score["checkpoint_sha256"] != card["sha256"]:
            print(f"{score_file.name} scored another checkpoint than {path.name}'s; left as it is")
            continue
        kept = len(card["first_episodes"])
        new = {
            **card,
            "metrics": score["metrics"],
            "first_episodes": [{"seed": e["seed"], "metrics": e["metrics"]} for e in score["episodes"][:kept]],
            "hardware": score.get("hardware"),
        }
        if new != card:
            tmp = path.with_suffix(".json.tmp")
            tmp.write_text(json.dumps(new, indent=2) + "\n")
            os.replace(tmp, path)
            changed += 1
    print(f"{changed} cards took their score files' numbers")
    return changed


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--secret-seed-file", type=Path, help="the secret the hidden rows were scored with")
    p.add_argument("--shard", default="1/1", help="K/N: the K-th of N balanced shards")
    p.add_argument("--dry-run", action="store_true", help="print the commands only")
    p.add_argument("--cards-only", action="store_true", help="only refresh the cards from the score files")
    p.add_argument("files", nargs="*", type=Path, help="score files (default: every file with a checkpoint)")
    args = p.parse_args(argv)
    if args.cards_only:
        refresh_cards()
        return 0
    k, n = (int(x) for x in args.shard.split("/"))

    files = [f.resolve() for f in args.files] or sorted(RESULTS.glob("*.json")) + sorted(
        (RESULTS / "hidden").glob("*.json")
    )
    jobs = [(f, c) for f in files if (c := checkpoint_of(f)) is not None]
    if args.secret_seed_file is None:
        jobs = [(f, c) for f, c in jobs if json.loads(f.read_text())["protocol"] == "public-test"]
    # greedy balance on the recorded wall time, longest first
    jobs.sort(key=lambda fc: -(json.loads(fc[0].read_text()).get("wall_time_s") or 0))
    loads = [0.0] * n
    mine = []
    for f, c in jobs:
        shard = loads.index(min(loads))
        loads[shard] += json.loads(f.read_text()).get("wall_time_s") or 0
        if shard == k - 1:
            mine.append((f, c))

    changed = 0
    for f, c in mine:
        old = json.loads(f.read_text())
        with tempfile.TemporaryDirectory(dir=f.parent, prefix=".rescore-") as tmp:
            out = Path(tmp) / f.name
            cmd = score_command(f, c.relative_to(ROOT), out, args.secret_seed_file)
            print(" ".join(cmd[:3]), f.relative_to(ROOT), flush=True)
            if args.dry_run:
                continue
            run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
            if run.returncode != 0 or not out.exists():
                print(f"  FAILED ({run.returncode}): {run.stderr.strip()[-500:]}", flush=True)
                changed += 1
                continue
            new = json.loads(out.read_text())
            diffs = differences(old, new)
            changed += bool(diffs)
            print("  same numbers" if not diffs else "  CHANGED: " + "; ".join(diffs), flush=True)
            os.replace(out, f)  # the old file stays whole until the new one is complete
    print(f"{len(mine)} files, {changed} changed or failed")
    if not args.dry_run:
        refresh_cards()
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
