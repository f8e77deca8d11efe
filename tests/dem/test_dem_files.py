"""Where DEMs are read from: relative to the scenario file on the command line; in the service
only under the terrain directory, never through an absolute path, ``..`` or a symlink."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest
from dem_helpers import scenario_doc, utm_dem

from gcs_planner import dem
from gcs_planner.errors import ScenarioError, TerrainAccessError
from gcs_planner.scenario import Scenario
from gcs_planner.terrain import Grid, terrain_from_spec

BOUNDS = (-8.0, 8.0, -6.0, 7.0)


@pytest.fixture
def terrain_dir(tmp_path: Path) -> Path:
    root = tmp_path / "terrain"
    root.mkdir()
    utm_dem(root / "dem.tif")
    (root / "region").mkdir()
    utm_dem(root / "region" / "hills.tif")
    return root


@pytest.fixture
def outside(tmp_path: Path) -> Path:
    """A valid DEM next to the terrain directory, which the service must never open."""
    path, _, _ = utm_dem(tmp_path / "secret.tif")
    return path


@pytest.fixture
def opened(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Every path the process opens with os.open or rasterio.open while the test runs."""
    import rasterio

    seen: list[str] = []
    real_open, real_rasterio = os.open, rasterio.open

    def spy_open(path: Any, *args: Any, **kwargs: Any) -> int:
        fd = real_open(path, *args, **kwargs)
        seen.append(os.readlink(f"/proc/self/fd/{fd}") if os.path.exists("/proc/self/fd")
                    else str(path))
        return fd

    def spy_rasterio(path: Any, *args: Any, **kwargs: Any) -> Any:
        seen.append(str(path))
        return real_rasterio(path, *args, **kwargs)

    monkeypatch.setattr(os, "open", spy_open)
    monkeypatch.setattr(rasterio, "open", spy_rasterio)
    return seen


def confined(root: Path, path: str) -> Scenario:
    return Scenario.from_dict(scenario_doc(path, bounds=BOUNDS),
                              terrain_files=dem.TerrainFiles(root, confined=True))


def test_a_name_in_the_terrain_directory_is_read_and_kept_as_written(terrain_dir: Path) -> None:
    scenario = confined(terrain_dir, "region/hills.tif")
    assert isinstance(terrain_from_spec(scenario.terrain), Grid)
    assert scenario.model_dump()["terrain"]["path"] == "region/hills.tif"
    assert scenario.terrain_files == dem.TerrainFiles(terrain_dir, confined=True)
    # the service reads stored documents back with the same directory
    again = Scenario.from_dict(scenario.model_dump(mode="json"),
                               terrain_files=scenario.terrain_files)
    assert again.terrain.grid().sha256 == scenario.terrain.grid().sha256  # type: ignore[union-attr]
    assert scenario.with_planner(seed=3).terrain.path == "region/hills.tif"  # type: ignore[union-attr]


@pytest.mark.parametrize("path", ["../secret.tif", "region/../../secret.tif", "./../secret.tif"])
def test_a_path_that_climbs_out_is_refused_before_anything_is_opened(
        terrain_dir: Path, outside: Path, opened: list[str], path: str) -> None:
    with pytest.raises(TerrainAccessError, match="leads out of the terrain directory"):
        confined(terrain_dir, path)
    assert not any("secret" in p for p in opened)


def test_an_absolute_path_is_refused_even_when_it_points_inside(
        terrain_dir: Path, outside: Path, opened: list[str]) -> None:
    for path in (str(outside), str(terrain_dir / "dem.tif"), "//etc/passwd", "C:/dem.tif"):
        with pytest.raises(TerrainAccessError, match="is an absolute path"):
            confined(terrain_dir, path)
    assert not any("secret" in p for p in opened)


def test_a_symlink_out_of_the_terrain_directory_is_refused_and_its_target_never_opened(
        terrain_dir: Path, outside: Path, opened: list[str]) -> None:
    (terrain_dir / "link.tif").symlink_to(outside)
    (terrain_dir / "sneaky").symlink_to(outside.parent)
    for path in ("link.tif", "sneaky/secret.tif"):
        with pytest.raises(TerrainAccessError, match="goes through a symlink"):
            confined(terrain_dir, path)
    assert not any("secret" in p for p in opened)


def test_a_symlink_that_stays_inside_is_refused_too(terrain_dir: Path) -> None:
    (terrain_dir / "alias.tif").symlink_to(terrain_dir / "dem.tif")
    with pytest.raises(TerrainAccessError, match="symlink"):
        confined(terrain_dir, "alias.tif")


def test_very_long_names_are_refused_as_invalid_input(terrain_dir: Path) -> None:
    with pytest.raises(ScenarioError, match="longer than 255 bytes") as one:
        confined(terrain_dir, "a" * 300 + ".tif")
    assert one.value.field == "terrain.path"
    with pytest.raises(ScenarioError, match="at most 1024 characters"):
        confined(terrain_dir, "a/" * 600 + "x.tif")


def test_a_name_that_is_not_a_geotiff_a_directory_or_missing_is_invalid_input(
        terrain_dir: Path) -> None:
    (terrain_dir / "readme.tif").write_text("hello", encoding="utf-8")
    os.mkfifo(terrain_dir / "pipe.tif")
    cases = {"readme.tif": "is not a readable GeoTIFF", "region": "is a directory",
             "pipe.tif": "is not a regular file", "missing.tif": "no such file 'missing.tif' in "
             "the terrain directory", "": "at least 1 character"}
    for path, message in cases.items():
        with pytest.raises(ScenarioError, match=message):
            confined(terrain_dir, path)


def test_outside_the_service_an_absolute_path_and_symlinks_are_fine(tmp_path: Path,
                                                                   outside: Path) -> None:
    (tmp_path / "link.tif").symlink_to(outside)
    direct = Scenario.from_dict(scenario_doc(str(outside), bounds=BOUNDS))
    linked = Scenario.from_dict(scenario_doc("link.tif", bounds=BOUNDS),
                                terrain_files=dem.TerrainFiles(tmp_path))
    assert direct.terrain.grid().sha256 == linked.terrain.grid().sha256  # type: ignore[union-attr]
