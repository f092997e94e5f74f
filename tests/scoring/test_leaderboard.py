import csv
import io

import pytest

from pomdp_plan_bench.scoring.harness import ScoreConfig, format_table, score_to_file
from pomdp_plan_bench.scoring.leaderboard import write_leaderboard
from pomdp_plan_bench.scoring.results import seal


@pytest.fixture
def results(tmp_path, no_cards):
    paths = []
    for agent in ("random", "oracle", "memoryless"):
        path = tmp_path / f"{agent}.json"
        score_to_file(ScoreConfig(env_id="MemoryMaze2D-9x9-v2", agent=agent, episodes=4), path)
        paths.append(path)
    path = tmp_path / "smnist.json"
    score_to_file(ScoreConfig(env_id="SMNIST-v0", agent="memoryless", episodes=2), path)
    return paths + [path]


def test_leaderboard_outputs(results, tmp_path):
    md_path, csv_path, fig_path = (
        tmp_path / "lb" / "board.md",
        tmp_path / "lb" / "board.csv",
        tmp_path / "lb" / "board.png",
    )
    md = write_leaderboard(results, markdown=md_path, csv_path=csv_path, figure=fig_path)
    assert "### 2D Memory Maze" in md and "### Superimposed MNIST" in md and "### Normalized score" in md
    maze = md.split("### Superimposed MNIST")[0]
    header = next(line for line in maze.splitlines() if line.startswith("| Method"))
    assert header.index("Maze MSE") < header.index("Distance") < header.index("Return")  # Table 1's order
    rows = [line for line in maze.splitlines() if line.startswith("| `")]
    assert [r.split("|")[1].strip() for r in rows] == ["`random`", "`memoryless`", "`oracle`"]
    assert rows[-1].split("|")[2:5] == [" 0 ± 0 ", " 0 ± 0 ", " 1 ± 0 "]  # the oracle: MSE 0, distance 0, return 1
    norm = md.split("### Normalized score")[1]
    oracle = next(line for line in norm.splitlines() if line.startswith("| `oracle`"))
    assert "100.0 (4, public)" in oracle  # normalized with the stored references
    assert "![leaderboard](board.png)" in md_path.read_text()
    table = list(csv.DictReader(io.StringIO(csv_path.read_text())))
    assert {(r["method"], r["env_id"], r["metric"]) for r in table} >= {
        ("oracle", "MemoryMaze2D-9x9-v2", "return"),
        ("memoryless", "SMNIST-v0", "mse"),
    }
    assert fig_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_maze_success_reaches_json_table_and_leaderboard(results, tmp_path):
    import json

    from pomdp_plan_bench.scoring.harness import score

    oracle = json.loads(results[1].read_text())
    assert oracle["metrics"]["success"] == {"mean": 1.0, "stderr": 0.0, "n": 4}
    assert oracle["metric_directions"]["success"] is True
    assert all(e["metrics"]["success"] == 1.0 for e in oracle["episodes"])
    table = format_table(score(ScoreConfig(env_id="MemoryMaze2D-9x9-v2", agent="memoryless", episodes=2)))
    assert any(line.split()[:2] == ["success", "0.0000"] for line in table.splitlines())
    md_path, csv_path = tmp_path / "board.md", tmp_path / "board.csv"
    md = write_leaderboard(results, markdown=md_path, csv_path=csv_path)
    maze = md.split("### Superimposed MNIST")[0]
    header = next(line for line in maze.splitlines() if line.startswith("| Method"))
    assert header.index("Return") < header.index("Success (↑)")
    row = next(line for line in maze.splitlines() if line.startswith("| `oracle`"))
    assert row.split("|")[5] == " 1 ± 0 "  # Success, after Maze MSE, Distance and Return
    rows = list(csv.DictReader(io.StringIO(csv_path.read_text())))
    assert {(r["method"], r["metric"], r["mean"]) for r in rows} >= {
        ("oracle", "success", "1.0"),
        ("random", "success", "0.0"),
    }


def test_leaderboard_needs_results():
    with pytest.raises(ValueError, match="no result files"):
        write_leaderboard([])


