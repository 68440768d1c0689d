"""Shared fixtures: paths to the real recordings and synthetic data."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("ECOMPASS_SHARED_DATA", ROOT.parent / "shared" / "data"))


def shared(rel: str) -> str:
    """Path of a file in ../shared/data, skipping the test if the folder is absent."""
    p = DATA / rel
    if not p.exists():
        pytest.skip(f"{p} not found: the shared recordings are not beside this checkout")
    return str(p)


@pytest.fixture
def shared_data():
    return shared
