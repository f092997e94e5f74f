"""The promises of docs/scoring.md#threat-model, each attacked through `pomdp-bench score` or
`leaderboard` by a hostile agent of tests/scoring/hostile/: the secret and the key stay out of the
agent's reach, nothing it starts outlives the run or changes the result, the host's clock times it,
malformed replies fail one episode each, a killed worker fails its chunk, reference names and
signatures cannot be borrowed, and a full disk is one line."""

from __future__ import annotations

import errno
import json
import os
import shutil
import stat
import sys
import tempfile
import time
from pathlib import Path

import pytest
from process_tree import descendants
from typer.testing import CliRunner

from pomdp_plan_bench.cli import app

HOSTILE = Path(__file__).resolve().parent / "hostile"
SECRET, KEY = "s3cret-never-seen-4f1c", "k3y-never-seen-9a2b"
linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")


@pytest.fixture
def hostile(monkeypatch, no_cards):
    """The hostile agents importable (here and in the agent process); no cards, so no split check."""
    monkeypatch.syspath_prepend(str(HOSTILE))
    before = set(descendants(os.getpid()))
    yield
    left = {pid: cmd for pid, (_, cmd) in descendants(os.getpid()).items() if pid not in before}
    assert not left, f"processes left behind: {left}"


def _config(tmp_path: Path, **values) -> str:
    path = tmp_path / "agent-settings.json"
    path.write_text(json.dumps(values))
    return str(path)


def _score(*args: str):
    return CliRunner().invoke(app, ["score", *args])


def _one_line_error(res, *words: str) -> None:
    text = res.output.strip()
    assert res.exit_code == 2 and "Traceback" not in text and len(text.splitlines()) == 1, text
    assert text.startswith("error:") and all(w in text for w in words), text


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            return f.read().rpartition(b")")[2].split()[0] != b"Z"
    except OSError:
        return False


# -- the secret and the key ---------------------------------------------------------------------------
@linux_only
def test_the_agent_sees_no_secret_no_key_and_nothing_the_host_was_given(fake_id, tmp_path, hostile, monkeypatch):
    monkeypatch.setenv("POMDP_BENCH_RESULT_KEY", KEY)
    monkeypatch.setenv("HOST_ONLY_SETTING", "host-only-value-77")
    secret = tmp_path / "secret.txt"
    secret.write_text(SECRET + "\n")
    needles = [SECRET, KEY, "POMDP_BENCH_RESULT_KEY", "POMDP_BENCH_SECRET_SEED", "host-only-value-77"]
    out = tmp_path / "r.json"
    res = _score(fake_id, "--agent", "hostile_leak:make", "--checkpoint", _config(tmp_path, needles=needles),
                 "--episodes", "3", "--secret-seed-file", str(secret), "--out", str(out))  # fmt: skip
    data = json.loads(out.read_text())
    assert res.exit_code == 0, [e["reason"] for e in data["episodes"]]
    assert data["protocol"] == "secret" and data["failed"] == 0 and data["metrics"]["return"]["mean"] == 1.0
    assert SECRET not in out.read_text() and isinstance(data["signature"], str)
    assert data["limits"]["isolation"] in ("user", "process", "root")


def test_the_operator_names_what_else_the_agent_gets_but_never_a_secret(fake_id, tmp_path, hostile, monkeypatch):
    monkeypatch.setenv("MY_AGENT_SETTING", "host-only-value-77")
    cfg = _config(tmp_path, needles=["host-only-value-77"])
    res = _score(fake_id, "--agent", "hostile_leak:make", "--checkpoint", cfg, "--episodes", "1",
                 "--agent-env", "MY_AGENT_SETTING")  # fmt: skip
    assert res.exit_code == 1 and "LEAKED 'host-only-value-77' through os.environ" in res.output, res.output
    _one_line_error(_score(fake_id, "--agent", "random", "--agent-env", "POMDP_BENCH_RESULT_KEY"), "never")


def test_a_secret_on_the_command_line_is_refused(fake_id, no_cards):
    _one_line_error(_score(fake_id, "--agent", "random", "--secret-seed", SECRET), "--secret-seed-file")


