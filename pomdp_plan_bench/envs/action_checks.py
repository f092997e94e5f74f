"""The check of a continuous action in `step`: real numbers, of the action's shape, finite, within bounds.

An env with a Box action space declares its action once as a `RealAction` and checks each action
with it: `value` for an action of one value (SMNIST), `array` for a vector (BlindColorMatching).
A bad action raises the same `InvalidAction`, worded the same way, in every family. numpy alone
would accept too much: it parses "0.5", drops an imaginary part and reads True as 1.0, so only
ints and floats pass.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pomdp_plan_bench.errors import InvalidAction

_REAL_KINDS = "fiu"  # numpy dtype kinds: float, signed and unsigned int


@dataclass(frozen=True)
class RealAction:
    """What an env's actions are; its methods return a checked action or raise InvalidAction.

    The bounds are checked after the cast to `dtype`, as the env reads the action. A number is
    taken where `shape` holds one value.
    """

    env: str  # the env's name, first in every message
    shape: tuple[int, ...]
    dtype: type[np.floating]
    low: float
    high: float
    expected: str  # what an action is, e.g. "a float array of shape (8,)"
    hint: str  # how to bring an action within the bounds, e.g. "clip it with np.clip(a, -1, 1)"

    def value(self, action: Any) -> float:
        """A one-value action (a number, or an array of shape (1,)) as a Python float rounded to `dtype`."""
        # SMNIST steps some 400 000 times a second: the usual actions skip numpy's array checks.
        if type(action) is float:
            value = float(self.dtype(action))
        elif type(action) is np.ndarray and action.shape == (1,) and action.dtype.type is self.dtype:
            value = action.item()  # already `dtype`: exact, and 8x cheaper than a cast of the scalar
        elif type(action) is np.ndarray and action.shape == (1,) and action.dtype.kind in _REAL_KINDS:
            value = float(self.dtype(action[0]))
        else:
            value = float(self._as_array(action).flat[0])
        if not self.low <= value <= self.high:  # also False for NaN
            raise self._outside(np.array([value]))
        return value

    def array(self, action: Any) -> np.ndarray:
        """The action as a new `dtype` array of `shape` (the env may keep it; the caller may reuse its own)."""
        if type(action) is np.ndarray and action.shape == self.shape and action.dtype.kind in _REAL_KINDS:
            a = action.astype(self.dtype)
        else:
            a = self._as_array(action)
        low, high = self.low, self.high
        for v in a.ravel().tolist():  # a Python loop: numpy's checks cost more on a few values
            if not low <= v <= high:  # also True where an entry is NaN
                raise self._outside(a)
        return a

    def _as_array(self, action: Any) -> np.ndarray:
        try:
            raw = np.asarray(action)
        except (TypeError, ValueError) as e:  # ragged nested sequences
            raise InvalidAction(
                f"{self.env}: action {_one_line(action)} is not a number or an array of numbers; expected {self.expected}."
            ) from e
        if raw.dtype.kind not in _REAL_KINDS:
            raise InvalidAction(
                f"{self.env}: action {_one_line(raw)} is not made of real numbers (dtype {raw.dtype}; strings, bools and "
                f"complex numbers are refused); expected {self.expected}."
            )
        if raw.shape != self.shape and not (raw.ndim == 0 and int(np.prod(self.shape)) == 1):
            raise InvalidAction(f"{self.env}: action of shape {raw.shape}; expected {self.expected}.")
        return np.array(raw, dtype=self.dtype).reshape(self.shape)

    def _outside(self, a: np.ndarray) -> InvalidAction:
        shown = a.flat[0].item() if a.size == 1 else np.round(a, 4).tolist()
        if not np.isfinite(a).all():
            return InvalidAction(f"{self.env}: action {shown} has NaN or inf entries; every entry must be finite.")
        return InvalidAction(
            f"{self.env}: action {shown} has entries outside [{self.low:g}, {self.high:g}]; {self.hint}."
        )


def _one_line(x: Any, limit: int = 160) -> str:
    """repr(x) on one line (numpy wraps long arrays), cut at `limit` characters."""
    text = " ".join(repr(x.tolist() if isinstance(x, np.ndarray) else x).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."
