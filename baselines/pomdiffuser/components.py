"""The parts a POMDiffuser is composed of, each declared once: its memory encoders and its planners.

A `Component` is the name a TOML config gives it (`[model] memory = "ssm"`), its frozen config
dataclass (the keys of `[model.memory_args]`) and its module class. Everything else reads these two
tables: `build_memory` / `build_planner`, the `[model]` validation, `training/build.py` and
checkpoint loading (a checkpoint stores its configs by class name). A memory of the suite is its
module plus one line in `MEMORIES` below; one of your own package is one call,
`register_memory("foo", FooMemoryConfig, FooMemory)`, made before the config naming it is read.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, is_dataclass
from typing import Any, Generic, Protocol, TypeAlias, TypeVar

from torch import nn

from pomdiffuser.layers import ActionSpec
from pomdiffuser.memory.base import Memory
from pomdiffuser.memory.gru import GRUMemory, GRUMemoryConfig
from pomdiffuser.memory.ssm import SSMMemory, SSMMemoryConfig
from pomdiffuser.memory.transformer import TransformerMemory, TransformerMemoryConfig
from pomdiffuser.planner.denoiser import TransformerDenoiser, TransformerDenoiserConfig
from pomdiffuser.planner.unet1d import UNet1D, UNet1DConfig
from pomdp_plan_bench.errors import InvalidModelConfig

# A memory's (planner's) config: an instance of a config class in MEMORIES (PLANNERS). The set is
# open, so that a registered memory's config is one too: the table checks it, not the type.
MemoryConfig: TypeAlias = Any
PlannerConfig: TypeAlias = Any

M = TypeVar("M", bound=nn.Module)


@dataclass(frozen=True)
class Component(Generic[M]):
    """One memory encoder or planner: its TOML name, its config dataclass and its module class."""

    name: str  # the value of `[model] memory` (or `planner`)
    config: type  # a frozen dataclass; `[model.memory_args]` (or `planner_args`) holds its fields
    # a memory is built as module(obs_dim, action, config), a planner as module(plan_dim, memory_dim, config)
    module: Callable[[int, Any, Any], M]


class Named(Protocol):
    """A record with a TOML name (a `Component`, a `ModelKind`)."""

    @property
    def name(self) -> str: ...


T = TypeVar("T", bound=Named)


class NamedTable(Mapping[str, T]):
    """Items that have a `name`, by name, in the order they were registered; `kind` names them in errors.

    A subclass refuses what it cannot take in `check(item, held)` (`held`: the item of that name
    already in the table, or None); registering an item equal to the one held is a no-op.
    """

    def __init__(self, kind: str, items: Iterable[T]) -> None:
        self.kind = kind
        self._by_name: dict[str, T] = {}
        for item in items:
            self.register(item)

    def __getitem__(self, name: str) -> T:
        return self._by_name[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._by_name)

    def __len__(self) -> int:
        return len(self._by_name)

    def check(self, item: T, held: T | None) -> None:
        """Raise InvalidModelConfig where `item` cannot join the table."""

    def register(self, item: T) -> T:
        """Add an item, once `check` has passed it."""
        self.check(item, self._by_name.get(item.name))
        self._by_name[item.name] = item
        return item

    def unregister(self, name: str) -> None:
        """Remove the item `name` (a test's or a notebook's own registration)."""
        self._by_name.pop(name, None)

    def named(self, name: str) -> T:
        """The item a TOML config names; InvalidModelConfig listing the known names otherwise."""
        if name not in self._by_name:
            raise InvalidModelConfig(f"unknown {self.kind} {name!r}; expected one of {tuple(self._by_name)}.")
        return self._by_name[name]


class ComponentTable(NamedTable[Component[M]]):
    """The components of one kind (memory or planner) by TOML name, in the order they were declared."""

    def check(self, component: Component[M], held: Component[M] | None) -> None:
        """A component needs a dataclass config, a free name and a config class name no other has."""
        if not (isinstance(component.config, type) and is_dataclass(component.config)):
            raise InvalidModelConfig(
                f"the {self.kind} {component.name!r} needs a dataclass as its config, got {component.config!r}."
            )
        if held is not None and held != component:
            raise InvalidModelConfig(
                f"the {self.kind} name {component.name!r} is taken by {held.module.__name__} "
                f"({held.config.__name__}); register {component.module.__name__} under another name."
            )
        for other in self._by_name.values():
            if other.name != component.name and other.config.__name__ == component.config.__name__:
                raise InvalidModelConfig(
                    f"the {self.kind} {other.name!r} already has a config class named {other.config.__name__}; "
                    "checkpoints store configs by class name, so give each component's config its own name."
                )

    def for_config(self, config: object) -> Component[M]:
        """The component whose config class `config` is an instance of."""
        for component in self._by_name.values():
            if type(config) is component.config:
                return component
        for component in self._by_name.values():
            if isinstance(config, component.config):
                return component
        known = ", ".join(f"{c.config.__name__} ({c.name!r})" for c in self._by_name.values())
        raise InvalidModelConfig(
            f"unknown {self.kind} config {config!r}; expected one of {known}, or a config registered "
            f"with register_{self.kind}(name, config, module)."
        )

    def config_classes(self) -> tuple[type, ...]:
        """The config class of every component."""
        return tuple(c.config for c in self._by_name.values())


MEMORIES: ComponentTable[Memory] = ComponentTable(
    "memory",
    [
        Component("ssm", SSMMemoryConfig, SSMMemory),
        Component("gru", GRUMemoryConfig, GRUMemory),
        Component("transformer", TransformerMemoryConfig, TransformerMemory),
    ],
)

PLANNERS: ComponentTable[nn.Module] = ComponentTable(
    "planner",
    [
        Component("transformer", TransformerDenoiserConfig, TransformerDenoiser),
        Component("unet", UNet1DConfig, UNet1D),
    ],
)


def register_memory(name: str, config: type, module: Callable[[int, ActionSpec, Any], Memory]) -> Component[Memory]:
    """Make `[model] memory = name` build `module(obs_dim, action, config(**memory_args))`, a `Memory`."""
    return MEMORIES.register(Component(name, config, module))


def register_planner(name: str, config: type, module: Callable[[int, int, Any], nn.Module]) -> Component[nn.Module]:
    """Make `[model] planner = name` build `module(plan_dim, memory_dim, config(**planner_args))`."""
    return PLANNERS.register(Component(name, config, module))
