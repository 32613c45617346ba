#!/usr/bin/env python3
"""List modules over MAX_MODULE lines and functions over MAX_FUNCTION lines (docstrings and
comments included), for the style rule "modules <= ~500 lines, functions <= ~80 lines".

    python .ci/sizes.py [PATH...]     # default: mavid sitl tests; exit 1 when something is over
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

MAX_MODULE = 500
MAX_FUNCTION = 80


def over(paths: list[Path]) -> list[str]:
    out = []
    for path in sorted(p for root in paths for p in
                       ([root] if root.is_file() else root.rglob("*.py"))):
        if "build" in path.parts:
            continue
        text = path.read_text(encoding="utf-8")
        n = text.count("\n")
        if n > MAX_MODULE:
            out.append(f"{path}: module {n} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                first = min([node.lineno] + [d.lineno for d in node.decorator_list])
                length = node.end_lineno - first + 1
                if length > MAX_FUNCTION:
                    out.append(f"{path}:{node.lineno}: function {node.name} {length} lines")
    return out


def main(argv: list[str]) -> int:
    paths = [Path(a) for a in argv] or [Path("mavid"), Path("sitl"), Path("tests")]
    rows = over(paths)
    for r in rows:
        print(r)
    return 1 if rows else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
