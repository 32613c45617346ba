"""Layers one way: mavid's core <- sitl <- bench/commands, enforced by ruff's banned-api rule
(TID251, pyproject.toml and sitl/ruff.toml). CI runs the whole `ruff check` here."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _ruff() -> list[str]:
    exe = shutil.which("ruff")
    if exe:
        return [exe]
    pytest.importorskip("ruff")
    return [sys.executable, "-m", "ruff"]


def _check_stdin(path: str, code: str) -> subprocess.CompletedProcess:
    return subprocess.run([*_ruff(), "check", "--no-cache", "--stdin-filename", path, "-"],
                          input=code, capture_output=True, text=True, cwd=ROOT, timeout=120)


def test_ruff_clean():
    proc = subprocess.run([*_ruff(), "check", "--no-cache", "."], capture_output=True, text=True,
                          cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr


@pytest.mark.parametrize(("path", "code", "banned"), [
    ("mavid/model.py", "from sitl.pilot import Operator\n", "`sitl` is banned"),
    ("mavid/channels/extract.py", "import sitl\n", "`sitl` is banned"),
    ("mavid/logs/tlog.py", "from mavid.bench import parse\n", "`mavid.bench` is banned"),
    ("mavid/live/session.py", "from mavid.commands import live\n", "`mavid.commands` is banned"),
    ("sitl/plant.py", "from mavid.bench.table2 import summary\n", "`mavid.bench` is banned"),
])
def test_upward_import_fails(path, code, banned):
    proc = _check_stdin(path, "from __future__ import annotations\n\n" + code +
                        "\nprint(__name__)\n")
    assert proc.returncode != 0
    assert "TID251" in proc.stdout and banned in proc.stdout, proc.stdout


@pytest.mark.parametrize(("path", "code"), [
    ("mavid/bench/table2.py", "from sitl.experiment import paper_trials\n"),
    ("mavid/commands/sim.py", "from sitl import cli\n"),
    ("sitl/plant.py", "from mavid.model import SecondOrder\n"),
])
def test_downward_import_allowed(path, code):
    proc = _check_stdin(path, "from __future__ import annotations\n\n" + code +
                        "\nprint(__name__)\n")
    assert "TID251" not in proc.stdout, proc.stdout
