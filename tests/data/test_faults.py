"""Datasets under faults: random corruption, damaged metadata and cards, concurrent builds, killed builds."""

import errno
import json
import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from data_fakes import FAKE_CARD
from typer.testing import CliRunner

import pomdp_plan_bench.data.collector as collect_mod
from pomdp_plan_bench.cli import app
from pomdp_plan_bench.data import collect, dataset_dir, find_card, load, load_stats, verify
from pomdp_plan_bench.data.checks import dataset_problem, dataset_status
from pomdp_plan_bench.data.lock import dataset_lock, is_locked
from pomdp_plan_bench.errors import DatasetBusyError, DataSourceError, PomdpBenchError

FAKE_CLI = Path(__file__).resolve().parent / "fake_cli.py"
runner = CliRunner()


def _data(card):
    return dataset_dir(card.dataset_id) / "data"


def _verify_cli(name):
    out = runner.invoke(app, ["datasets", "verify", name])
    assert isinstance(out.exception, SystemExit) or out.exception is None, out.exception
    assert "Traceback" not in out.output
    return out


def _big_card(folder, name="fake-big", num_episodes=16, episode_length=3000, shard_size=2):
    text = FAKE_CARD.format(
        split="train", num_episodes=num_episodes, episode_length=episode_length, seed=0, shard_size=shard_size
    )
    (folder / f"{name}.toml").write_text(text.replace("expert-train-v0", f"expert-{name}-v0"))
    return find_card(name)


