"""Fixtures of the hardening suite: small shots, the tiny model, a CLI runner that fails on
tracebacks, folder snapshots."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

ROOT = Path(__file__).resolve().parents[2]
TINY_MODEL = ROOT / "tests" / "data" / "tiny_model"


@pytest.fixture(scope="session")
def tiny_model() -> Path:
    return TINY_MODEL


@pytest.fixture(scope="session")
def small_shot(tmp_path_factory) -> Path:
    """A 6-frame turntable (time codes 0..5), written once per session."""
    from linestyle.testing.stages import write_turntable

    return write_turntable(tmp_path_factory.mktemp("shot") / "shot.usda", frames=6)
