import json
import os
import sys

import gymnasium as gym
import minari
import numpy as np
import pytest

import pomdp_plan_bench.data.collector as collect_mod
from pomdp_plan_bench.data import collect, dataset_dir, episode_seeds, find_card, load, load_stats
from pomdp_plan_bench.data.collector import build_shard, collection_spec
from pomdp_plan_bench.data.episodes import rollout
from pomdp_plan_bench.errors import DatasetExistsError, ExecutorError, InvalidDataArgument
from pomdp_plan_bench.experts.base import make_expert


def test_build_and_load_with_minari(minari_root, cards):
    card = find_card("fake-train")
    result = collect(card, progress=False)
    assert (result.num_episodes, result.shards_built, result.matches_card) == (10, 4, None)
    ds = minari.load_dataset(card.dataset_id)
    assert ds.total_episodes == 10 and ds.total_steps == result.num_steps == 400
    assert card.dataset_id in minari.list_local_datasets()
    # Each episode equals stepping the env with its expert from the episode's seed.
    env = gym.make(collection_spec(card))
    for episode in ds.iterate_episodes([0, 7]):
        ref = rollout(env, make_expert(env), card.episode_seed(episode.id), card.episode_length)
        np.testing.assert_array_equal(episode.observations["view"], ref.observations["view"])
        np.testing.assert_array_equal(episode.actions, ref.actions)
        np.testing.assert_array_equal(episode.rewards, ref.rewards)
        np.testing.assert_array_equal(episode.infos["state"]["layout_id"], ref.state["layout_id"])
        assert len(episode.infos["state"]["pos"]) == len(episode.actions) + 1
    assert list(ds.episode_indices) == list(range(10))
    seeds = [m["seed"] for m in ds.storage.get_episode_metadata(range(10))]
    assert seeds == [card.episode_seed(i) for i in range(10)]
    meta = ds.storage.metadata
    assert meta["algorithm_name"] and meta["code_permalink"] and meta["author"]
    eval_env = ds.recover_environment(eval_env=True)
    assert eval_env.spec.kwargs["split"] == "test" and "mode" not in eval_env.spec.kwargs
    assert ds.recover_environment().spec.kwargs["mode"] == "explore"
    stats = load_stats("fake-train")
    assert stats.obs_mean.shape == (7,) and stats.action_frequency.sum() == pytest.approx(1.0)
    # The stats are those of the data: the mean of the flat observations (goal first, then view).
    obs = np.concatenate(
        [
            np.concatenate([e.observations["goal"], e.observations["view"].reshape(-1, 6)], 1)
            for e in ds.iterate_episodes()
        ]
    )
    np.testing.assert_allclose(stats.obs_mean, obs.mean(0), rtol=1e-5)
    np.testing.assert_allclose(stats.obs_std, obs.std(0), rtol=1e-4, atol=1e-6)


@pytest.mark.filterwarnings("ignore::UserWarning:minari")  # the reference dataset has no env spec, on purpose
def test_compressed_layout_matches_minari_writer(minari_root, cards):
    """Our h5py writer and minari.create_dataset_from_buffers give the same episodes to Minari's reader."""
    card = find_card("fake-test")
    collect(card, progress=False)
    ours = minari.load_dataset(card.dataset_id)
    buffers = []
    for e in ours.iterate_episodes():
        buffers.append(
            minari.data_collector.EpisodeBuffer(
                id=None,
                seed=int(e.id),
                observations=e.observations,
                actions=e.actions,
                rewards=e.rewards,
                terminations=e.terminations,
                truncations=e.truncations,
                infos=e.infos,
            )
        )
    theirs = minari.create_dataset_from_buffers(
        "pomdp-plan-bench-test/fakecorridor/reference-v0",
        buffers,
        observation_space=ours.observation_space,
        action_space=ours.action_space,
        algorithm_name="x",
        author="x",
        author_email="x",
        code_permalink="x",
        description="x",
    )
    for a, b in zip(ours.iterate_episodes(), theirs.iterate_episodes()):
        for key in ("view", "goal"):
            assert a.observations[key].dtype == b.observations[key].dtype
            np.testing.assert_array_equal(a.observations[key], b.observations[key])
        np.testing.assert_array_equal(a.actions, b.actions)
        np.testing.assert_array_equal(a.terminations, b.terminations)
        np.testing.assert_array_equal(a.truncations, b.truncations)
        np.testing.assert_array_equal(a.infos["state"]["goal"], b.infos["state"]["goal"])
    # A Minari dataset written by another tool loads through data.load too (it has no checksums of ours).
    assert load("pomdp-plan-bench-test/fakecorridor/reference-v0").total_episodes == 3


