"""One number format for every table and figure: a mean and its standard error to the same decimals.

The standard error gets two significant digits and the mean as many decimals (at most
`MAX_DECIMALS`, so a numerically-zero 1.8e-16 reads 0.0000); exact values (standard error 0) show as
they are: an integer as one, anything else to three decimals.
"""

from __future__ import annotations

import math

MAX_DECIMALS = 4


def decimals(stderr: float) -> int:
    """Decimals that give `stderr` two significant digits, within [0, MAX_DECIMALS]."""
    if not stderr or not math.isfinite(stderr):
        return 3
    return max(0, min(MAX_DECIMALS, 1 - math.floor(math.log10(abs(stderr)))))


def number(value: float, places: int) -> str:
    """`value` with `places` decimals; no "-0.0"."""
    text = f"{value:.{places}f}"
    return text[1:] if text.startswith("-") and float(text) == 0 else text


def mean_se(mean: float | None, stderr: float | None) -> str:
    """ "mean ± se" in the module's format; "–" for a missing mean."""
    if mean is None or (isinstance(mean, float) and math.isnan(mean)):
        return "–"
    stderr = stderr or 0.0
    if stderr == 0:
        exact = f"{int(mean)}" if float(mean).is_integer() else number(mean, 3)
        return f"{exact} ± 0"
    places = decimals(stderr)
    return f"{number(mean, places)} ± {number(stderr, places)}"