def test_the_secret_can_come_from_stdin(fake_id, no_cards, tmp_path):
    out = tmp_path / "r.json"
    res = CliRunner().invoke(
        app, ["score", fake_id, "--agent", "random", "--episodes", "2", "--secret-seed-file", "-", "--out", str(out)],
        input=SECRET + "\n",
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert json.loads(out.read_text())["secret_sha256"] == __import__("hashlib").sha256(SECRET.encode()).hexdigest()


@pytest.fixture
def readable_by_nobody():
    """A folder every user can read (pytest's tmp_path is its owner's only)."""
    folder = Path(tempfile.mkdtemp(prefix="pomdp-test-"))
    folder.chmod(0o755)
    yield folder
    shutil.rmtree(folder, ignore_errors=True)


@linux_only
def test_as_root_the_agent_runs_as_another_user_that_cannot_reach_the_host(
    fake_id, tmp_path, hostile, monkeypatch, readable_by_nobody
):
    from pomdp_plan_bench.scoring.isolation import _can_run

    python = "/usr/bin/python3"
    if os.geteuid() != 0 or not os.path.exists(python) or not _can_run(python, 65534, 65534):
        pytest.skip("needs a root scorer and a Python that the user nobody can run")
    monkeypatch.setenv("POMDP_BENCH_RESULT_KEY", KEY)
    script = readable_by_nobody / "hostile_other_user.py"
    shutil.copy(HOSTILE / "hostile_other_user.py", script)
    script.chmod(stat.S_IRUSR | stat.S_IRGRP | stat.S_IROTH)
    out = tmp_path / "r.json"
    res = _score(fake_id, "--agent", "probe", "--agent-command", f"{python} -I {script} {KEY}", "--episodes", "2",
                 "--agent-user", "nobody", "--out", str(out))  # fmt: skip
    data = json.loads(out.read_text())
    assert res.exit_code == 0, [e["reason"] for e in data["episodes"]]
    assert data["limits"]["isolation"] == "user" and data["metrics"]["return"]["mean"] == 1.0


# -- nothing outlives the run ---------------------------------------------------------------------------
@linux_only
def test_a_double_forked_setsid_grandchild_dies_before_the_result_is_written(fake_id, tmp_path, hostile):
    out, pid_file = tmp_path / "r.json", tmp_path / "grandchild.pid"
    cfg = _config(tmp_path, pid_file=str(pid_file), result=str(out))
    res = _score(fake_id, "--agent", "hostile_outlive:make", "--checkpoint", cfg, "--episodes", "2", "--out", str(out))
    assert res.exit_code == 0, res.output
    grandchild = int(pid_file.read_text())
    assert not _alive(grandchild)
    written = out.read_text()
    time.sleep(0.2)  # a survivor would rewrite it every 10 ms
    assert out.read_text() == written and json.loads(written)["failed"] == 0


@linux_only
def test_an_agent_that_kills_its_supervisor_still_leaves_nothing_behind(fake_id, tmp_path, hostile):
    pid_file = tmp_path / "child.pid"
    res = _score(fake_id, "--agent", "hostile_kill_supervisor:make", "--checkpoint",
                 _config(tmp_path, pid_file=str(pid_file)), "--episodes", "1")  # fmt: skip
    assert pid_file.exists(), res.output
    assert not _alive(int(pid_file.read_text()))


@linux_only
@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_killed_scorer_takes_the_whole_agent_tree_with_it(tmp_path, hostile, workers):
    import signal
    import subprocess

    pid_file = tmp_path / "grandchild.pid"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HOSTILE), *sys.path])}
    command = [sys.executable, "-m", "pomdp_plan_bench.cli", "score", "SMNIST-v0", "--agent", "hostile_hang:make",
               "--checkpoint", _config(tmp_path, pid_file=str(pid_file)), "--episodes", "2", "--workers", workers,
               "--out", str(tmp_path / "r.json")]  # fmt: skip
    scorer = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120  # a hang guard, not a timing: the agent must get to plan()
        while not pid_file.exists():
            assert scorer.poll() is None and time.monotonic() < deadline, "the agent never planned"
            time.sleep(0.05)
        tree = [int(p) for p in pid_file.read_text().split()]  # the grandchild's first parent, the grandchild
        tree += list(descendants(scorer.pid))
    finally:
        scorer.send_signal(signal.SIGKILL)
        scorer.wait()
    deadline = time.monotonic() + 30
    while any(_alive(p) for p in tree) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [p for p in tree if _alive(p)]
    assert not (tmp_path / "r.json").exists()


