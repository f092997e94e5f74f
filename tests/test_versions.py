"""Versioning: the registered ids match the history table of docs/versions.md, and old ids raise.

Gymnasium's rule: a change that can change results bumps the id's version, and the bump replaces
the old registration, so `gymnasium.make(old id)` raises DeprecatedEnv naming the new id. One
version of each name is registered.
"""

from __future__ import annotations

import inspect
import re
import tomllib
from collections import defaultdict
from pathlib import Path

import gymnasium
import pytest

import pomdp_plan_bench  # noqa: F401
from pomdp_plan_bench.registration import ENTRIES

ROOT = Path(__file__).resolve().parents[1]
VERSIONS_MD = ROOT / "docs" / "versions.md"
ID_RE = re.compile(r"^(?P<name>.+)-v(?P<version>\d+)$")


def parse_history(text: str) -> list[dict[str, str]]:
    """The rows of the markdown table whose header starts with `| id | version |`."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if re.match(r"^\|\s*id\s*\|\s*version\s*\|", line))
    header = [c.strip() for c in lines[start].strip().strip("|").split("|")]
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        rows.append(dict(zip(header, cells)))
    return rows


@pytest.fixture(scope="module")
def history() -> list[dict[str, str]]:
    rows = parse_history(VERSIONS_MD.read_text())
    assert rows, "docs/versions.md has no history rows"
    for row in rows:
        row["id"] = row["id"].strip("`")
        match = ID_RE.match(row["id"])
        assert match, f"docs/versions.md: {row['id']!r} is not NAME-vN"
        assert int(row["version"]) == int(match["version"]), f"{row['id']}: version column {row['version']}"
        assert re.fullmatch(r"\d{4}-\d{2}-\d{2}", row["date"]), f"{row['id']}: date {row['date']!r} is not YYYY-MM-DD"
        assert row["what changed"], f"{row['id']}: say what changed"
    return rows


def _latest(rows: list[dict[str, str]]) -> dict[str, int]:
    latest: dict[str, int] = {}
    for row in rows:
        m = ID_RE.match(row["id"])
        latest[m["name"]] = max(latest.get(m["name"], -1), int(m["version"]))
    return latest


def test_every_registered_id_is_the_latest_row_of_the_table(history) -> None:
    latest = _latest(history)
    for entry in ENTRIES:
        spec = gymnasium.spec(entry.id)
        assert spec.name in latest, f"{entry.id} is registered but missing from docs/versions.md"
        assert spec.version == latest[spec.name], (
            f"{entry.id} is registered as v{spec.version} but docs/versions.md's newest {spec.name} is v{latest[spec.name]}"
        )


@pytest.mark.filterwarnings("ignore:.*out of date:DeprecationWarning")  # gymnasium warns, then raises
def test_every_table_row_is_registered_or_deprecated(history) -> None:
    latest = _latest(history)
    registered = {e.id for e in ENTRIES}
    for row in history:
        m = ID_RE.match(row["id"])
        if int(m["version"]) == latest[m["name"]]:
            assert row["id"] in registered, f"docs/versions.md lists {row['id']} as current, but it is not registered"
        else:
            with pytest.raises(gymnasium.error.DeprecatedEnv, match=f"{m['name']}-v{latest[m['name']]}"):
                gymnasium.make(row["id"])


def test_one_current_version_per_name_is_registered() -> None:
    # Were two versions of a name registered by accident, gymnasium would only warn on the old one.
    versions = defaultdict(list)
    for entry in ENTRIES:
        spec = gymnasium.spec(entry.id)
        versions[spec.name].append(spec.version)
    assert all(len(v) == 1 for v in versions.values()), dict(versions)


@pytest.mark.filterwarnings("ignore:.*out of date:DeprecationWarning")
def test_gymnasium_raises_deprecated_env_for_a_replaced_version() -> None:
    name = "PomdpPlanBenchVersionProbe"
    gymnasium.register(f"{name}-v1", entry_point="gymnasium.envs.classic_control:CartPoleEnv")
    try:
        with pytest.raises(gymnasium.error.DeprecatedEnv, match=f"{name}-v1"):
            gymnasium.make(f"{name}-v0")
        assert gymnasium.make(f"{name}-v1").spec.version == 1
    finally:
        del gymnasium.registry[f"{name}-v1"]


def test_env_docstrings_record_the_registered_version() -> None:
    for entry in ENTRIES:
        spec = gymnasium.spec(entry.id)
        module, _, cls = entry.entry_point.partition(":")
        doc = inspect.getdoc(getattr(__import__(module, fromlist=[cls]), cls)) or ""
        history = doc.split("Version History", 1)[-1] if "Version History" in doc else ""
        assert re.search(rf"\bv{spec.version}\b", history), f"{cls}'s Version History does not mention v{spec.version}"


def test_dataset_cards_record_the_env_version() -> None:
    for path in sorted((ROOT / "datasets").glob("*.toml")):
        card = tomllib.loads(path.read_text())
        spec = gymnasium.spec(card["env_id"])
        assert card["env_version"] == spec.version, f"{path.name}: env_version {card['env_version']} != v{spec.version}"
