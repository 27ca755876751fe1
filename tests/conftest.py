"""Shared test fixtures. Real-data fixtures live in ../shared/fixtures (skip when absent)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = Path(os.environ.get("GESTUREGEN_FIXTURES", ROOT.parent / "shared" / "fixtures"))


def fixture_path(*parts: str) -> Path:
    """Path inside the shared real-data fixtures; skips the test when it is absent."""
    p = FIXTURES.joinpath(*parts)
    if not p.exists():
        pytest.skip(f"real-data fixture {p} not available (../shared/fixtures absent)")
    return p


@pytest.fixture(autouse=True, scope="session")
def _single_thread():
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass
