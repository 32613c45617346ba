"""The paper's three-column text trials: time [s], output y, input u (Fig. 3).

Whitespace- or comma-separated, an optional header line, '#' comments. Errors name the file
and line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mavid.errors import LogFormatError


@dataclass
class Trial:
    """One trial: t [s] (uniform step), y (response), u (operator input)."""

    path: str
    t: np.ndarray
    y: np.ndarray
    u: np.ndarray


def _fields(line: str) -> list[str]:
    return line.replace(",", " ").replace(";", " ").split()


def read_trial(path: str | Path) -> Trial:
    """Parse a trial file; raises LogFormatError naming the file and line on malformed input."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except UnicodeDecodeError:
        raise LogFormatError(f"{path}: not a text trial file (binary content)") from None
    except OSError as exc:
        raise LogFormatError(f"{path}: cannot read ({exc.strerror})") from None
    rows: list[tuple[float, float, float]] = []
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = _fields(line)
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            if not rows and not any(_is_number(p) for p in parts):
                continue  # header line
            raise LogFormatError(f"{path}:{lineno}: expected three numbers (time, y, u), "
                                 f"got {raw.strip()!r}") from None
        if len(vals) != 3:
            raise LogFormatError(f"{path}:{lineno}: expected 3 columns (time, y, u), "
                                 f"got {len(vals)}")
        if not all(math.isfinite(v) for v in vals):
            raise LogFormatError(f"{path}:{lineno}: NaN or infinite value")
        rows.append((vals[0], vals[1], vals[2]))
    if len(rows) < 3:
        raise LogFormatError(f"{path}: only {len(rows)} data rows (a trial needs many samples)")
    a = np.asarray(rows)
    t = a[:, 0]
    d = np.diff(t)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0))
        raise LogFormatError(f"{path}: time is not increasing at data row {i + 2} "
                             f"({t[i]:.6g} then {t[i + 1]:.6g} s)")
    return Trial(str(path), t, a[:, 1], a[:, 2])


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def write_trial(path: str | Path, t: np.ndarray, y: np.ndarray, u: np.ndarray) -> None:
    """Write a trial in the paper's layout (time, y, u; 17 significant digits)."""
    with open(path, "w", encoding="utf-8") as fh:
        for row in zip(t, y, u, strict=True):
            fh.write("{:.17g}\t{:.17g}\t{:.17g}\n".format(*row))


def looks_like_trial(head: bytes) -> bool:
    """Content sniffing: printable text whose first data line has three numbers."""
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        return False
    for line in text.splitlines()[:5]:
        parts = _fields(line.split("#", 1)[0])
        if len(parts) == 3 and all(_is_number(p) for p in parts):
            return True
    return False
