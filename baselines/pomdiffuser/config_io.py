"""Configs (nested frozen dataclasses) to plain dicts and back, for checkpoints and TOML/JSON files.

A dict names its config class by class name; `config_from_dict` finds it in the table of classes it is
given (every class a checkpoint may hold: `pomdiffuser.checkpoint_classes.config_classes()`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from pomdp_plan_bench.errors import InvalidModelConfig


def config_to_dict(cfg: Any) -> Any:
    """A dataclass tree -> dicts tagged with "__kind__" (the class name); tuples become lists."""
    if dataclasses.is_dataclass(cfg) and not isinstance(cfg, type):
        out = {"__kind__": type(cfg).__name__}
        for f in dataclasses.fields(cfg):
            out[f.name] = config_to_dict(getattr(cfg, f.name))
        return out
    if isinstance(cfg, (list, tuple)):
        return [config_to_dict(v) for v in cfg]
    return cfg


def config_from_dict(d: Any, classes: Mapping[str, type]) -> Any:
    """Inverse of `config_to_dict` (lists inside a dataclass become tuples); `classes`: the config classes by name."""
    if isinstance(d, dict) and "__kind__" in d:
        kind = d["__kind__"]
        if kind not in classes:
            raise InvalidModelConfig(
                f"config kind {kind!r} is unknown; known kinds: {sorted(classes)}. A registered memory's, planner's or "
                "model kind's config is known once its register_memory / register_planner / register_model_kind call "
                "has run: import its module first."
            )
        cls = classes[kind]
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names - {"__kind__"}
        if unknown:
            raise InvalidModelConfig(
                f"{kind} got unknown field(s) {sorted(unknown)}; expected some of {sorted(names)}."
            )
        kwargs = {k: config_from_dict(v, classes) for k, v in d.items() if k != "__kind__"}
        kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in kwargs.items()}
        return cls(**kwargs)
    if isinstance(d, list):
        return [config_from_dict(v, classes) for v in d]
    return d
