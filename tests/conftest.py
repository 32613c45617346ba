"""Shared fixtures: the read-only reference logs beside the checkout, headless plotting."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

import mavid.threads  # noqa: F401  (one BLAS thread before any test module loads numpy)

os.environ.setdefault("MPLBACKEND", "Agg")

# ../shared/refdata/logs beside the checkout; MAVID_REFDATA points elsewhere (a worktree)
REFDATA = Path(os.environ.get("MAVID_REFDATA")
               or Path(__file__).resolve().parents[2] / "shared" / "refdata" / "logs")


@pytest.fixture(scope="session")
def refdata() -> Path:
    """../shared/refdata/logs (CI lays shared/ beside the checkout); skip when absent."""
    if not REFDATA.is_dir():
        pytest.skip(f"reference logs not found at {REFDATA}")
    return REFDATA
