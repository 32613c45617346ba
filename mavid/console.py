"""Rich consoles and tables that stay legible on a narrow terminal.

`console()` is wide when output goes to a file or a pipe (unless COLUMNS says how wide).
`FitTable` is a renderable that lays itself out for the width it is printed at: every column
at its natural width when that fits; otherwise a compact borderless layout with headers
wrapped at spaces, and, if still too wide, the lowest-priority columns left out (named under
the table) instead of squeezing every cell to an ellipsis.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

from rich import box
from rich.console import Console, ConsoleOptions, RenderResult
from rich.markup import escape
from rich.table import Table
from rich.text import Text

from mavid.numfmt import LIMIT, num_text

PIPE_WIDTH = 160


def console(stderr: bool = False) -> Console:
    """A console for tables and reports: terminal width on a terminal, else COLUMNS when it
    is set (`COLUMNS=80 mavid analyze f.bin | less`), else 160 columns."""
    c = Console(stderr=stderr, highlight=False)
    if not c.is_terminal and not os.environ.get("COLUMNS", "").strip().isdigit():
        c = Console(stderr=stderr, width=PIPE_WIDTH, highlight=False)
    return c


@dataclass(frozen=True)
class Col:
    """A table column. drop: 0 = always shown; higher values are left out first when the
    terminal is too narrow. wrap: cells may wrap at spaces (else a cell keeps one line)."""

    header: str
    drop: int = 0
    wrap: bool = False
    justify: str = "left"


def plural(n: int, word: str) -> str:
    """'1 warning', '3 warnings'."""
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def num(x: float | None, digits: int = 3) -> str:
    """x to `digits` significant digits keeping trailing zeros ("1.00", "0.203", "12.5")."""
    if x is None:
        return "-"
    if x != 0 and abs(x) < 1e-12:  # a parameter at its bound, off by rounding only
        x = 0.0
    if not math.isfinite(x) or abs(x) > LIMIT:
        return num_text(x)  # "> 1e+06": an absurd magnitude says only "enormous"
    s = format(x, f"#.{digits}g")
    return s if "e" in s else s.rstrip(".")


def _lines(cell: str) -> list[str]:
    return Text.from_markup(cell).plain.split("\n")


def _widths(col: Col, cells: list[str]) -> tuple[int, int]:
    """(minimum, natural) width of a column in terminal cells."""
    lines = [ln for c in cells for ln in _lines(c)]
    natural = max([Text(ln).cell_len for ln in lines] + [Text(h).cell_len
                                                          for h in col.header.split("\n")])
    words = [w for ln in lines for w in ln.split()] if col.wrap else lines
    least = max([Text(w).cell_len for w in words] + [Text(w).cell_len
                                                      for w in col.header.split()] + [1])
    return least, max(natural, least)


class FitTable:
    """A rich renderable: a table of `rows` (markup strings, one per column) that fits the
    width it is rendered at (see the module docstring)."""

    def __init__(self, columns: Sequence[Col], rows: Sequence[Sequence[str]], *,
                 title: str | None = None, caption: str | None = None) -> None:
        self.columns = list(columns)
        self.rows = [list(r) for r in rows]
        self.title = title
        self.caption = caption

    def layout(self, width: int) -> tuple[list[int], list[int], bool]:
        """(indices of the shown columns, their widths, compact?) for a total `width`."""
        n = len(self.columns)
        wid = [_widths(c, [r[i] for r in self.rows]) for i, c in enumerate(self.columns)]
        natural = [w[1] for w in wid]
        if sum(natural) + 3 * n + 1 <= width:  # boxed, padding 1 each side
            return list(range(n)), natural, False
        shown = list(range(n))

        def need(idx: list[int]) -> int:  # compact: 2 spaces between columns
            return sum(wid[i][0] for i in idx) + 2 * (len(idx) - 1)

        for level in sorted({c.drop for c in self.columns if c.drop > 0}, reverse=True):
            if need(shown) <= width:
                break
            for i in [i for i in shown if self.columns[i].drop == level][::-1]:
                if need(shown) <= width:
                    break
                shown.remove(i)
        widths = {i: wid[i][0] for i in shown}
        spare = width - need(shown)
        # Give back what is left, most important columns first, a column only whole (a
        # header or status on one line) so that alike columns stay alike.
        for i in sorted(shown, key=lambda i: (self.columns[i].drop, i)):
            grow = natural[i] - widths[i]
            if grow <= spare:
                widths[i] += grow
                spare -= grow
        widths = [widths[i] for i in shown]
        return shown, widths, True

    def table(self, width: int) -> Table:
        shown, widths, compact = self.layout(width)
        hidden = [escape(c.header.replace("\n", " ")) for i, c in enumerate(self.columns)
                  if i not in shown]
        caption = self.caption
        if hidden:
            note = (f"not shown at {width} columns: {', '.join(hidden)} "
                    "(a wider terminal or --json has them)")
            caption = f"{caption}\n{note}" if caption else note
        kw = ({"box": box.SIMPLE_HEAD, "show_edge": False, "padding": (0, 1, 0, 0),
               "pad_edge": False} if compact else {})
        tab = Table(title=self.title, caption=caption, title_justify="left",
                    caption_justify="left", **kw)
        for i, w in zip(shown, widths, strict=True):
            c = self.columns[i]
            tab.add_column(escape(c.header), width=w, justify=c.justify, no_wrap=not c.wrap,
                           overflow="fold")
        for r in self.rows:
            tab.add_row(*[r[i] for i in shown])
        return tab

    def __rich_console__(self, console: Console, options: ConsoleOptions) -> RenderResult:
        yield self.table(options.max_width)
