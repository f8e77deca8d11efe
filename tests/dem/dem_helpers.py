"""GeoTIFFs for tests, and an independent per-point reading of them (pymap3d + pyproj + a
hand-written bilinear), to check gcs_planner.dem's resampling against."""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pymap3d
import rasterio
from pyproj import Transformer
from rasterio.transform import Affine

#: Canberra, in UTM zone 55 south.
ORIGIN = {"lat": -35.363261, "lon": 149.16523, "alt_amsl_m": 560.0}
UTM55S = "EPSG:32755"


def utm_of(lat: float, lon: float) -> tuple[float, float]:
    east, north = Transformer.from_crs("EPSG:4326", UTM55S, always_xy=True).transform(lon, lat)
    return float(east), float(north)


def write_geotiff(path: Path, data: np.ndarray, transform: Affine, crs: str, *,
                  nodata: float | None = None, units: str | None = None,
                  scale: float | None = None, offset: float | None = None) -> Path:
    profile: dict[str, Any] = {"driver": "GTiff", "height": data.shape[0],
                               "width": data.shape[1], "count": 1, "dtype": data.dtype.name,
                               "crs": crs, "transform": transform}
    if nodata is not None:
        profile["nodata"] = nodata
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(data, 1)
        if units is not None:
            dst.update_tags()
            dst.units = (units,)
        if scale is not None:
            dst.scales = (scale,)
        if offset is not None:
            dst.offsets = (offset,)
    return path


def hills(east: np.ndarray, north: np.ndarray) -> np.ndarray:
    """A smooth, non-separable surface in metres (so bilinear errors show)."""
    return (600.0 + 80.0 * np.sin(east / 700.0) * np.cos(north / 500.0)
            + 0.01 * (east - east.mean()) + 30.0 * np.cos((east + north) / 300.0))


def utm_dem(path: Path, *, pixel_m: float = 30.0, size: int = 200, rotation_deg: float = 0.0,
            nodata: float | None = None, dtype: str = "float32") -> tuple[Path, np.ndarray,
                                                                          Affine]:
    """A DEM in UTM 55S centred on ORIGIN: ``size`` x ``size`` pixels of ``pixel_m``."""
    e0, n0 = utm_of(ORIGIN["lat"], ORIGIN["lon"])
    half = size * pixel_m / 2
    transform = (Affine.translation(e0 - half, n0 + half) @ Affine.rotation(rotation_deg)
                 @ Affine.scale(pixel_m, -pixel_m))
    cols, rows = np.meshgrid(np.arange(size) + 0.5, np.arange(size) + 0.5)
    east = transform.a * cols + transform.b * rows + transform.c
    north = transform.d * cols + transform.e * rows + transform.f
    data = hills(east, north).astype(dtype)
    return write_geotiff(path, data, transform, UTM55S, nodata=nodata), data, transform


def wgs84_dem(path: Path, *, arcsec: float = 1.0, size: int = 200) -> tuple[Path, np.ndarray,
                                                                             Affine]:
    """A DEM in EPSG:4326 centred on ORIGIN, ``arcsec`` pixels."""
    step = arcsec / 3600.0
    transform = Affine.translation(ORIGIN["lon"] - size * step / 2,
                                   ORIGIN["lat"] + size * step / 2) @ Affine.scale(step, -step)
    cols, rows = np.meshgrid(np.arange(size) + 0.5, np.arange(size) + 0.5)
    lon = transform.c + transform.a * cols
    lat = transform.f + transform.e * rows
    data = hills((lon - ORIGIN["lon"]) * 90000.0, (lat - ORIGIN["lat"]) * 111000.0)
    return write_geotiff(path, data.astype("float64"), transform, "EPSG:4326"), data, transform


@lru_cache(maxsize=8)
def _to_crs(crs: str) -> Transformer:
    return Transformer.from_crs("EPSG:4326", crs, always_xy=True)


def reference_height(x: float, y: float, geo: dict[str, Any], data: np.ndarray,
                     transform: Affine, crs: str, *, nodata: float | None = None) -> float:
    """One ground point's z, computed from scratch: SPEC §4 by hand, pymap3d, pyproj, the
    affine's inverse by hand, bilinear between pixel centres with the edge value held."""
    theta = math.radians(geo.get("rotation_deg", 0.0))
    unit = geo["unit_m"]
    east = (x * math.cos(theta) - y * math.sin(theta)) * unit
    north = (x * math.sin(theta) + y * math.cos(theta)) * unit
    o = geo["origin"]
    lat, lon, _ = pymap3d.enu2geodetic(east, north, 0.0, o["lat"], o["lon"], o["alt_amsl_m"])
    X, Y = _to_crs(crs).transform(lon, lat)
    a, b, c, d, e, f = (transform.a, transform.b, transform.c, transform.d, transform.e,
                        transform.f)
    det = a * e - b * d
    col = (e * (X - c) - b * (Y - f)) / det - 0.5
    row = (-d * (X - c) + a * (Y - f)) / det - 0.5
    rows, cols = data.shape
    assert -0.5 <= col <= cols - 0.5 and -0.5 <= row <= rows - 0.5, "outside the raster"
    col, row = min(max(col, 0.0), cols - 1.0), min(max(row, 0.0), rows - 1.0)
    c0, r0 = min(math.floor(col), cols - 2), min(math.floor(row), rows - 2)
    fc, fr = col - c0, row - r0
    corners = [(r0, c0, (1 - fr) * (1 - fc)), (r0, c0 + 1, (1 - fr) * fc),
               (r0 + 1, c0, fr * (1 - fc)), (r0 + 1, c0 + 1, fr * fc)]
    value = 0.0
    for r, cc, w in corners:
        if w > 0:
            v = float(data[r, cc])
            assert nodata is None or v != nodata, "nodata"
            value += w * v
    return (value - o["alt_amsl_m"]) / geo["vertical_unit_m"]


def scenario_doc(dem_path: str, *, bounds: tuple[float, float, float, float] = (0, 20, 0, 16),
                 geo: dict[str, Any] | None = None, **extra: Any) -> dict[str, Any]:
    """A scenario over a DEM around ORIGIN (bounds in units of 100 m, offset so the DEM covers
    them)."""
    x0, x1, y0, y1 = bounds
    doc: dict[str, Any] = {
        "name": "dem-test",
        "bounds": {"x": [x0, x1], "y": [y0, y1], "z": [-2.0, 3.0]},
        "terrain": {"kind": "geotiff", "path": dem_path},
        "start": [x0 + 0.1 * (x1 - x0), y0 + 0.1 * (y1 - y0)],
        "goal": [x1 - 0.1 * (x1 - x0), y1 - 0.1 * (y1 - y0)],
        "geo": geo if geo is not None else {"origin": dict(ORIGIN), "unit_m": 100.0,
                                            "vertical_unit_m": 100.0},
    }
    doc.update(extra)
    return doc
