import json

import gymnasium
import numpy as np
import pytest

from pomdp_plan_bench.errors import AgentError, InvalidScoreConfig
from pomdp_plan_bench.scoring.harness import (
    ScoreConfig,
    format_table,
    score,
    score_to_file,
)
from pomdp_plan_bench.scoring.results import SCHEMA, load_result

WALKER = """
import numpy as np
from pomdp_plan_bench.scoring import Plan

class Walker:
    # Reads the beacon from the context, walks forward that many cells.
    def __init__(self, task, checkpoint, seed):
        self.task = task
    def plan(self, context, observation, goal):
        target = int(np.asarray(context.observations)[0, 1])
        return Plan(actions=np.ones(target, dtype=np.int64))

def make(task, checkpoint, seed):
    return Walker(task, checkpoint, seed)
"""


def _cfg(env_id, agent, **kw):
    return ScoreConfig(env_id=env_id, agent=agent, **kw)


def test_context_using_agent_reaches_every_target(fake_id, agent_module, no_cards):
    agent_module("walker_agent", WALKER)
    result = score(_cfg(fake_id, "walker_agent:make", episodes=6))
    assert result.failed == 0
    assert result.metrics["return"].mean == 1.0 and result.metrics["return"].n == 6
    assert result.episode_seeds == list(range(6))
    assert [e.seed for e in result.episodes] == list(range(6))


ISOLATION = """
import json, pathlib
import gymnasium
import numpy as np
from pomdp_plan_bench.contract import Context
from pomdp_plan_bench.scoring import Plan

LOG = pathlib.Path(__file__).with_suffix(".log")

class _Seen(list):
    def append(self, item):
        with LOG.open("a") as f:
            f.write(json.dumps({k: sorted(v) if isinstance(v, set) else v for k, v in item.items()}) + "\\n")

SEEN = _Seen()

def _leaves(value):
    if isinstance(value, Context):
        yield from _leaves(value.observations); yield from _leaves(value.actions)
    elif isinstance(value, dict):
        for v in value.values(): yield from _leaves(v)
    else:
        yield value

class Spy:
    def plan(self, context, observation, goal):
        leaves = list(_leaves(context)) + [observation, goal]
        kinds = {type(x).__name__ for x in leaves}
        writable = []
        for x in leaves:
            if isinstance(x, np.ndarray):
                try:
                    x[...] = 99
                    writable.append(True)
                except ValueError:
                    writable.append(False)
        SEEN.append({"kinds": kinds, "writable": any(writable),
                     "env_reachable": any(isinstance(x, gymnasium.Env) for x in leaves),
                     "n_args": 3})
        return Plan(actions=np.ones(int(context.observations[0, 1]), dtype=np.int64))

    def plan_privileged(self, context, observation, goal, privileged):
        SEEN.append({"privileged": True})
        raise AssertionError("a user agent must never get the privileged channel")

def make(task, checkpoint, seed):
    return Spy()
"""


def test_agent_gets_only_readonly_copies_and_no_privileged_channel(fake_id, agent_module, no_cards):
    name = agent_module("spy_agent", ISOLATION)
    result = score(_cfg(fake_id, f"{name}:make", episodes=3))
    import spy_agent

    assert result.failed == 0, [e.reason for e in result.episodes]
    seen_all = [json.loads(line) for line in spy_agent.LOG.read_text().splitlines()]
    assert len(seen_all) == 3
    for seen in seen_all:
        assert "privileged" not in seen
        assert set(seen["kinds"]) <= {"ndarray", "NoneType"}
        assert not seen["writable"] and not seen["env_reachable"]


def test_rerun_gives_identical_numbers(no_cards):
    maze = "MemoryMaze2D-9x9-v2"
    a = score(_cfg(maze, "random", episodes=8, seed=3)).to_dict()
    b = score(_cfg(maze, "random", episodes=8, seed=3)).to_dict()
    assert a["metrics"] == b["metrics"] and a["episodes"] == b["episodes"]
    c = score(_cfg(maze, "random", episodes=8, seed=4)).to_dict()
    assert c["episodes"] != a["episodes"]  # the run seed does reach the agent


@pytest.mark.parametrize("env_id", ["fake", "MemoryMaze2D-9x9-v2"])
def test_workers_give_identical_json(env_id, fake_id, no_cards):
    env_id = fake_id if env_id == "fake" else env_id
    one = score(_cfg(env_id, "random", episodes=7, workers=1)).to_dict()
    two = score(_cfg(env_id, "random", episodes=7, workers=2)).to_dict()
    assert one["metrics"] == two["metrics"]
    assert one["episodes"] == two["episodes"]


