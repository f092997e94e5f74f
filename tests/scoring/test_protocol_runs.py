"""Secret test seeds, provenance read from the checkpoint, and the bad inputs of `score`."""

from __future__ import annotations

from pathlib import Path

import gymnasium
import numpy as np
import pytest
from typer.testing import CliRunner

from pomdp_plan_bench.cli import app
from pomdp_plan_bench.errors import AgentError, DatasetCardError, InvalidScoreConfig, SplitLeak
from pomdp_plan_bench.scoring.harness import ScoreConfig, score, score_to_file

MAZE = "MemoryMaze2D-9x9-v2"
CARDS = Path(__file__).resolve().parents[2] / "datasets"


def test_secret_seeds_are_hidden_reproducible_and_held_out(no_cards, monkeypatch):
    from pomdp_plan_bench.envs.maze.splits import SPLIT_SIZES, split_map
    from pomdp_plan_bench.scoring.secret import secret_episode_seeds
    from pomdp_plan_bench.scoring.tasks import task_for

    a = score(ScoreConfig(env_id=MAZE, agent="context-oracle", episodes=6, secret_seed="s3cret")).to_dict()
    assert a["protocol"] == "secret" and a["episode_seeds"] is None
    assert {e["seed"] for e in a["episodes"]} == {-1} and "s3cret" not in str(a)
    monkeypatch.setenv("POMDP_BENCH_SECRET_SEED", "s3cret")  # the same secret from the environment
    b = score(ScoreConfig(env_id=MAZE, agent="context-oracle", episodes=6)).to_dict()
    assert b["episodes"] == a["episodes"] and b["secret_sha256"] == a["secret_sha256"]
    monkeypatch.delenv("POMDP_BENCH_SECRET_SEED")
    c = score(ScoreConfig(env_id=MAZE, agent="context-oracle", episodes=6, secret_seed="other")).to_dict()
    assert c["episodes"] != a["episodes"]
    # Every secret maze is a procedural map whose walls are no train, validation or public test map's.
    task = task_for(MAZE)
    kwargs = {"size": 9, "split": None, "mode": "plan"}
    seeds = secret_episode_seeds("s3cret", 20, task, MAZE, kwargs, public=100)
    seen = {split_map(s, 9, i).walls.tobytes() for s in ("train", "validation") for i in range(SPLIT_SIZES[s])}
    env = gymnasium.make(MAZE, **kwargs)
    for s in seeds:
        env.reset(seed=s)
        assert env.unwrapped.layout.walls.tobytes() not in seen
    assert len(set(seeds)) == 20 and min(seeds) >= 100


def test_secret_smnist_draws_other_pairs(no_cards):
    public = score(ScoreConfig(env_id="SMNIST-v0", agent="context-oracle", episodes=2))
    secret = score(ScoreConfig(env_id="SMNIST-v0", agent="context-oracle", episodes=2, secret_seed="x"))
    assert secret.env_kwargs["split"] == "test" and secret.metrics["pair_accuracy"].mean == 1.0
    assert public.protocol == "public-test" and public.episode_seeds == [0, 1]


def _mini_dataset_id() -> str:
    """The id of the maze's mini training card, as the card says (it follows the env's versions)."""
    from pomdp_plan_bench.data.cards import parse_card

    return parse_card(CARDS / "memorymaze2d-9x9-mini.toml").dataset_id


def _checkpoint(tmp_path: Path, dataset: str, legacy: bool = False) -> Path:
    torch = pytest.importorskip("torch")
    path = tmp_path / f"{dataset}{'-legacy' if legacy else ''}.pt"
    torch.save({"experiment": {"data": {"dataset": dataset}}}, path, _use_new_zipfile_serialization=not legacy)
    return path


IGNORES_CHECKPOINT = """
import numpy as np
from pomdp_plan_bench.scoring import Plan
def make(task, checkpoint, seed):
    class A:
        def plan(self, context, observation, goal):
            return Plan(actions=np.zeros(1, dtype=np.int64))
    return A()
"""


