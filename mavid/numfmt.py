"""Numbers for people: absurd magnitudes are clamped in text, never in data.

A fit % of -2.4e27 (a model whose output error dwarfs the response) or an interval end of 1e30
says nothing a reader can use beyond "enormous". Text shows such values as "< -999 %" or
"> 1e+06"; the JSON/row outputs keep the value itself (or null when it is not finite), so
machines can still sort and filter on them.
"""

from __future__ import annotations

import math

FIT_FLOOR = -999.0  # fit % below this prints as "< -999"
LIMIT = 1e6  # other magnitudes beyond this print as "> 1e+06" / "< -1e+06"


def fit_text(fit_percent: float) -> str:
    """A fit % for text: one decimal, "< -999" below FIT_FLOOR, "undefined" when not finite."""
    if not math.isfinite(fit_percent):
        return "undefined"
    return f"< {FIT_FLOOR:.0f}" if fit_percent < FIT_FLOOR else f"{fit_percent:.1f}"


def num_text(x: float, fmt: str = ".3g", limit: float = LIMIT) -> str:
    """x formatted with `fmt`, clamped to "> limit" / "< -limit" beyond +-limit."""
    if not math.isfinite(x):
        return str(x)
    if x > limit:
        return f"> {limit:g}"
    if x < -limit:
        return f"< {-limit:g}"
    return format(x, fmt)