def _cli(*args):
    return subprocess.Popen(
        [sys.executable, str(FAKE_CLI), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=os.environ.copy(),
    )


def _children(pid):
    """Pids whose parent is `pid` (from /proc)."""
    kids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid and fields[0] != "Z":
                kids.append(int(entry.name))
    return kids


def _alive(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _kill(pids):
    """Clean up after a failing test: no process of ours outlives it."""
    for pid in pids:
        if _alive(pid):
            os.kill(pid, signal.SIGKILL)


def _wait_for(condition, timeout, step=0.05):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(step)
    return condition()


# --- verify, load and load_stats on damaged datasets ----------------------------------------------------------


def _corrupt(rng, data, clean):
    name = rng.choice(sorted(clean))
    raw = bytearray(clean[name])
    kind = rng.choice(["truncate", "flip", "delete", "garble"])
    if kind == "delete":
        (data / name).unlink()
        return name, kind
    if kind == "truncate":
        raw = raw[: rng.randrange(len(raw))]
    elif kind == "flip":
        for _ in range(rng.randint(1, 3)):
            raw[rng.randrange(len(raw))] ^= rng.randint(1, 255)
    else:
        raw = bytearray(rng.randbytes(rng.randint(0, len(raw))))
    (data / name).write_bytes(bytes(raw))
    return name, kind


@pytest.mark.integration  # over a few seconds: out of the unit tier
def test_verify_reports_every_random_corruption(minari_root, cards):
    collect(find_card("fake-train"), progress=False)  # so the split check reads another dataset's levels too
    card = find_card("fake-test")
    collect(card, progress=False)
    data = _data(card)
    clean = {p.name: p.read_bytes() for p in data.iterdir()}
    clean_stats = load_stats("fake-test")
    rng = random.Random(0)
    for case in range(300):
        for name, raw in clean.items():
            (data / name).write_bytes(raw)
        name, kind = _corrupt(rng, data, clean)
        what = f"case {case}: {kind} {name}"
        out = _verify_cli("fake-test")
        assert out.exit_code == 1 and "FAIL " in out.output, (what, out.output)
        try:
            ds = load("fake-test")
        except PomdpBenchError:
            pass
        else:  # never fewer episodes than recorded
            assert ds.total_episodes == 3, what
        try:
            stats = load_stats("fake-test")
        except PomdpBenchError:
            pass
        else:  # metadata.json is checksummed: stats come back unchanged or not at all
            np.testing.assert_array_equal(stats.obs_mean, clean_stats.obs_mean, err_msg=what)
            np.testing.assert_array_equal(stats.obs_std, clean_stats.obs_std, err_msg=what)


def _edit_metadata(data, edit):
    meta = json.loads((data / "metadata.json").read_text())
    edit(meta)
    (data / "metadata.json").write_text(json.dumps(meta))


def _scale_stats(meta):
    obs = meta["pomdp_plan_bench"]["normalization"]["observations"]
    obs["mean"] = [m * 1e6 for m in obs["mean"]]


@pytest.mark.parametrize(
    "edit",
    [
        lambda m: m.update(total_episodes=2),
        _scale_stats,
        lambda m: m["pomdp_plan_bench"].pop("normalization"),
        lambda m: m["pomdp_plan_bench"]["checksum"].pop("metadata_sha256"),
    ],
)
def test_edited_metadata_fails_verify_load_and_stats(minari_root, cards, edit):
    card = find_card("fake-test")
    collect(card, progress=False)
    _edit_metadata(_data(card), edit)
    out = _verify_cli("fake-test")
    assert out.exit_code == 1 and "FAIL checksum (metadata)" in out.output, out.output
    with pytest.raises(DataSourceError, match="damaged.*collect fake-test --overwrite"):
        load("fake-test")
    with pytest.raises(DataSourceError, match="metadata.json"):
        load_stats("fake-test")


def _without_metadata_checksum(meta):
    """metadata.json with the checksum record of a build that wrote no `scheme` and no `metadata_sha256`."""
    for key in ("scheme", "metadata_sha256"):
        meta["pomdp_plan_bench"]["checksum"].pop(key)


def test_a_checksum_record_without_scheme_2_is_refused_with_the_rebuild_command(minari_root, cards):
    card = find_card("fake-test")
    collect(card, progress=False)
    _edit_metadata(_data(card), _without_metadata_checksum)
    out = _verify_cli("fake-test")
    assert out.exit_code == 1 and "FAIL checksum (metadata)" in out.output and "scheme 2" in out.output, out.output
    with pytest.raises(
        DataSourceError, match="damaged: .*the checksum record.*scheme 2.*collect fake-test --overwrite"
    ):
        load("fake-test")
    with pytest.raises(DataSourceError, match="scheme 2"):
        load_stats("fake-test")
    assert dataset_status(card).startswith("broken (") and "scheme 2" in dataset_status(card)


@pytest.mark.parametrize("content", [None, b"", b"{not json", b"\xff\xfe garbage", b"[1, 2]"])
def test_missing_or_garbage_metadata_is_a_clear_error(minari_root, cards, content):
    card = find_card("fake-test")
    collect(card, progress=False)
    path = _data(card) / "metadata.json"
    path.unlink() if content is None else path.write_bytes(content)
    out = _verify_cli("fake-test")
    assert out.exit_code == 1 and "FAIL" in out.output
    for call in (lambda: load("fake-test"), lambda: load_stats("fake-test")):
        with pytest.raises(DataSourceError, match="metadata.json"):
            call()
    assert dataset_status(card).startswith("broken")


def test_deleted_data_file_is_broken_in_list_show_and_verify(minari_root, cards):
    card = find_card("fake-test")
    collect(card, progress=False)
    assert dataset_status(card) == "built"
    (_data(card) / "main_data.hdf5").unlink()
    out = runner.invoke(app, ["datasets", "list"])
    line = next(l for l in out.output.splitlines() if l.startswith("fake-test"))
    assert "broken" in line and "main_data.hdf5 is missing" in line, line
    assert "broken" in runner.invoke(app, ["datasets", "show", "fake-test"]).output
    out = _verify_cli("fake-test")
    assert out.exit_code == 1 and "FAIL files: missing" in out.output
    with pytest.raises(DataSourceError, match="main_data.hdf5 is missing"):
        load("fake-test")


def test_fewer_episodes_in_the_file_than_recorded_is_refused(minari_root, cards):
    import h5py

    card = find_card("fake-test")
    collect(card, progress=False)
    with h5py.File(_data(card) / "main_data.hdf5", "a") as f:
        del f["episode_2"]
    assert not verify(card).ok
    with pytest.raises(DataSourceError, match="damaged"):
        load("fake-test")


@pytest.mark.parametrize("content,match", [(b"x = = [\n", "not valid TOML"), (b"\xff\xfe\x00 bad", "not UTF-8")])
def test_a_bad_card_fails_the_split_check_and_names_the_file(minari_root, cards, content, match):
    collect(find_card("fake-test"), progress=False)
    (cards / "zz.toml").write_bytes(content)
    report = verify(find_card("fake-test"))
    splits = next(c for c in report.checks if c.name == "splits")
    assert not splits.ok and "zz.toml" in splits.detail and match in splits.detail
    out = _verify_cli("fake-test")
    assert out.exit_code == 1 and "FAIL splits" in out.output
    out = runner.invoke(app, ["datasets", "list"])
    assert (
        out.exit_code == 2 and "zz.toml" in out.output and match in out.output and out.exception.__class__ is SystemExit
    )


# --- the build lock ------------------------------------------------------------------------------------------


def test_a_held_lock_makes_a_second_build_fail_clearly(minari_root, cards):
    card = find_card("fake-test")
    with dataset_lock(dataset_dir(card.dataset_id), card.dataset_id):
        assert is_locked(dataset_dir(card.dataset_id)) and dataset_status(card) == "building"
        with pytest.raises(DatasetBusyError, match=f"pid {os.getpid()}"):
            collect(card, progress=False)
        out = runner.invoke(app, ["collect", "fake-test", "--overwrite"])
        assert out.exit_code == 2 and "being built by another process" in out.output
        assert len(out.output.strip().splitlines()) == 1
    assert not is_locked(dataset_dir(card.dataset_id))
    assert collect(card, progress=False).num_episodes == 3


def test_wait_serializes_behind_the_holder(minari_root, cards):
    card = find_card("fake-test")
    results = []
    with dataset_lock(dataset_dir(card.dataset_id), card.dataset_id):
        thread = threading.Thread(target=lambda: results.append(collect(card, progress=False, wait=True)))
        thread.start()
        time.sleep(0.5)
        assert thread.is_alive() and not dataset_dir(card.dataset_id).exists()
    thread.join(60)
    assert results and results[0].num_episodes == 3


@pytest.mark.integration  # over a few seconds: out of the unit tier
def test_concurrent_overwrites_never_publish_a_wrong_dataset(minari_root, cards):
    card = _big_card(cards, num_episodes=8, episode_length=2000)
    reference = collect(card, progress=False).sha256
    for _ in range(2):
        procs = [_cli("collect", card.name, "--overwrite", "--workers", "2") for _ in range(2)]
        outs = [(p.wait(120), p.stdout.read()) for p in procs]
        assert any(rc == 0 for rc, _ in outs), outs
        for rc, text in outs:
            assert rc in (0, 2) and "Traceback" not in text, text
            if rc == 2:
                assert "being built by another process" in text
        assert dataset_problem(card.dataset_id, card.num_episodes) is None
        assert verify(card).ok
        assert collect_mod.file_sha256(_data(card) / "main_data.hdf5") == reference


def test_a_short_merge_is_not_published_nor_advised_for_update_card(minari_root, cards, monkeypatch):
    card = find_card("fake-test")
    good = collect(card, progress=False)
    real = collect_mod.merge_shards
    monkeypatch.setattr(collect_mod, "merge_shards", lambda files, out: real(files[:-1], out))
    out = runner.invoke(app, ["collect", "fake-test", "--overwrite", "--update-card"])
    assert out.exit_code == 2 and "nothing was published" in out.output and "--update-card" not in out.output
    assert find_card("fake-test").sha256 == ""  # the card was not touched
    assert collect_mod.file_sha256(_data(card) / "main_data.hdf5") == good.sha256 and verify(card).ok


def test_overwrite_without_an_atomic_exchange_still_publishes(minari_root, cards, monkeypatch):
    import pomdp_plan_bench.data.lock as lock_mod

    card = find_card("fake-test")
    first = collect(card, progress=False)
    monkeypatch.setattr(lock_mod, "_renameat2_exchange", lambda a, b: False)
    assert collect(card, overwrite=True, progress=False).sha256 == first.sha256
    assert verify(card).ok
    assert not [p for p in dataset_dir(card.dataset_id).parent.iterdir() if ".old-" in p.name]


# --- bad input to `collect` and `datasets`: one line, exit 2 ------------------------------------------------


def _bad_kwargs_card(cards):
    text = FAKE_CARD.format(split="train", num_episodes=2, episode_length=5, seed=0, shard_size=1)
    (cards / "bad-kwargs.toml").write_text(text.replace("[env_kwargs]\n", '[env_kwargs]\nn = "seven"\n'))
    return "bad-kwargs"


def _bad_kwargs_dataset(cards):
    name = _bad_kwargs_card(cards)
    (dataset_dir(find_card(name).dataset_id) / "data").mkdir(parents=True)
    return name


def _bad_expert_card(cards):
    text = FAKE_CARD.format(split="train", num_episodes=2, episode_length=5, seed=0, shard_size=1)
    (cards / "bad-expert.toml").write_text(text.replace('expert = "default"', 'expert = "no_such_module:Expert"'))
    return "bad-expert"


def _latin1_card(cards):
    (cards / "latin1.toml").write_bytes('description = "caf\xe9"\n'.encode("latin-1"))
    return str(cards / "latin1.toml")


@pytest.mark.parametrize(
    "args,match",
    [
        (["collect", "nope"], "no dataset card named or with dataset_id 'nope'"),
        (["collect", "fake-test", "--workers", "0"], "workers=0 must be >= 1"),
        (["collect", "fake-test", "--executor", "threads"], "executor='threads' is not one of"),
        (["collect", _bad_kwargs_card], "cannot be made.*fix \\[env_kwargs\\]"),
        (["collect", _bad_expert_card], "no_such_module:Expert.*cannot be made"),
        (["collect", _latin1_card], "not UTF-8"),
        (["collect", "missing.toml"], "does not exist"),
        (["datasets", "verify", "nope"], "no dataset card named"),
        (["datasets", "verify", "fake-test"], "is not built.*pomdp-bench collect fake-test"),
        (["datasets", "show", "nope"], "no dataset card named"),
        (["datasets", "verify", _bad_kwargs_dataset], "cannot be made.*fix \\[env_kwargs\\]"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(minari_root, cards, args, match):
    args = [a(cards) if callable(a) else a for a in args]
    out = runner.invoke(app, args)
    assert out.exit_code == 2, out.output
    assert isinstance(out.exception, SystemExit) and "Traceback" not in out.output
    lines = out.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    assert re.search(match, lines[0]), lines[0]


def test_datasets_folder_that_is_a_file_is_one_line(tmp_path, cards, monkeypatch):
    (tmp_path / "afile").write_text("")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "afile"))
    for args in (["collect", "fake-test"], ["datasets", "list"], ["datasets", "verify", "fake-test"]):
        out = runner.invoke(app, args)
        assert out.exit_code == 2 and "MINARI_DATASETS_PATH" in out.output, (args, out.output)
        assert len(out.output.strip().splitlines()) == 1


def test_disk_full_is_one_line_and_resumes(minari_root, cards, monkeypatch):
    card = find_card("fake-train")

    def full(files, out):
        raise OSError(errno.ENOSPC, "No space left on device", str(out))

    monkeypatch.setattr(collect_mod, "merge_shards", full)
    out = runner.invoke(app, ["collect", "fake-train"])
    assert out.exit_code == 2 and "No space left on device" in out.output and "run the same command again" in out.output
    assert not dataset_dir(card.dataset_id).exists()
    monkeypatch.undo()
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(minari_root))
    monkeypatch.setenv("POMDP_BENCH_CARDS", str(cards))
    result = collect(card, progress=False)
    assert (result.shards_reused, result.shards_built) == (4, 0) and verify(card).ok


# --- killed builds ---------------------------------------------------------------------------------------------


def test_sigkill_of_collect_leaves_no_worker_alive(minari_root, cards):
    card = _big_card(cards, num_episodes=16, episode_length=20000)
    proc = _cli("collect", card.name, "--workers", "2")
    workers = []
    try:
        assert _wait_for(lambda: len(_children(proc.pid)) >= 2, 60), "the pool workers never started"
        workers = _children(proc.pid)
        assert dataset_status(card) == "building"
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        assert _wait_for(lambda: not any(_alive(w) for w in workers), 10), f"orphaned workers {workers}"
    finally:
        if proc.poll() is None:
            proc.kill()
        _kill(workers)
    assert not is_locked(dataset_dir(card.dataset_id)) and not dataset_dir(card.dataset_id).exists()


@pytest.mark.slow
def test_sigkill_at_random_moments_then_resume_gives_the_canonical_bytes(minari_root, cards):
    card = _big_card(cards, num_episodes=16, episode_length=1500)
    reference = collect(card, progress=False).sha256
    rng = random.Random(0)
    start = time.monotonic()
    collect(card, overwrite=True, progress=False)
    duration = time.monotonic() - start + 1.0  # interpreter start-up of the subprocess
    finished = []  # shards left by each killed build, for the next one to resume from
    for round_ in range(10):
        proc = _cli("collect", card.name, "--overwrite", "--workers", "2")
        time.sleep(rng.uniform(0.0, duration))
        workers = _children(proc.pid)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        orphans = not _wait_for(lambda workers=workers: not any(_alive(w) for w in workers), 10)
        _kill(workers)
        assert not orphans, f"round {round_}: orphans {workers}"
        if dataset_dir(card.dataset_id).exists():  # a published dataset is always a whole one
            assert dataset_problem(card.dataset_id, card.num_episodes) is None, round_
        shards = dataset_dir(card.dataset_id).parent / f".{dataset_dir(card.dataset_id).name}.partial" / "shards"
        finished.append(len(list(shards.glob("*.hdf5"))) if shards.exists() else 0)
    assert any(0 < n < card.num_shards for n in finished), f"no kill landed mid-build: {finished}"
    proc = _cli("collect", card.name, "--overwrite", "--workers", "2")
    text = proc.communicate(timeout=300)[0]
    assert proc.returncode == 0, text
    assert f"sha256={reference}" in text
    assert verify(card).ok


def test_maze_dataset_truncated_or_with_a_flipped_header_gives_fail_lines(minari_root, monkeypatch):
    monkeypatch.delenv("POMDP_BENCH_CARDS", raising=False)
    card = find_card("memorymaze2d-9x9-mini-test")
    collect(card, progress=False)
    main = _data(card) / "main_data.hdf5"
    clean = main.read_bytes()
    for damage in (
        lambda b: b[: len(b) // 2],
        lambda b: b[:3] + bytes([b[3] ^ 0xFF]) + b[4:],  # superblock signature
        lambda b: b[:100] + bytes([b[100] ^ 0x5A]) + b[101:],
    ):  # the root group's header
        main.write_bytes(damage(clean))
        out = _verify_cli(card.name)
        assert out.exit_code == 1 and "FAIL checksum (build)" in out.output and "FAIL episodes" in out.output, (
            out.output
        )
        with pytest.raises(DataSourceError, match="damaged"):
            load(card.name)