def test_the_checkpoint_names_its_training_data_and_it_is_checked(tmp_path, agent_module):
    agent_module("any_ckpt", IGNORES_CHECKPOINT)
    base = {"env_id": MAZE, "agent": "any_ckpt:make", "episodes": 1, "cards_dir": str(CARDS)}
    # Trained on the test dataset: a SplitLeak with no --dataset-id given.
    with pytest.raises(SplitLeak, match="memorymaze2d-9x9-mini-test"):
        score(ScoreConfig(**base, checkpoint=str(_checkpoint(tmp_path, "memorymaze2d-9x9-mini-test"))))
    # Trained for another env: refused unless the transfer is asked for.
    other = str(_checkpoint(tmp_path, "memorymaze2d-15x15-mini"))
    with pytest.raises(AgentError, match="MemoryMaze2D-15x15-v1, but is scored on MemoryMaze2D-9x9-v2"):
        score(ScoreConfig(**base, checkpoint=other))
    assert score(ScoreConfig(**base, checkpoint=other, allow_other_env=True)).failed == 0
    # A checkpoint of a training dataset: recorded by its dataset id.
    ok = score(ScoreConfig(**base, checkpoint=str(_checkpoint(tmp_path, "memorymaze2d-9x9-mini"))))
    assert ok.dataset_id == _mini_dataset_id()
    with pytest.raises(DatasetCardError, match="'no/such-v0' has no card"):
        score(ScoreConfig(**base, dataset_id="no/such-v0"))


def test_provenance_is_read_from_torchs_legacy_format_and_code_is_refused(tmp_path, agent_module):
    torch = pytest.importorskip("torch")
    agent_module("any_ckpt", IGNORES_CHECKPOINT)
    legacy = _checkpoint(tmp_path, "memorymaze2d-9x9-mini-test", legacy=True)
    res = CliRunner().invoke(
        app, ["score", MAZE, "--agent", "any_ckpt:make", "--checkpoint", str(legacy), "--episodes", "1"],
        env={"POMDP_BENCH_CARDS": str(CARDS)},
    )  # fmt: skip
    assert res.exit_code == 2 and "memorymaze2d-9x9-mini-test" in res.output and "Traceback" not in res.output
    ok = score(ScoreConfig(env_id=MAZE, agent="any_ckpt:make", episodes=1, cards_dir=str(CARDS),
                           checkpoint=str(_checkpoint(tmp_path, "memorymaze2d-9x9-mini", legacy=True))))  # fmt: skip
    assert ok.dataset_id == _mini_dataset_id()
    pickles_code = tmp_path / "code.pt"
    torch.save({"experiment": {"data": {"dataset": Path("memorymaze2d-9x9-mini")}}}, pickles_code)
    with pytest.raises(AgentError, match="loads only with weights_only=False"):
        score(ScoreConfig(env_id=MAZE, agent="any_ckpt:make", episodes=1, checkpoint=str(pickles_code)))


def test_episodes_beyond_the_public_test_maps_need_allow_repeat(no_cards):
    with pytest.raises(InvalidScoreConfig, match="holds 100 distinct episodes.*--allow-repeat"):
        score(ScoreConfig(env_id=MAZE, agent="random", episodes=101))
    assert len(score(ScoreConfig(env_id=MAZE, agent="random", episodes=101, allow_repeat=True)).episodes) == 101
    with pytest.raises(InvalidScoreConfig, match="holds 32"):
        score(ScoreConfig(env_id="BlindColorMatching-v0", agent="random", episodes=33))


@pytest.mark.parametrize(
    "args, match",
    [
        (["NoSuchEnv-v0", "--agent", "random"], "'NoSuchEnv-v0' is not registered"),
        (["no_such_pkg_xyz:Env-v0", "--agent", "random"], "does not import"),
        ([MAZE, "--agent", "random", "--episodes", "150"], "--allow-repeat"),
        ([MAZE, "--agent", "random", "--plan-timeout", "0"], "plan_timeout_s=0"),
        ([MAZE, "--agent", "random", "--episodes", str(10**23), "--allow-repeat"], "score 1 to"),
        ([MAZE, "--agent", "random", "--agent-memory-mb", str(10**12)], "agent_memory_mb"),
        ([MAZE, "--agent", "random", "--dataset-id", "nope-v0"], "has no card"),
    ],
)
def test_bad_score_input_is_one_line_and_exit_2(args, match, no_cards):
    res = CliRunner().invoke(app, ["score", *args, "--episodes", "2"] if "--episodes" not in args else ["score", *args])
    assert res.exit_code == 2, res.output
    assert match in res.output and "Traceback" not in res.output


def test_out_as_a_directory_is_an_error_and_leaves_nothing(tmp_path, no_cards):
    from pomdp_plan_bench.errors import DataSourceError

    folder = tmp_path / "outdir"
    folder.mkdir()
    with pytest.raises(DataSourceError, match="is a directory"):
        score_to_file(ScoreConfig(env_id=MAZE, agent="random", episodes=1), folder)
    assert list(folder.iterdir()) == [] and sorted(p.name for p in tmp_path.iterdir()) == ["no_cards", "outdir"]
    res = CliRunner().invoke(app, ["score", MAZE, "--agent", "random", "--episodes", "1", "--out", str(folder)])
    assert res.exit_code == 2 and "is a directory" in res.output


