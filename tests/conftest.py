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


#: The text-table parsers the reader tests run on (numpy's reader, for small files, hands pyarrow what it
#: does not take).
CSV_ENGINES = ["polars", "pyarrow", "numpy"]


def use_csv_engine(monkeypatch, name: str) -> str:
    """Make ``ecompass.io.text_table`` parse every table with ``name``, small test files included."""
    if name == "polars":
        pytest.importorskip("polars")
    from ecompass.io import text_table

    if name == "numpy":
        monkeypatch.setattr(text_table, "_ENGINE", None)
        monkeypatch.setattr(text_table, "engine", lambda file_bytes=None: "numpy")
    else:
        monkeypatch.setattr(text_table, "_ENGINE", name)
        monkeypatch.setattr(text_table, "NUMPY_MAX_BYTES", 0)
    monkeypatch.setattr(text_table, "POLARS_MIN_BYTES", 0)
    return name
