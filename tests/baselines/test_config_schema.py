"""The experiment config schema stays small: its keys are counted (issue 33, "a lean POMDiffuser core")."""

import dataclasses
import typing

from pomdiffuser.selection_config import SelectionConfig
from pomdiffuser.training.config import DataConfig, ModelConfig, PlanConfig, TrainConfig

TABLES = {"data": DataConfig, "model": ModelConfig, "train": TrainConfig, "plan": PlanConfig}

# Issue 33's target: at most 30 keys in the core config schema, and these are the counts now; a key
# added to a table must push another out. How a run is executed ([run], training/run_options.py)
# is not part of the schema, nor is best-of-N selection's own table ([plan.selection]).
MAX_KEYS_PER_TABLE = {"data": 8, "model": 9, "train": 7, "plan": 5}
MAX_KEYS = 30
# The keys that are tables of a component's or a part's own config class; a new one would hide keys
# from the count, so it is listed here on purpose, not by accident.
SUB_TABLES = {"memory_args", "planner_args", "diffusion", "inverse_dynamics", "autoencoder", "args", "selection"}
SUB_TABLE_TYPES = (dict, dict | None, SelectionConfig | None)


def test_the_experiment_schema_has_at_most_its_counted_keys():
    counts = {table: len(dataclasses.fields(cls)) for table, cls in TABLES.items()}
    assert sum(counts.values()) <= MAX_KEYS, counts
    for table, count in counts.items():
        assert count <= MAX_KEYS_PER_TABLE[table], f"[{table}] has {count} keys, at most {MAX_KEYS_PER_TABLE[table]}"


def test_no_table_hides_keys_in_a_new_sub_table():
    for table, cls in TABLES.items():
        hints = typing.get_type_hints(cls)
        nested = {
            f.name
            for f in dataclasses.fields(cls)
            if hints[f.name] in SUB_TABLE_TYPES or dataclasses.is_dataclass(hints[f.name])
        }
        assert nested <= SUB_TABLES, f"[{table}] has new sub-table(s) {sorted(nested - SUB_TABLES)}"
