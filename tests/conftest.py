"""Shared fixtures. Tests needing ../shared/data skip with a stated reason when it is absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("SVRBENCH_SHARED_DATA", ROOT.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not (SHARED_DATA / "manifest.json").exists():
        pytest.skip(f"../shared/data is absent ({SHARED_DATA}): real-mesh tests need it")
    return SHARED_DATA