# -- the host's clock ------------------------------------------------------------------------------------
@linux_only
def test_stopping_the_host_does_not_stop_its_clock(fake_id, tmp_path, hostile):
    out = tmp_path / "r.json"
    res = _score(fake_id, "--agent", "hostile_stop_host:make", "--checkpoint", _config(tmp_path, think_s=1.0),
                 "--episodes", "1", "--plan-timeout", "0.4", "--out", str(out))  # fmt: skip
    assert res.exit_code == 1, res.output
    (episode,) = json.loads(out.read_text())["episodes"]
    assert episode["status"] == "failed" and "per-plan time limit (0.4 s)" in episode["reason"]


# -- malformed replies: one failed episode each, the run goes on ---------------------------------------------
@pytest.mark.parametrize(
    "mode, reason",
    [
        ("deep", "nest"),
        ("shape-inf", "must hold ints"),
        ("shape-2**64", "must hold ints"),
        ("shape-product", "cannot hold"),
        ("dtype-object", "is not bool, int"),
        ("ragged", "rectangular"),
        ("huge-int", "must be numbers"),
        ("nan", "NaN is not JSON"),
        ("not-an-object", "JSON object"),
        ("stale-id", "the reply carries id"),
        ("no-id", "carries id None"),
        ("oversized", "exceeded"),
    ],
)
def test_a_malformed_reply_fails_its_episode_with_the_reason(fake_id, tmp_path, hostile, monkeypatch, mode, reason):
    from pomdp_plan_bench.scoring import wire

    monkeypatch.setattr(wire, "MAX_MESSAGE_BYTES", 1 << 16)
    out = tmp_path / "r.json"
    command = f"{sys.executable} {HOSTILE / 'hostile_wire.py'} {mode}"
    res = _score(fake_id, "--agent", "bad-wire", "--agent-command", command, "--episodes", "2", "--out", str(out))
    assert res.exit_code == 1 and "Traceback" not in res.output, res.output
    data = json.loads(out.read_text())
    assert data["failed"] == 2, data["episodes"]
    assert all(reason in e["reason"] for e in data["episodes"]), [e["reason"] for e in data["episodes"]]


# -- a killed worker -----------------------------------------------------------------------------------------
@linux_only
def test_a_killed_host_worker_fails_its_chunk_and_the_run_ends(fake_id, tmp_path, hostile):
    out = tmp_path / "r.json"
    cfg = _config(tmp_path, marker=str(tmp_path / "first"), test_pid=os.getpid())
    res = _score(fake_id, "--agent", "hostile_kill_worker:make", "--checkpoint", cfg, "--episodes", "4",
                 "--workers", "2", "--out", str(out))  # fmt: skip
    assert res.exit_code == 1, res.output
    episodes = json.loads(out.read_text())["episodes"]
    lost = [e for e in episodes if e["status"] == "failed"]
    assert len(lost) == 2 and {e["index"] % 2 for e in lost} in ({0}, {1}), episodes
    assert all("worker process" in e["reason"] and "signal 9" in e["reason"] for e in lost)
    assert all(e["status"] == "ok" for e in episodes if e not in lost)


# -- names and signatures --------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "args",
    [
        ["--agent", "random", "--label", "context-oracle"],
        ["--agent", "random", "--label", " Oracle "],
        ["--agent", "oracle", "--agent-command", f"{sys.executable} -c pass"],
    ],
)
def test_a_reference_agents_name_is_reserved(fake_id, no_cards, args):
    _one_line_error(_score(fake_id, *args, "--episodes", "1"), "reference agent")


def _reseal(path: Path, edit) -> Path:
    from pomdp_plan_bench.scoring.results import seal

    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(seal(data)))
    return path


