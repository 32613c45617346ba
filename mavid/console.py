"""Rich consoles for tables: wide enough when output goes to a file or a pipe."""

from __future__ import annotations

from rich.console import Console

PIPE_WIDTH = 160


def console(stderr: bool = False) -> Console:
    c = Console(stderr=stderr)
    if not c.is_terminal:
        c = Console(stderr=stderr, width=PIPE_WIDTH)
    return c
