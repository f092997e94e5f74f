"""docs/scripts/results_table.py: the results page's tables from score files."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "docs" / "scripts" / "results_table.py"
sys.path.insert(0, str(SCRIPT.parent))
from results_table import clustered_se, mean_se  # noqa: E402


def write_result(path: Path, values: dict[int, float], label: str) -> Path:
    episodes = [{"seed": s, "metrics": {"success": v, "placed": 2.0 + v}} for s, v in values.items()]
    path.write_text(json.dumps({"label": label, "agent": "x", "episodes": episodes}))
    return path


def test_clustered_se_is_the_error_of_the_group_means():
    # Two configurations, each played twice: seeds 0, 2 in group 0 and 1, 3 in group 1.
    values = {0: 1.0, 1: 0.0, 2: 1.0, 3: 0.0}
    assert clustered_se(values, 2) == pytest.approx(mean_se([1.0, 0.0])[1])
    assert clustered_se(values, 2) > mean_se(list(values.values()))[1]  # the per-episode error is optimistic


def test_clustered_se_weighs_groups_of_unequal_size_by_their_episodes():
    values = {0: 1.0, 2: 1.0, 4: 1.0, 1: 0.0}  # group 0: three episodes of 1, group 1: one of 0
    mean = 0.75
    residuals = [3 * (1.0 - mean), 0.0 - mean]
    cr1 = (2 / 1 * sum(r * r for r in residuals)) ** 0.5 / 4
    assert clustered_se(values, 2) == pytest.approx(cr1)


def test_table_gives_paired_and_clustered_errors(tmp_path):
    a = write_result(tmp_path / "a.json", {s: float(s % 2 == 0) for s in range(8)}, "model A")
    b = write_result(tmp_path / "b.json", {s: 0.0 for s in range(8)}, "model B")
    out = subprocess.run(
        [sys.executable, str(SCRIPT), str(a), str(b), "--paired", str(b), "--clusters", "4"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    row = next(line for line in out.splitlines() if line.startswith("| model A"))
    assert "50.0 ± 18.9 [28.9]" in row  # success in percent; 4 groups of 2: means 1, 0, 1, 0
    assert "+50.0 ± 18.9 [28.9]" in row  # paired against B's zeros: the same figures
    bad = subprocess.run([sys.executable, str(SCRIPT), str(a), "--clusters", "1"], capture_output=True, text=True)
    assert bad.returncode != 0 and "2 or more groups" in bad.stderr


def run_table(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True)


def test_one_occupied_group_and_secret_seeds_are_refused(tmp_path):
    stride = write_result(tmp_path / "s.json", {32 * i: float(i % 2) for i in range(6)}, "stride")
    bad = run_table(stride, "--clusters", "32")
    assert bad.returncode != 0 and "one group" in bad.stderr
    secret = tmp_path / "secret.json"
    episodes = [{"seed": -1, "metrics": {"success": float(i % 2), "placed": 2.0}} for i in range(6)]
    secret.write_text(json.dumps({"label": "secret", "agent": "x", "episodes": episodes}))
    plain = run_table(secret)
    assert plain.returncode == 0 and "| secret | 50.0 ± 22.4 | 2.00 ± 0.00 | 6 |" in plain.stdout
    bad = run_table(secret, "--clusters", "2")
    assert bad.returncode != 0 and "distinct seeds" in bad.stderr