SEEDED_USER = """
import numpy as np
from pomdp_plan_bench.scoring import Plan
class A:
    def reset(self, seed):
        self.rng = np.random.default_rng(seed)
    def plan(self, context, observation, goal):
        return Plan(actions=self.rng.integers(0, 3, size=6).astype(np.int64))
def make(task, checkpoint, seed):
    return A()
"""


def test_workers_give_identical_json_for_a_user_agent(fake_id, agent_module, no_cards):
    agent_module("seeded_user", SEEDED_USER)
    one = score(ScoreConfig(env_id=fake_id, agent="seeded_user:make", episodes=6, workers=1)).to_dict()
    two = score(ScoreConfig(env_id=fake_id, agent="seeded_user:make", episodes=6, workers=2)).to_dict()
    assert one["episodes"] == two["episodes"] and one["metrics"] == two["metrics"]


def test_the_agent_declares_closed_loop(fake_id, agent_module, no_cards):
    agent_module(
        "declares_k",
        """
import numpy as np
from pomdp_plan_bench.scoring import Plan
class A:
    replan_every = 1
    def plan(self, context, observation, goal):
        target = int(np.asarray(context.observations)[0, 1])
        return Plan(actions=np.array([1 if observation[0] < target else 0], dtype=np.int64))
def make(task, checkpoint, seed):
    return A()
""",
    )
    result = score(ScoreConfig(env_id=fake_id, agent="declares_k:make", episodes=3))
    assert result.replan_every == 1 and result.metrics["return"].mean == 1.0
    assert score(ScoreConfig(env_id=fake_id, agent="declares_k:make", episodes=1, replan_every=2)).replan_every == 2


def test_the_wire_format_round_trips():
    from pomdp_plan_bench.contract import Context
    from pomdp_plan_bench.scoring import wire
    from pomdp_plan_bench.scoring.harness import make_task_spec

    spec = make_task_spec(MAZE)
    back = wire.decode_task(wire.encode_task(spec))
    assert back.observation_space == spec.observation_space and back.action_space == spec.action_space
    assert (back.horizon, back.has_goal, back.family, back.env_kwargs) == (spec.horizon, True, "maze", {"size": 9})
    ctx = Context(observations={"view": np.arange(54, dtype=np.uint8).reshape(2, 3, 3, 3)}, actions=np.array([1, 2]))
    msg = wire.loads(wire.dumps(wire.encode_request(ctx, {"view": np.zeros((3, 3, 3), np.uint8)}, None)))
    c, o, g = wire.decode_request(msg)
    assert np.array_equal(c.observations["view"], ctx.observations["view"]) and g is None
    with pytest.raises(wire.WireError, match="cannot hold"):
        wire.decode({"__ndarray__": "AAAA", "dtype": "<f8", "shape": [4]})
    with pytest.raises(wire.WireError, match="not bool, int"):
        wire.decode({"__ndarray__": "", "dtype": "|O", "shape": [0]})


BARE_AGENT = r"""
# An agent that speaks the documented protocol with the standard library only (no pomdp_plan_bench,
# no numpy): what an agent in another language would do. It walks forward as far as the beacon says.
import base64, json, struct, sys

def array(values):
    return {"__ndarray__": base64.b64encode(struct.pack("<%dq" % len(values), *values)).decode(),
            "dtype": "<i8", "shape": [len(values)]}

for line in sys.stdin:
    msg = json.loads(line)
    if msg["type"] == "init":
        assert msg["task"]["action_space"] == {"type": "Discrete", "n": 3, "start": 0}
        reply = {"type": "ready"}
    elif msg["type"] == "reset":
        reply = {"type": "ok"}
    elif msg["type"] == "plan":
        obs = msg["context"]["observations"]
        raw = base64.b64decode(obs["__ndarray__"])
        target = int(struct.unpack("<%df" % (len(raw) // 4), raw)[1])  # context step 0: (position, beacon)
        reply = {"type": "plan", "actions": array([1] * target), "observations": None}
    else:
        break
    reply["id"] = msg["id"]  # every reply repeats the id of its request
    sys.stdout.write(json.dumps(reply) + "\n")
    sys.stdout.flush()
"""


def test_an_agent_command_that_speaks_the_protocol_without_the_package(fake_id, tmp_path, no_cards):
    import sys

    script = tmp_path / "bare_agent.py"
    script.write_text(BARE_AGENT)
    result = score(ScoreConfig(env_id=fake_id, agent="bare", episodes=4, agent_command=(sys.executable, str(script))))
    assert result.failed == 0 and result.metrics["return"].mean == 1.0


