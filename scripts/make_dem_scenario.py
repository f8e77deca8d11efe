"""Build scenarios/dem-valley.tif and scenarios/dem-valley.json: a small, real-looking DEM and a
scenario over it, with no download.

The DEM imitates an SRTM 1-arc-second tile in UTM zone 55 south (EPSG:32755), 30 m pixels, int16
metres above mean sea level with -32768 as nodata, near the Tidbinbilla range west of Canberra:
a regional slope up to the west, rough hills from spectral synthesis (a power-law spectrum, as
real relief has), a river valley carved along a meander, and a saddle between two ridges. The
elevations come from a seeded numpy generator only, so ``--check`` can tell whether the committed
raster still matches this script (its pixel values, not its compressed bytes).

    python scripts/make_dem_scenario.py            # rewrite both files
    python scripts/make_dem_scenario.py --check    # exit 1 if the committed ones differ
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TIFF = ROOT / "scenarios" / "dem-valley.tif"
SCENARIO = ROOT / "scenarios" / "dem-valley.json"

SEED = 35
SIZE = 200  # pixels a side
PIXEL_M = 30.0
CRS = "EPSG:32755"
#: the raster's north-west corner (UTM 55S easting, northing), near 35.46 S, 148.93 E
CORNER = (675_000.0, 6_078_000.0)
NODATA = -32768


def elevations(seed: int = SEED, size: int = SIZE) -> np.ndarray:
    """int16 metres AMSL, row 0 at the north edge (as GeoTIFFs store them)."""
    rng = np.random.default_rng(seed)
    k = np.fft.fftfreq(size)
    f = np.hypot(*np.meshgrid(k, k))
    f[0, 0] = np.inf
    spectrum = (rng.normal(size=(size, size)) + 1j * rng.normal(size=(size, size))) * f ** -1.5
    rough = np.fft.ifft2(spectrum).real
    rough = (rough - rough.mean()) / rough.std()
    cols, rows = np.meshgrid(np.arange(size) + 0.5, np.arange(size) + 0.5)
    east, south = cols / size, rows / size  # 0..1 across the tile
    regional = 780.0 + 260.0 * (1.0 - east) ** 1.5  # the range rises to the west
    # two ridges running north-south with a saddle between them in the middle
    ridge = 170.0 * np.exp(-((east - 0.55) / 0.09) ** 2) * (
        1.0 - 0.65 * np.exp(-((south - 0.5) / 0.12) ** 2))
    # a river from the south-west to the north-east, meandering
    t = np.clip((east + (1.0 - south)) / 2.0, 0.0, 1.0)
    centre = (1.0 - south) - east + 0.12 * np.sin(7.0 * t)
    valley = -140.0 * np.exp(-(centre / 0.09) ** 2) * (0.6 + 0.4 * t)
    metres = regional + ridge + valley + 45.0 * rough
    return np.round(metres).astype(np.int16)


def write_tiff(path: Path, data: np.ndarray) -> None:
    import rasterio
    from rasterio.transform import from_origin

    profile = {"driver": "GTiff", "height": data.shape[0], "width": data.shape[1], "count": 1,
               "dtype": "int16", "crs": CRS, "nodata": NODATA,
               "transform": from_origin(CORNER[0], CORNER[1], PIXEL_M, PIXEL_M),
               "compress": "deflate", "predictor": 2, "tiled": False}
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(data, 1)
        dst.units = ("metre",)
        dst.update_tags(SOURCE="synthetic (scripts/make_dem_scenario.py), SRTM-like",
                        AREA_OR_POINT="Area")


def scenario(data: np.ndarray) -> dict[str, Any]:
    """A 5 km x 5 km map inside the 6 km tile; origin = its south-west corner; start and goal
    on level ground (a launch site and a landing field)."""
    from pyproj import Transformer

    to_wgs84 = Transformer.from_crs(CRS, "EPSG:4326", always_xy=True)
    margin = 500.0
    lon, lat = to_wgs84.transform(CORNER[0] + margin, CORNER[1] - SIZE * PIXEL_M + margin)
    lowest = float(data.min())
    origin_alt = float(np.floor(lowest / 10.0) * 10.0 - 20.0)
    unit_m = 500.0
    return {
        "version": 1,
        "name": "dem-valley",
        "bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.6]},
        "terrain": {"kind": "geotiff", "path": "dem-valley.tif"},
        "start": [1.5, 1.7],
        "goal": [9.0, 8.5],
        "missiles": [
            {"at": [4.6, 5.3], "radius": 0.5, "shape": "cylinder"},
            {"at": [6.3, 3.4], "radius": 0.55, "shape": "cylinder"},
            {"at": [3.2, 7.6], "radius": 0.45},
        ],
        "radars": [
            {"at": [5.5, 6.6], "radius": 1.2, "intensity": 0.25, "shape": "cylinder"},
            {"at": [7.4, 6.0], "radius": 0.9, "intensity": 0.2},
        ],
        "limits": {"max_turn_deg": 60, "slope": [-1.0, 1.0],
                   "clearance": {"terrain": 0.06, "zones": 0.04}},
        "geo": {"origin": {"lat": round(float(lat), 7), "lon": round(float(lon), 7),
                           "alt_amsl_m": origin_alt},
                "unit_m": unit_m, "vertical_unit_m": unit_m, "rotation_deg": 0.0},
        "mission": {"autopilot": "ardupilot", "altitude_frame": "terrain",
                    "takeoff_alt_m": 30.0, "acceptance_radius_m": 10.0, "speed_m_s": 15.0,
                    "end": "rtl"},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true",
                        help="compare with the committed files instead of writing them")
    args = parser.parse_args(argv)
    data = elevations()
    doc = scenario(data)
    if args.check:
        import rasterio

        with rasterio.open(TIFF) as src:
            same_pixels = np.array_equal(src.read(1), data)
        same_doc = json.loads(SCENARIO.read_text(encoding="utf-8")) == doc
        print(f"{TIFF.name}: {'same' if same_pixels else 'DIFFERS'}; "
              f"{SCENARIO.name}: {'same' if same_doc else 'DIFFERS'}")
        return 0 if same_pixels and same_doc else 1
    write_tiff(TIFF, data)
    SCENARIO.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    print(f"{TIFF} ({TIFF.stat().st_size} bytes, {data.min()}..{data.max()} m), {SCENARIO}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
