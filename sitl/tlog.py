"""Recordings: the .tlog (written by mavid.logs.tlog_write.TlogWriter, re-exported here) and
its ground truth beside it (FILE.tlog.truth.json)."""

from __future__ import annotations

import json
from pathlib import Path

from mavid.logs.tlog_write import TlogWriter

__all__ = ["TlogWriter", "truth_path", "write_truth"]


def truth_path(tlog: str | Path) -> Path:
    """Where the ground truth of a recording lives: FILE.tlog -> FILE.tlog.truth.json."""
    p = Path(tlog)
    return p.with_name(p.name + ".truth.json")


def write_truth(tlog: str | Path, truth: dict) -> Path:
    """Write the ground truth JSON beside the log; returns its path."""
    p = truth_path(tlog)
    p.write_text(json.dumps(truth, indent=2, sort_keys=False) + "\n", encoding="utf-8")
    return p