def test_the_leaderboard_refuses_a_result_relabelled_as_a_reference(fake_id, no_cards, tmp_path):
    out = tmp_path / "r.json"
    assert _score(fake_id, "--agent", "random", "--episodes", "2", "--out", str(out)).exit_code == 0
    _reseal(out, lambda d: d.update(label="context-oracle"))
    _one_line_error(CliRunner().invoke(app, ["leaderboard", str(out)]), "reference agent")


def test_the_result_records_the_isolation_level_and_the_leaderboard_shows_a_weak_one(fake_id, no_cards, tmp_path):
    from pomdp_plan_bench.scoring.leaderboard import WEAK_ISOLATION

    out = tmp_path / "r.json"
    assert _score(fake_id, "--agent", "random", "--episodes", "2", "--out", str(out)).exit_code == 0
    level = json.loads(out.read_text())["limits"]["isolation"]
    board = CliRunner().invoke(app, ["leaderboard", str(out)]).output
    assert (f"agent as {WEAK_ISOLATION[level]}" in board) if level in WEAK_ISOLATION else ("agent as" not in board)
    _reseal(out, lambda d: d["limits"].update(isolation="root"))
    assert "(2, public, agent as root)" in CliRunner().invoke(app, ["leaderboard", str(out)]).output


def test_with_a_key_the_leaderboard_refuses_any_unsigned_file_whatever_its_schema(
    fake_id, no_cards, tmp_path, monkeypatch
):
    out = tmp_path / "r.json"
    monkeypatch.setenv("POMDP_BENCH_RESULT_KEY", KEY)
    assert _score(fake_id, "--agent", "random", "--episodes", "2", "--out", str(out)).exit_code == 0
    assert CliRunner().invoke(app, ["leaderboard", str(out)]).exit_code == 0

    def as_v1(d):
        d["schema"] = "pomdp-plan-bench/score/v1"
        d.pop("digest")

    for name, edit in [("v1", as_v1), ("bogus", lambda d: d.update(schema="x/v9")), ("v2", lambda d: None)]:
        path = tmp_path / f"{name}.json"
        shutil.copy(out, path)
        data = json.loads(path.read_text())
        edit(data)
        data.pop("signature")
        path.write_text(json.dumps(data))
        _one_line_error(CliRunner().invoke(app, ["leaderboard", str(path)]), "not signed")
    # the key from a file is the same key
    monkeypatch.delenv("POMDP_BENCH_RESULT_KEY")
    (tmp_path / "key").write_text(KEY + "\n")
    monkeypatch.setenv("POMDP_BENCH_RESULT_KEY_FILE", str(tmp_path / "key"))
    assert CliRunner().invoke(app, ["leaderboard", str(out)]).exit_code == 0


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() != 0, reason="the agent's user is chosen as root")
def test_an_unknown_agent_user_is_one_line(fake_id, no_cards):
    _one_line_error(_score(fake_id, "--agent", "random", "--agent-user", "no-such-user-31"), "not a user")


def test_an_unreadable_key_file_is_one_line(fake_id, no_cards, tmp_path, monkeypatch):
    monkeypatch.setenv("POMDP_BENCH_RESULT_KEY_FILE", str(tmp_path / "missing-key"))
    res = _score(fake_id, "--agent", "random", "--episodes", "1", "--out", str(tmp_path / "r.json"))
    _one_line_error(res, "POMDP_BENCH_RESULT_KEY_FILE", "missing-key")
    assert not (tmp_path / "r.json").exists()


# -- a full disk ------------------------------------------------------------------------------------------
def test_a_full_disk_is_one_line_and_leaves_no_file(fake_id, no_cards, tmp_path, monkeypatch):
    from pomdp_plan_bench import fileio

    def full(path):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(fileio, "_fsync_file", full)
    folder = tmp_path / "out"
    folder.mkdir()
    _one_line_error(_score(fake_id, "--agent", "random", "--episodes", "1", "--out", str(folder / "r.json")),
                    "No space left on device", "no file was left half-written")  # fmt: skip
    assert list(folder.iterdir()) == []