def test_byte_identical_for_any_number_of_workers(minari_root, cards):
    card = find_card("fake-train")
    one = collect(card, workers=1, progress=False)
    two = collect(card, workers=2, overwrite=True, progress=False)
    three = collect(card, workers=3, overwrite=True, progress=False)
    assert one.sha256 == two.sha256 == three.sha256 and one.size_bytes == two.size_bytes


def test_refuses_existing_id_without_overwrite(minari_root, cards):
    card = find_card("fake-test")
    first = collect(card, progress=False)
    with pytest.raises(DatasetExistsError, match="--overwrite"):
        collect(card, progress=False)
    assert collect(card, overwrite=True, progress=False).sha256 == first.sha256


def test_resume_after_interruption(minari_root, cards, monkeypatch):
    card = find_card("fake-train")
    reference = collect(card, progress=False).sha256
    calls = []
    real = build_shard

    def dies_on_third_shard(*args, **kwargs):
        if len(calls) == 2:
            raise KeyboardInterrupt  # as Ctrl-C would, in the middle of the build
        calls.append(args[2])
        return real(*args, **kwargs)

    monkeypatch.setattr(collect_mod, "build_shard", dies_on_third_shard)
    with pytest.raises(KeyboardInterrupt):
        collect(card, overwrite=True, progress=False)
    # The old dataset is still whole; the interrupted one does not exist anywhere Minari looks.
    assert minari.load_dataset(card.dataset_id).total_episodes == 10
    partial = dataset_dir(card.dataset_id).parent / ".expert-train-v0.partial"
    assert sorted(p.name for p in (partial / "shards").iterdir()) == ["shard-00000.hdf5", "shard-00001.hdf5"]
    (partial / "shards" / "shard-00002.hdf5.tmp").write_bytes(b"half a shard, as a kill leaves it")
    monkeypatch.setattr(collect_mod, "build_shard", real)
    resumed = collect(card, overwrite=True, progress=False)
    assert (resumed.shards_reused, resumed.shards_built, resumed.sha256) == (2, 2, reference)
    assert not partial.exists()