FAULTY = """
import numpy as np
from pomdp_plan_bench.scoring import Plan

class Faulty:
    def reset(self, seed):
        self.calls = getattr(self, "calls", -1) + 1
    def plan(self, context, observation, goal):
        k = self.calls
        if k == 0:
            raise RuntimeError("boom in the planner")
        if k == 1:
            return Plan(actions=np.ones((3, 2), dtype=np.int64))        # wrong shape
        if k == 2:
            return Plan(actions=np.array([1.0, np.nan]))                 # float dtype + NaN
        if k == 3:
            return np.ones(3)                                            # not a Plan
        if k == 4:
            return Plan(actions=np.array([7], dtype=np.int64))           # outside Discrete(3)
        return Plan(actions=np.ones(int(context.observations[0, 1]), dtype=np.int64))

def make(task, checkpoint, seed):
    return Faulty()
"""


def test_failing_episodes_are_recorded_with_reasons(fake_id, agent_module, no_cards):
    agent_module("faulty_agent", FAULTY)
    result = score(_cfg(fake_id, "faulty_agent:make", episodes=6))
    status = [e.status for e in result.episodes]
    assert status == ["failed"] * 5 + ["ok"]
    reasons = [e.reason for e in result.episodes]
    assert "RuntimeError" in reasons[0] and "boom in the planner" in reasons[0] and "faulty_agent:make" in reasons[0]
    assert "shape (3, 2)" in reasons[1]
    assert "dtype float64" in reasons[2]
    assert "ndarray" in reasons[3] and "Plan" in reasons[3]
    assert "outside" in reasons[4] and "7" in reasons[4]
    assert result.failed == 5
    assert all(e.metrics == {"return": 0.0} for e in result.episodes[:5])
    assert result.metrics["return"].n == 6  # failures count, with score 0
    assert result.metrics["return"].mean == pytest.approx(1 / 6)
    assert "first failure (episode 0)" in format_table(result)


def test_nan_in_a_box_action_plan_is_named(no_cards):
    from pomdp_plan_bench.scoring.harness import make_task_spec, validate_plan
    from pomdp_plan_bench.scoring.protocol import Plan

    task = make_task_spec("SMNIST-v0")
    actions = np.full((784, 1), 0.5, dtype=np.float32)
    actions[10, 0] = np.nan
    with pytest.raises(AgentError, match="plan action 10 is NaN"):
        validate_plan(Plan(actions=actions), task, "my:agent")
    with pytest.raises(AgentError, match="'my:agent'.*outside the action space"):
        validate_plan(Plan(actions=np.full((784, 1), 1.5, dtype=np.float32)), task, "my:agent")


def test_short_plan_truncates_the_episode(fake_id, agent_module, no_cards):
    agent_module(
        "short_agent",
        """
import numpy as np
from pomdp_plan_bench.scoring import Plan
def make(task, checkpoint, seed):
    class A:
        def plan(self, context, observation, goal):
            return Plan(actions=np.ones(1, dtype=np.int64))
    return A()
""",
    )
    result = score(_cfg(fake_id, "short_agent:make", episodes=3))
    assert [e.steps for e in result.episodes] == [1, 1, 1]
    assert all(e.status == "ok" for e in result.episodes)


def test_closed_loop_replans_with_growing_context(fake_id, agent_module, no_cards):
    agent_module(
        "stepper_agent",
        """
import pathlib
import numpy as np
from pomdp_plan_bench.scoring import Plan
LOG = pathlib.Path(__file__).with_suffix(".log")
def make(task, checkpoint, seed):
    class A:
        def plan(self, context, observation, goal):
            with LOG.open("a") as f:
                f.write(f"{len(context)}\\n")
            target = int(np.asarray(context.observations)[0, 1])
            return Plan(actions=np.array([1 if observation[0] < target else 0], dtype=np.int64))
    return A()
""",
    )
    result = score(_cfg(fake_id, "stepper_agent:make", episodes=2, replan_every=1))
    import stepper_agent

    assert result.metrics["return"].mean == 1.0
    lengths = [int(n) for n in stepper_agent.LOG.read_text().split()]
    first = lengths[: result.episodes[0].steps]
    assert first == list(range(3, 3 + result.episodes[0].steps))
    assert result.replan_every == 1


@pytest.mark.parametrize(
    "agent, match",
    [
        ("no_such_module_xyz:make", "does not import"),
        ("json:no_such_factory", "has no attribute"),
        ("json", "neither a reference agent"),
        ("json:dumps", "factory failed"),
    ],
)
def test_bad_agent_strings_name_the_agent(agent, match, fake_id, no_cards):
    with pytest.raises(AgentError, match=match) as info:
        score(_cfg(fake_id, agent, episodes=1))
    assert repr(agent) in str(info.value)


