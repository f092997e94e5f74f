"""The experiment config schema stays small: its keys are counted (issue 33, "a lean POMDiffuser core")."""

import dataclasses
import typing

from pomdiffuser.training.config import DataConfig, ModelConfig, PlanConfig, TrainConfig

TABLES = {"data": DataConfig, "model": ModelConfig, "train": TrainConfig, "plan": PlanConfig}

# Issue 33 sets the target: at most 30 keys in the core config schema. The dead ablations' knobs
# are gone (58 -> 55: [data] plan_reaches_goal, [model] static_goal and inpaint_goal), and these
# are the counts now; a key added to a table must push another out. What is left to reach 30: the
# keys that say how a run is executed rather than what is trained ([train] device, torch_threads,
# num_workers, tensorboard, dist_timeout_minutes, out_dir, max_minutes, log_every,
# checkpoint_every, compile; [data] arrays, build: 12) would leave the schema for run options
# given beside it, and best-of-N plan selection ([plan] samples, select, odometry, tolerance,
# critic) would leave the core with plan_selection.py; that is 38, and the rest has to come from
# keys that no shipped config sets.
MAX_KEYS_PER_TABLE = {"data": 11, "model": 12, "train": 23, "plan": 9}
MAX_KEYS = 55
# The keys that are tables of a component's or a part's own config class; a new one would hide keys
# from the count, so it is listed here on purpose, not by accident.
SUB_TABLES = {"memory_args", "planner_args", "diffusion", "inverse_dynamics", "autoencoder", "args"}


def test_the_experiment_schema_has_at_most_its_counted_keys():
    counts = {table: len(dataclasses.fields(cls)) for table, cls in TABLES.items()}
    assert sum(counts.values()) <= MAX_KEYS, counts
    for table, count in counts.items():
        assert count <= MAX_KEYS_PER_TABLE[table], f"[{table}] has {count} keys, at most {MAX_KEYS_PER_TABLE[table]}"


def test_no_table_hides_keys_in_a_new_sub_table():
    for table, cls in TABLES.items():
        hints = typing.get_type_hints(cls)
        nested = {f.name for f in dataclasses.fields(cls) if hints[f.name] in (dict, dict | None)}
        assert nested <= SUB_TABLES, f"[{table}] has new sub-table(s) {sorted(nested - SUB_TABLES)}"
