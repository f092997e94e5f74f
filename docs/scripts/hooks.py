"""MkDocs hooks: fill the generated tables of the docs at build time, from the code and the cards.

A page asks for a table with an HTML comment on a line of its own (invisible on GitHub):

    <!-- generated: dataset-cards -->              every datasets/*.toml card
    <!-- generated: env-ids PREFIX -->             the registered ids starting with PREFIX
    <!-- generated: reference-scores PREFIX -->    REFERENCE_SCORES of those ids (or a note that none are stored)
    <!-- generated: agents -->                     the reference agents
    <!-- generated: baseline-configs -->           every baselines/configs/*.toml

so the docs cannot disagree with registration.py, references.py or the cards.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
MARKER = re.compile(r"^<!-- generated: ([a-z-]+)(?: (\S+))? -->$", re.MULTILINE)


def _table(header: list[str], rows: list[list[Any]]) -> str:
    def cell(v: Any) -> str:
        return str(v).replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def dataset_cards_table(cards_dir: Path = ROOT / "datasets") -> str:
    """One row per card file: id, env (and the env version it was built with), split, size, checksum."""
    rows = []
    for path in sorted(Path(cards_dir).glob("*.toml")):
        card = tomllib.loads(path.read_text())
        canonical = card.get("canonical", {})
        sha = canonical.get("sha256", "")
        size = canonical.get("size_bytes", 0)
        rows.append(
            [
                f"`{path.stem}`",
                f"`{card['dataset_id']}`",
                f"`{card['env_id']}` (v{card['env_version']})",
                card["split"],
                f"{card['num_episodes']:,} x {card['episode_length']:,}",
                f"{card['num_episodes'] * card['episode_length']:,}",
                f"`{sha[:12]}`, {size / 2**20:.1f} MiB" if sha else "not built canonically yet",
            ]
        )
    if not rows:
        return "*No dataset cards in `datasets/` yet.*\n"
    return _table(
        ["card", "dataset id", "env (version)", "split", "episodes x steps", "steps", "canonical build"], rows
    )


def env_ids_table(prefix: str = "") -> str:
    """The registered ids starting with `prefix`: id, version, kwargs, summary."""
    import gymnasium

    from pomdp_plan_bench.registration import ENTRIES

    rows = []
    for e in ENTRIES:
        if e.id.startswith(prefix):
            kwargs = ", ".join(f"{k}={v!r}" for k, v in e.kwargs.items()) or "-"
            rows.append([f"`{e.id}`", f"v{gymnasium.spec(e.id).version}", f"`{kwargs}`", e.summary])
    return _table(["id", "version", "kwargs", "summary"], rows)


def reference_scores_table(prefix: str = "") -> str:
    """Stored reference scores (random = 0, oracle = 100) of the ids starting with `prefix`, one row per agent."""
    from pomdp_plan_bench.registration import ENTRIES
    from pomdp_plan_bench.scoring import references
    from pomdp_plan_bench.scoring.tasks import task_for

    ids = [e.id for e in ENTRIES if e.id.startswith(prefix)]
    how = (
        f"means over the first test episodes (the episodes column), run seed {references.REFERENCE_PROTOCOL['seed']}, "
        f"open loop; recompute with `python -m pomdp_plan_bench.scoring.compute_references`"
    )
    stored = [i for i in ids if references.REFERENCE_SCORES.get(i)]
    if not stored:
        return f"*No reference scores are stored for these ids yet* ({how}).\n"
    metrics = task_for(stored[0]).metrics  # one family per page: the same metrics for every id
    rows = []
    for env_id in stored:
        episodes = getattr(references, "reference_episodes", lambda _: references.REFERENCE_PROTOCOL["episodes"])(
            env_id
        )
        for agent, values in references.REFERENCE_SCORES[env_id].items():
            cells = [f"{values[m.name]:.4g}" if m.name in values else "-" for m in metrics]
            rows.append([f"`{env_id}`", agent, episodes, *cells])
    header = ["id", "agent", "episodes"] + [
        f"{m.label} ({'higher' if m.higher_is_better else 'lower'} is better)" for m in metrics
    ]
    return _table(header, rows) + f"\n({how}.)\n"


def agents_table() -> str:
    """The built-in reference agents."""
    from pomdp_plan_bench.agents import REFERENCE_AGENTS

    rows = [
        [
            f"`{a.name}`",
            f"`{a.factory}`" if a.factory else "named by each family's task spec",
            "yes" if a.privileged else "no",
            a.summary,
        ]
        for a in REFERENCE_AGENTS.values()
    ]
    return _table(["--agent", "factory", "privileged", "what it does"], rows)


def baseline_configs_table(configs_dir: Path = ROOT / "baselines" / "configs") -> str:
    """One row per baselines/configs/*.toml: the model, its data, its budget and the commands that reproduce it."""
    rows = []
    for path in sorted(Path(configs_dir).glob("*.toml")):
        cfg = tomllib.loads(path.read_text())
        model, data, train, run = (cfg.get(t, {}) for t in ("model", "data", "train", "run"))
        parts = [model.get("kind", "?")] + [f"{k} {model[k]}" for k in ("memory", "planner") if k in model]
        card_path = ROOT / "datasets" / f"{data.get('dataset', '')}.toml"
        env_id = tomllib.loads(card_path.read_text())["env_id"] if card_path.is_file() else "?"
        name = cfg.get("name", path.stem)
        rel = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
        commands = (
            f"`pomdp-bench train {rel}`, then `pomdp-bench score {env_id} --agent pomdiffuser.agent:load "
            f"--checkpoint runs/{name}/model.pt --dataset-id {data.get('dataset', '?')}`"
        )
        budget = f"{train.get('steps', '?'):,} steps" + (
            f", <= {run['max_minutes']} min" if "max_minutes" in run else ""
        )
        episodes = f" (first {data['episodes']:,} episodes)" if "episodes" in data else ""
        rows.append([f"`{name}`", ", ".join(parts), f"`{data.get('dataset', '?')}`{episodes}", budget, commands])
    if not rows:
        return "*No baseline configs in `baselines/configs/` yet.*\n"
    return _table(["config", "model", "training data", "budget", "reproduce"], rows)


GENERATORS = {
    "baseline-configs": lambda arg: baseline_configs_table(),
    "dataset-cards": lambda arg: dataset_cards_table(),
    "env-ids": lambda arg: env_ids_table(arg or ""),
    "reference-scores": lambda arg: reference_scores_table(arg or ""),
    "agents": lambda arg: agents_table(),
}


def expand(markdown: str) -> str:
    """`markdown` with every generated-table marker replaced by its table."""

    def replace(match: re.Match) -> str:
        name, arg = match.group(1), match.group(2)
        if name not in GENERATORS:
            raise ValueError(f"docs: unknown generated table {name!r}; known: {', '.join(GENERATORS)}")
        return GENERATORS[name](arg)

    return MARKER.sub(replace, markdown)


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """MkDocs hook: expand the markers of every page."""
    return expand(markdown)
