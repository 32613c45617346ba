"""Shared fixtures: the read-only reference logs beside the checkout, headless plotting."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import mavid.threads  # noqa: F401  (one BLAS thread before any test module loads numpy)

os.environ.setdefault("MPLBACKEND", "Agg")
# pytest-xdist's workers set COLUMNS=80 and LINES=24; the CLI's tables (and the subprocesses
# the tests start) would then wrap at 80 columns where a serial run prints them 160 wide.
# Tests that want a width set COLUMNS themselves.
for _var in ("COLUMNS", "LINES"):
    os.environ.pop(_var, None)

# ../shared/refdata/logs beside the checkout; MAVID_REFDATA points elsewhere (a worktree)
REFDATA = Path(os.environ.get("MAVID_REFDATA")
               or Path(__file__).resolve().parents[2] / "shared" / "refdata" / "logs")


@pytest.fixture(scope="session")
def refdata() -> Path:
    """../shared/refdata/logs (CI lays shared/ beside the checkout); skip when absent."""
    if not REFDATA.is_dir():
        pytest.skip(f"reference logs not found at {REFDATA}")
    return REFDATA


# Modules that fly a vehicle or feed a link in real time (`-m realtime` runs them alone, or
# `-m 'not realtime'` skips them): they take wall-clock time whatever the CPU does.
REALTIME = {"test_live", "test_live_link", "test_live_modes", "test_live_reader",
            "test_live_search",
            "test_live_vs_analyze", "test_live_world", "test_sitl_mavlink",
            "test_sitl_mavproxy", "test_sitl_mavsdk"}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if item.path.stem in REALTIME:
            item.add_marker(pytest.mark.realtime)