CONTEXT_ECHO = """
import numpy as np
from pomdp_plan_bench.scoring import Plan
class A:
    replan_every = 1
    def reset(self, seed):
        self.seen = []
    def plan(self, context, observation, goal):
        # acts on the whole context: a step played earlier in the episode changes the next action
        self.seen.append(len(context))
        obs = np.asarray(context.observations)
        action = int(obs[:, 0].sum() + np.asarray(context.actions).sum() + len(self.seen)) % 3
        return Plan(actions=np.array([action], dtype=np.int64))
def make(task, checkpoint, seed):
    return A()
"""


def test_closed_loop_contexts_reach_the_agent_whole_though_only_new_steps_are_sent(fake_id, agent_module, no_cards):
    agent_module("context_echo", CONTEXT_ECHO)
    config = ScoreConfig(env_id=fake_id, agent="context_echo:make", episodes=4)
    isolated = score(config).to_dict()
    in_process = score(ScoreConfig(**{**config.__dict__, "isolate": False})).to_dict()
    assert isolated["episodes"] == in_process["episodes"] and isolated["failed"] == 0
    assert sum(e["steps"] for e in isolated["episodes"]) > 8  # several plans an episode


def test_a_closed_loop_request_carries_only_the_steps_since_the_last_one(fake_id, tmp_path, no_cards):
    import json
    import sys

    log = tmp_path / "requests.jsonl"
    script = tmp_path / "logging_agent.py"
    script.write_text(
        BARE_AGENT.replace("for line in sys.stdin:", f"LOG = open({str(log)!r}, 'a')\nfor line in sys.stdin:")
        .replace(
            'elif msg["type"] == "plan":\n',
            'elif msg["type"] == "plan":\n'
            '        LOG.write(json.dumps([msg["context_from"], msg["context"]["actions"]["shape"][0]]) + "\\n")\n'
            "        LOG.flush()\n",
        )
        .replace("array([1] * target)", "array([1])")
    )
    result = score(
        ScoreConfig(
            env_id=fake_id, agent="bare", episodes=2, replan_every=1, agent_command=(sys.executable, str(script))
        )
    )
    assert result.failed == 0
    requests = [json.loads(line) for line in log.read_text().splitlines()]
    # each episode: the whole burn-in first, then one new step a request, counted from what was sent
    held = 0
    for start, sent in requests:
        assert start in (0, held) and (start == 0 or sent == 1), requests
        held = start + sent
    assert sum(start == 0 for start, _ in requests) == 2 and len(requests) > 2


def test_a_context_from_the_agent_does_not_hold_is_refused():
    from pomdp_plan_bench.contract import Context
    from pomdp_plan_bench.scoring import wire

    two = Context(observations={"v": np.arange(6, dtype=np.float32).reshape(2, 3)}, actions=np.array([1, 2]))
    held = wire.context_steps(two, 0)
    first = Context(observations={"v": held.observations["v"][:1]}, actions=held.actions[:1])
    second = wire.loads(wire.dumps(wire.encode_request(two, None, None, context_from=1)))
    assert second["context"]["actions"]["shape"] == [1]  # step 1 alone travels
    joined, _, _ = wire.decode_request(second, first)
    assert joined == two
    with pytest.raises(wire.WireError, match="from 1, but the agent holds 0"):
        wire.decode_request(second, None)
    with pytest.raises(wire.WireError, match="other keys"):
        wire.decode_request(second, Context(observations={"w": np.zeros((1, 3))}, actions=np.array([1])))
    with pytest.raises(wire.WireError, match="non-negative int"):
        wire.decode_request({**second, "context_from": -1}, None)


def test_two_workers_start_two_agents_the_warm_one_playing_the_first_chunk(fake_id, agent_module, no_cards, tmp_path):
    import os

    log = tmp_path / "builds.txt"
    # the seeded agent, its factory logging the process that builds it
    counted = SEEDED_USER.replace(
        "def make(task, checkpoint, seed):\n",
        f"def make(task, checkpoint, seed):\n    import os\n    open({str(log)!r}, 'a').write(f'{{os.getpid()}}\\n')\n",
    )
    agent_module("counted", counted)
    one = score(ScoreConfig(env_id=fake_id, agent="counted:make", episodes=6, workers=1)).to_dict()
    log.unlink()
    two = score(ScoreConfig(env_id=fake_id, agent="counted:make", episodes=6, workers=2)).to_dict()
    builds = log.read_text().split()
    assert len(builds) == len(set(builds)) == 2 and str(os.getpid()) not in builds
    assert one["episodes"] == two["episodes"] and two["failed"] == 0