def test_missing_or_unloadable_checkpoint(fake_id, agent_module, tmp_path, no_cards):
    agent_module(
        "ckpt_agent",
        """
def make(task, checkpoint, seed):
    if checkpoint.read_text() != "ok":
        raise ValueError("not a checkpoint of this model")
    class A:
        def plan(self, context, observation, goal):
            raise NotImplementedError
    return A()
""",
    )
    with pytest.raises(AgentError, match="does not exist"):
        score(_cfg(fake_id, "ckpt_agent:make", checkpoint=str(tmp_path / "missing.pt"), episodes=1))
    bad = tmp_path / "bad.pt"
    bad.write_text("garbage")
    with pytest.raises(
        AgentError, match=r"'ckpt_agent:make': could not load checkpoint .*bad.pt: ValueError: not a checkpoint"
    ):
        score(_cfg(fake_id, "ckpt_agent:make", checkpoint=str(bad), episodes=1))
    with pytest.raises(AgentError, match="loads no checkpoint"):
        score(_cfg(fake_id, "random", checkpoint=str(bad), episodes=1))


def test_bad_run_settings(fake_id, no_cards):
    for kw in ({"episodes": 0}, {"workers": 0}, {"replan_every": 0}):
        with pytest.raises(InvalidScoreConfig):
            score(_cfg(fake_id, "random", **kw))


def test_json_result_schema(fake_id, agent_module, tmp_path, no_cards):
    agent_module("walker2", WALKER)
    ckpt = tmp_path / "w.ckpt"
    ckpt.write_bytes(b"weights")
    out = tmp_path / "out" / "result.json"
    score_to_file(_cfg(fake_id, "walker2:make", episodes=2, checkpoint=str(ckpt)), out)
    assert [p.name for p in out.parent.iterdir()] == ["result.json"]  # no temporary file left behind
    data = load_result(out)
    assert data["schema"] == SCHEMA
    for key, kind in {
        "env_id": str,
        "env_version": int,
        "env_kwargs": dict,
        "agent": str,
        "checkpoint_sha256": str,
        "seed": int,
        "episode_seeds": list,
        "metrics": dict,
        "episodes": list,
        "failed": int,
        "package_version": str,
        "wall_time_s": float,
        "hardware": dict,
    }.items():
        assert isinstance(data[key], kind), key
    import hashlib

    assert data["checkpoint_sha256"] == hashlib.sha256(b"weights").hexdigest()
    assert data["env_kwargs"]["split"] == "test" and data["env_kwargs"]["mode"] == "plan"
    assert set(data["metrics"]["return"]) == {"mean", "stderr", "n"}
    assert set(data["episodes"][0]) == {"index", "seed", "status", "metrics", "steps", "reason"}
    assert {"platform", "cpu_count", "torch_device"} <= set(data["hardware"])
    json.dumps(data, allow_nan=False)  # strict JSON: no NaN or inf


def test_load_result_rejects_other_json(tmp_path):
    from pomdp_plan_bench.errors import DataSourceError

    path = tmp_path / "x.json"
    path.write_text('{"a": 1}')
    with pytest.raises(DataSourceError, match="schema"):
        load_result(path)
    with pytest.raises(DataSourceError, match="does not exist"):
        load_result(tmp_path / "missing.json")


def test_scoring_env_is_the_test_split(fake_id, agent_module, no_cards):
    # The walker succeeds only if it scores on the test split's targets (train targets are all 1).
    agent_module("walker3", WALKER)
    result = score(_cfg(fake_id, "walker3:make", episodes=4))
    assert {e.steps for e in result.episodes} != {1}
    env = gymnasium.make(fake_id, split="test", mode="plan")
    _, info = env.reset(seed=0)
    assert result.episodes[0].steps == int(info["context"].observations[0, 1])


def test_the_agent_process_imports_the_factorys_module_before_it_is_asked_to_build(agent_module, tmp_path):
    """Spawned, the Python host imports the agent's module at once (torch, for a model), so the
    import overlaps the harness's preparation instead of following it; init still builds the agent."""
    import time

    from pomdp_plan_bench.scoring.agent_process import AgentClient, Limits

    marks = tmp_path / "marks"
    marks.mkdir()
    marks.chmod(0o777)  # the agent may run as another user
    agent_module(
        "preloaded_agent",
        f"""
import pathlib
pathlib.Path({str(marks / "imported")!r}).write_text("yes")

def make(task, checkpoint, seed):
    raise RuntimeError("built")
""",
    )
    client = AgentClient("preloaded_agent:make", "preloaded_agent:make", None, None, 0, Limits())
    client.spawn()
    try:
        deadline = time.monotonic() + 120
        while not (marks / "imported").exists() and time.monotonic() < deadline and client.alive:
            time.sleep(0.05)
        assert (marks / "imported").exists(), "the module was not imported before init"
    finally:
        client.kill()


def test_a_module_that_fails_to_import_early_still_fails_init_with_its_error(fake_id, agent_module, no_cards):
    agent_module("broken_at_import", "raise ImportError('the package is missing a file')\n")
    with pytest.raises(AgentError, match="does not import .*missing a file"):
        score(_cfg(fake_id, "broken_at_import:make", episodes=1))
