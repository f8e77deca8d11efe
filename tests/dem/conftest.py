"""Fixtures of the DEM tests; the GeoTIFF builders live in dem_helpers.py (importable: this
directory is put on sys.path, as tests/mavlink does)."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator

sys.path.insert(0, os.path.dirname(__file__))  # for dem_helpers

import pytest

from gcs_planner import dem


@pytest.fixture(autouse=True)
def empty_dem_cache() -> Iterator[None]:
    """Each test starts with nothing resampled or hashed."""
    dem.clear_cache()
    yield
    dem.clear_cache()