def test_cli_score_and_leaderboard(tmp_path, no_cards):
    import subprocess
    import sys

    out = tmp_path / "r.json"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "pomdp_plan_bench.cli",
            "score",
            "MemoryMaze2D-9x9-v2",
            "--agent",
            "oracle",
            "--episodes",
            "2",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "return" in run.stdout and out.exists()
    run = subprocess.run(
        [sys.executable, "-m", "pomdp_plan_bench.cli", "leaderboard", str(out)],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "`oracle`" in run.stdout
    bad = subprocess.run(
        [
            sys.executable,
            "-m",
            "pomdp_plan_bench.cli",
            "score",
            "MemoryMaze2D-9x9-v2",
            "--agent",
            "nope_module:make",
            "--episodes",
            "1",
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert bad.returncode != 0 and "nope_module" in bad.stderr


def test_leaderboard_refuses_results_of_another_env_version(results, tmp_path):
    import json

    from pomdp_plan_bench.errors import EnvVersionMismatch

    stale = json.loads(results[0].read_text())
    stale["env_id"] = "MemoryMaze2D-9x9-v7"  # not registered: as if scored on a removed version
    path = tmp_path / "stale.json"
    path.write_text(json.dumps(seal(stale)))
    with pytest.raises(EnvVersionMismatch, match="v7"):
        write_leaderboard([results[0], path])


def test_label_names_the_method_on_the_leaderboard(tmp_path, no_cards):
    paths = []
    for label in ("run-a", "run-b"):  # one agent string, two labels: two rows
        path = tmp_path / f"{label}.json"
        score_to_file(ScoreConfig(env_id="MemoryMaze2D-9x9-v2", agent="random", episodes=2, label=label), path)
        paths.append(path)
    md = write_leaderboard(paths)
    assert "`run-a`" in md and "`run-b`" in md


def test_closed_loop_results_are_their_own_rows(tmp_path, no_cards):
    paths = []
    for name, k in (("open", None), ("closed", 1)):
        path = tmp_path / f"{name}.json"
        score_to_file(ScoreConfig(env_id="MemoryMaze2D-9x9-v2", agent="walker", episodes=2, replan_every=k), path)
        paths.append(path)
    md = write_leaderboard(paths)
    assert "| `walker` |" in md and "| `walker (closed loop, k=1)` |" in md


def _edit(path, tmp_path, name, change, reseal):
    import json

    data = json.loads(path.read_text())
    change(data)
    out = tmp_path / name
    out.write_text(json.dumps(seal(data) if reseal else data))
    return out


def test_edited_results_are_refused_naming_the_file(results, tmp_path):
    from pomdp_plan_bench.errors import TamperedResult

    random_json = results[0]

    def boost(d):
        d["normalized_score"] = 1e9

    def mean(d):
        d["metrics"]["return"]["mean"] = 0.99

    def episodes(d):
        for e in d["episodes"]:
            e["metrics"]["return"] = 1.0

    def primary(d):
        d["primary_metric"] = "distance"

    # Any edit without recomputing the digest is caught by it.
    for change in (boost, mean, episodes):
        bad = _edit(random_json, tmp_path, f"{change.__name__}.json", change, reseal=False)
        with pytest.raises(TamperedResult, match=f"{bad.name}.*edited"):
            write_leaderboard([bad])
    # With the digest recomputed: a summary that does not follow from the episodes is refused, and an
    # edited normalized score is never read (it is recomputed from the per-episode values).
    with pytest.raises(TamperedResult, match="mean.json.*'return' summary"):
        write_leaderboard([_edit(random_json, tmp_path, "mean.json", mean, reseal=True)])
    with pytest.raises(TamperedResult, match="ranks by 'distance'"):
        write_leaderboard([_edit(random_json, tmp_path, "primary.json", primary, reseal=True)])
    md = write_leaderboard([_edit(random_json, tmp_path, "boost.json", boost, reseal=True)])
    assert "1000000000" not in md and "1e+09" not in md


def test_a_signing_key_rejects_unsigned_files(results, tmp_path, monkeypatch):
    from pomdp_plan_bench.errors import TamperedResult

    monkeypatch.setenv("POMDP_BENCH_RESULT_KEY", "leaderboard-key")
    with pytest.raises(TamperedResult, match="not signed"):
        write_leaderboard([results[0]])
    signed = tmp_path / "signed.json"
    score_to_file(ScoreConfig(env_id="MemoryMaze2D-9x9-v2", agent="random", episodes=2), signed)
    assert "`random`" in write_leaderboard([signed])


def test_duplicate_labels_need_keep(results, tmp_path, no_cards):
    from pomdp_plan_bench.errors import LeaderboardError

    again = tmp_path / "random-again.json"
    score_to_file(ScoreConfig(env_id="MemoryMaze2D-9x9-v2", agent="random", episodes=3), again)
    with pytest.raises(LeaderboardError, match="both 'random' on MemoryMaze2D-9x9-v2.*--keep"):
        write_leaderboard([results[0], again])
    md = write_leaderboard([results[0], again], keep=[again])
    assert "(3, public" in md and "(4, public" not in md  # (then the isolation level, where it is weak)


def _schema(path):
    import json

    return json.loads(path.read_text())["schema"]


def test_a_result_of_another_schema_is_refused_naming_file_schema_and_the_fix(results, tmp_path):
    import re

    from typer.testing import CliRunner

    from pomdp_plan_bench.cli import app
    from pomdp_plan_bench.errors import DataSourceError

    def v1(d):  # the pre-release layout: no digest, no protocol
        d["schema"] = "pomdp-plan-bench/score/v1"
        for key in ("digest", "protocol", "secret_sha256", "env_import", "task_title", "metric_labels", "limits"):
            d.pop(key, None)

    cases = [
        ("old.json", v1, False),
        ("old-sealed.json", lambda d: d.update(schema="pomdp-plan-bench/score/v1"), True),  # its digest is valid
        ("future.json", lambda d: d.update(schema="pomdp-plan-bench/score/v3"), True),
    ]
    for name, change, reseal in cases:
        path = _edit(results[1], tmp_path, name, change, reseal=reseal)
        want = (
            rf"result file .*{re.escape(name)} has schema {re.escape(repr(_schema(path)))}, expected "
            r"'pomdp-plan-bench/score/v2'.*score the agent again with `pomdp-bench score"
        )
        with pytest.raises(DataSourceError, match=want):
            write_leaderboard([results[0], path])
        res = CliRunner().invoke(app, ["leaderboard", str(path)])
        text = res.output.strip()
        assert res.exit_code == 2 and len(text.splitlines()) == 1 and text.startswith("error:"), text
        assert name in text and "pomdp-bench score" in text and "score/v2" in text, text
