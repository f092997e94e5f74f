"""The results page's headline table is the one its score files give (docs/scripts/results_page.py)."""

import importlib.util
import json
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _page_module():
    spec = importlib.util.spec_from_file_location("results_page", ROOT / "docs" / "scripts" / "results_page.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["results_page"] = module  # a dataclass module must be importable by its name
    spec.loader.exec_module(module)
    return module


def test_the_headline_table_is_generated_from_the_committed_score_files():
    page = _page_module()
    text = page.PAGE.read_text()
    assert page.render(text) == text, "docs/results.md is stale: run `python docs/scripts/results_page.py`"


def test_an_edited_score_file_changes_the_table(tmp_path, monkeypatch):
    page = _page_module()
    claims = page.tomllib.loads(page.CLAIMS.read_text())["claim"]
    claim = next(
        c for c in claims if c["kind"] == "order" and (ROOT / c["better"]).is_file() and (ROOT / c["worse"]).is_file()
    )
    before = page.row(claim)
    # the same claim read from a copy whose better row lost every success: the verdict flips
    data = json.loads((ROOT / claim["better"]).read_text())
    for episode in data["episodes"]:
        episode["metrics"][claim["metric"]] = 0.0
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(data))
    shutil.copy(ROOT / claim["worse"], tmp_path / "worse.json")
    monkeypatch.setattr(page, "ROOT", tmp_path)
    after = page.row({**claim, "better": "edited.json", "worse": "worse.json"})
    assert after.suite != before.suite


def test_a_missing_score_file_is_pending_with_its_reason():
    page = _page_module()
    claim = {
        "claim": "x",
        "source": "Table 1",
        "kind": "value",
        "paper": 0.5,
        "paper_metric": "Return",
        "metric": "success",
        "result": "baselines/checkpoints/results/no-such-file.json",
        "pending": "not trained",
    }
    assert page.row(claim).verdict == "pending: not trained"


def test_the_learning_curve_pairs_each_step_with_the_runs_previous_one(tmp_path, monkeypatch):
    page = _page_module()
    curves = tmp_path / page.CURVES
    curves.mkdir(parents=True)

    def write(name, rows):
        (curves / name).write_text(json.dumps({"rows": [{"step": s, "per_episode": hits} for s, hits in rows]}))

    write("a.json", [(1000, [0, 0, 1, 1]), (2000, [1, 0, 1, 1])])
    write("a-long.json", [(4000, [1, 1, 1, 1])])
    write("b.json", [(1000, [0, 0, 0, 1]), (2000, [0, 0, 1, 1])])
    monkeypatch.setattr(page, "ROOT", tmp_path)
    spec = {
        "runs": [
            {"label": "A", "files": [{"file": "a.json"}, {"file": "a-long.json", "note": "its own run"}]},
            {"label": "B", "files": [{"file": "b.json"}]},
        ]
    }
    lines = page.curve_table(spec).splitlines()
    assert lines[0] == "| Training step | A | vs previous | B | vs previous | A − B |"
    assert lines[2] == "| 1,000 | 50.0 ± 28.9 % |  | 25.0 ± 25.0 % |  | +25.0 ± 25.0 |"
    assert lines[3] == "| 2,000 | 75.0 ± 25.0 % | +25.0 ± 25.0 | 50.0 ± 28.9 % | +25.0 ± 25.0 | +25.0 ± 25.0 |"
    assert lines[4] == "| 4,000 (its own run) | 100.0 ± 0.0 % | +25.0 ± 25.0 |  |  |  |"
