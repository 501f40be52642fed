"""Shared fixtures: paths of the bundled shots and small synthetic USD stages written on demand."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "2")

ROOT = Path(__file__).resolve().parents[1]
SHOTS = ROOT / "examples" / "shots"
TEST_DATA = ROOT / "tests" / "data"


@pytest.fixture(scope="session")
def shots() -> Path:
    return SHOTS


@pytest.fixture(scope="session")
def test_data() -> Path:
    return TEST_DATA
