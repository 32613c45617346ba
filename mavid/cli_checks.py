"""Checks of command-line values that turn a user's mistake into one clear line (MavidError,
exit 2) before any work is done, instead of a traceback after it."""

from __future__ import annotations

import os
from pathlib import Path

from mavid.errors import MavidError


def output_file(path: str | os.PathLike, flag: str) -> Path:
    """`path` as a file to (over)write for option `flag`: not a directory, in a directory
    that exists and is writable."""
    p = Path(path)
    if p.is_dir():
        raise MavidError(f"{flag} {path}: is a directory; give a file name, e.g. "
                         f"{p / ('report' + _suffix(flag))}")
    parent = p.parent
    if not parent.exists():
        raise MavidError(f"{flag} {path}: the directory {parent} does not exist "
                         f"(create it first: mkdir -p {parent})")
    if not parent.is_dir():
        raise MavidError(f"{flag} {path}: {parent} is not a directory")
    if not os.access(parent, os.W_OK):
        raise MavidError(f"{flag} {path}: no permission to write in {parent}")
    return p


def _suffix(flag: str) -> str:
    return {"--html": ".html", "--plot": ".png", "--out": ".jsonl"}.get(flag, "")


def write_file(path: str | os.PathLike, data: str | bytes, flag: str) -> None:
    """Write text (UTF-8) or bytes; an OSError becomes one line naming the file."""
    try:
        if isinstance(data, str):
            Path(path).write_text(data, encoding="utf-8")
        else:
            Path(path).write_bytes(data)
    except OSError as exc:
        raise MavidError(f"{flag} {path}: cannot write ({exc.strerror})") from None


def seed(value: int, flag: str = "--seed") -> int:
    """A random seed: numpy takes integers >= 0."""
    if value < 0:
        raise MavidError(f"{flag} {value}: must be an integer >= 0 (e.g. {flag} 0)")
    return value


def count(value: int, flag: str, least: int = 1) -> int:
    """A count of things to run (flights, trials, jobs): an integer >= least."""
    if value < least:
        raise MavidError(f"{flag} {value}: must be an integer >= {least} (e.g. {flag} {least})")
    return value