def test_interrupted_first_build_leaves_no_dataset(minari_root, cards, monkeypatch):
    card = find_card("fake-train")

    def dies(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(collect_mod, "build_shard", dies)
    with pytest.raises(KeyboardInterrupt):
        collect(card, progress=False)
    assert not dataset_dir(card.dataset_id).exists()
    assert card.dataset_id not in minari.list_local_datasets()


def test_stale_shards_of_another_card_are_discarded(minari_root, cards, monkeypatch):
    card = find_card("fake-train")
    partial = dataset_dir(card.dataset_id).parent / ".expert-train-v0.partial"
    (partial / "shards").mkdir(parents=True)
    (partial / "build.json").write_text(json.dumps({"card": "another"}))
    (partial / "shards" / "shard-00000.hdf5").write_bytes(b"junk")
    result = collect(card, progress=False)
    assert result.shards_built == 4 and minari.load_dataset(card.dataset_id).total_episodes == 10


def test_update_card_then_rebuild_matches(minari_root, cards):
    card = find_card("fake-test")
    collect(card, progress=False, update_card=True)
    card = find_card("fake-test")
    assert card.sha256
    assert collect(card, overwrite=True, progress=False).matches_card is True


def test_cli_collect_and_verify(minari_root, cards):
    from typer.testing import CliRunner

    from pomdp_plan_bench.cli import app

    runner = CliRunner()
    out = runner.invoke(app, ["collect", "fake-test"])
    assert out.exit_code == 0, out.output
    assert "episodes=3" in out.output and "sha256=" in out.output and "\r" not in out.output
    out = runner.invoke(app, ["collect", "fake-test"])
    assert out.exit_code == 2 and "--overwrite" in out.output and "Traceback" not in out.output
    out = runner.invoke(app, ["datasets", "verify", "fake-test"])
    assert out.exit_code == 0, out.output
    card = find_card("fake-test")
    card.path.write_text(card.path.read_text().replace('sha256 = ""', f'sha256 = "{"0" * 64}"'))
    out = runner.invoke(app, ["collect", "fake-test", "--overwrite"])
    assert out.exit_code == 1 and "DIFFERS-FROM-CARD" in out.output and "--update-card" in out.output
    out = runner.invoke(app, ["datasets", "verify", "fake-test"])
    assert out.exit_code == 1 and "FAIL checksum (card)" in out.output
    out = runner.invoke(app, ["datasets", "list"])
    assert "fake-test" in out.output and "built" in out.output
    out = runner.invoke(app, ["datasets", "show", "fake-train"])
    assert "num_episodes = 10" in out.output and "built = no" in out.output
    out = runner.invoke(app, ["datasets", "show", "nope"])
    assert out.exit_code == 2 and "no dataset card named" in out.output


def test_ray_executor_same_bytes(minari_root, cards, tmp_path):
    ray = pytest.importorskip("ray")
    card = find_card("fake-test")
    reference = collect(card, progress=False).sha256
    here = os.path.dirname(__file__)
    ray.init(
        num_cpus=1,
        include_dashboard=False,
        log_to_driver=False,
        _node_ip_address="127.0.0.1",
        runtime_env={"env_vars": {"PYTHONPATH": here + os.pathsep + os.environ.get("PYTHONPATH", "")}},
    )
    try:
        result = collect(card, overwrite=True, executor="ray", progress=False)
    finally:
        ray.shutdown()
    assert result.sha256 == reference


def test_collect_on_ray_without_ray_is_an_executor_error(minari_root, cards, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(
        ExecutorError, match=r'needs Ray, .* install it with pip install ray \(in the clone: pip install "\.\[ray\]"\)'
    ):
        collect(find_card("fake-test"), executor="ray", progress=False)
    assert not minari_root.exists() or not any(minari_root.rglob("*.hdf5"))  # it failed before any work


def test_collect_on_ray_at_an_address_nobody_answers_fails_in_one_line(minari_root, cards):
    pytest.importorskip("ray")
    with pytest.raises(ExecutorError, match=r"no Ray cluster answers at --address 127\.0\.0\.1:1 "):
        collect(find_card("fake-test"), executor="ray", address="127.0.0.1:1", progress=False)


def test_minari_show_says_the_dataset_is_built_locally_and_how(minari_root, cards):
    from minari.cli import app as minari_app
    from typer.testing import CliRunner

    card = find_card("fake-test")
    collect(card, progress=False)
    # Minari prints its "Download: minari download ID" row whatever the metadata says; the description above it corrects it.
    out = CliRunner().invoke(minari_app, ["show", card.dataset_id], env={"COLUMNS": "300"})
    assert out.exit_code == 0, out.output
    assert "fake corridor, for tests" in out.output  # the card's own description first
    assert "Built locally, not downloadable: pomdp-bench collect fake-test builds it" in out.output
    assert out.output.index("not downloadable") < out.output.index("minari download")


def test_episode_seeds_are_the_cards_and_replay_an_episode(minari_root, cards):
    card = find_card("fake-test")
    collect(card, progress=False)
    ds = load("fake-test")
    assert episode_seeds(ds) == [card.episode_seed(i) for i in range(3)]
    env = ds.recover_environment()
    episode = next(ds.iterate_episodes([2]))
    obs, _ = env.reset(seed=episode_seeds(ds, [2])[0])
    views = [obs["view"]]
    for action in episode.actions:
        obs, *_ = env.step(int(action))
        views.append(obs["view"])
    np.testing.assert_array_equal(np.stack(views), episode.observations["view"])
    with pytest.raises(InvalidDataArgument, match=r"episodes \[3, -1\] are not episode indices of .* 0\.\.2"):
        episode_seeds(ds, [0, 3, -1])
