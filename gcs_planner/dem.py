"""GeoTIFF terrain (SPEC §1 ``"geotiff"``): a real elevation raster resampled once onto a grid in
scenario coordinates, then bilinear between the nodes exactly as a ``grid`` terrain.

The grid: nodes (x0 + i d, y0 + j d) from the low corner of ``bounds``, i = 0 .. floor((x1 - x0)
/ d) + 1 (one node past the far edge), the same for j; d = the raster's smaller pixel side in
metres / ``geo.unit_m`` (a geographic CRS: degrees x 111320 m, the width also x cos(origin
latitude)). Each node goes through ``geo`` (SPEC §4: rotate, scale, ENU -> WGS-84 with up = 0,
pymap3d), then with pyproj from WGS-84 into the raster's CRS, and is sampled bilinearly between
pixel centres (in the half pixel between the outermost centres and the raster's edge the edge
value holds, as GDAL's bilinear does); its z = (elevation - origin AMSL) / ``vertical_unit_m``.
A node outside the raster, or one that needs a nodata pixel, is an error that names it.

Where files come from (:class:`TerrainFiles`): on the command line a path is relative to the
scenario file; in the service every path names a file under the terrain directory, opened one
component at a time without following symlinks, so nothing outside it is ever opened.

Resampled grids are cached in the process, keyed by the file's SHA-256, the band and the frame
(geo and bounds); the hash of a file is remembered by its inode, size and change times, so a
worker planning many jobs over one DEM reads and resamples it once.

This module imports neither the scenario nor the terrain module (both use it); rasterio and
pyproj are imported when a raster is first read.
"""

from __future__ import annotations

import errno
import hashlib
import math
import os
import stat
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any, Protocol

import numpy as np
import pymap3d
from numpy.typing import ArrayLike, NDArray

from gcs_planner.errors import ScenarioError, TerrainAccessError, TerrainError

FloatArray = NDArray[np.float64]


class DemError(TerrainError):
    """A DEM cannot serve as a scenario's terrain; ``field`` names the scenario item at fault
    (``terrain.path``, ``terrain.band`` or ``terrain`` for the coverage of bounds)."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")

#: SPEC §1: metres per degree of latitude (and of longitude at the equator) for the spacing of a
#: geographic raster's pixels.
METRES_PER_DEGREE = 111320.0
#: The most nodes a resampled grid may have (32 MB of float64): beyond it the DEM is much finer
#: than the map needs, and SPEC §1 fixes the spacing at the DEM's own pixel size.
MAX_NODES = 4_000_000
#: Longest terrain path (characters) and longest path component (bytes, NAME_MAX).
MAX_PATH_CHARS = 1024
MAX_NAME_BYTES = 255
#: Vertical units a band may declare (GDAL's unit type), in metres.
_VERTICAL_UNITS = {
    "": 1.0, "m": 1.0, "metre": 1.0, "meter": 1.0, "metres": 1.0, "meters": 1.0,
    "ft": 0.3048, "foot": 0.3048, "feet": 0.3048, "international foot": 0.3048,
    "us survey foot": 1200.0 / 3937.0, "us-ft": 1200.0 / 3937.0, "ftus": 1200.0 / 3937.0,
}


class _Origin(Protocol):
    @property
    def lat(self) -> float: ...
    @property
    def lon(self) -> float: ...
    @property
    def alt_amsl_m(self) -> float: ...


class GeoLike(Protocol):
    """What the resampler needs of a scenario's ``geo`` (gcs_planner.scenario.Geo)."""

    @property
    def origin(self) -> _Origin: ...
    @property
    def unit_m(self) -> float: ...
    @property
    def vertical_unit_m(self) -> float: ...
    @property
    def rotation_deg(self) -> float: ...


class BoundsLike(Protocol):
    @property
    def x(self) -> tuple[float, float]: ...
    @property
    def y(self) -> tuple[float, float]: ...


@dataclass(frozen=True)
class TerrainFiles:
    """Where the relative ``terrain.path`` of a scenario is looked up.

    ``confined`` (the service): only files under ``root``; an absolute path, a ``..`` component or
    a symlink anywhere on the way is refused (:class:`TerrainAccessError`) before anything is
    opened; with no ``root`` every file is refused (a service without a terrain directory)."""

    root: Path | None
    confined: bool = False


@dataclass(frozen=True)
class DemFile:
    """A located DEM: ``path`` to open, ``name`` as the scenario wrote it."""

    path: Path
    name: str
    confined_root: Path | None = None


@dataclass(frozen=True)
class DemGrid:
    """A DEM resampled onto a scenario's grid: ``heights[j][i]`` at (x0 + i d, y0 + j d),
    scenario units on the scenario's datum."""

    origin: tuple[float, float]
    spacing: tuple[float, float]
    heights: FloatArray
    sha256: str
    crs: str
    #: the raster's smaller pixel side, metres (d = this / geo.unit_m)
    pixel_m: float
    #: how far (metres) the grid's bilinear surface may lie from the raster's own bilinear
    #: surface between nodes: (max |second difference| along rows + along columns) / 4 of the
    #: pixels read (docs/terrain.md derives it)
    error_bound_m: float = 0.0

    @property
    def shape(self) -> tuple[int, int]:
        rows, cols = self.heights.shape
        return int(rows), int(cols)


@dataclass(frozen=True)
class DemInfo:
    """What the service lists of a DEM: its CRS, size and extent (in its CRS and as WGS-84)."""

    crs: str
    width: int
    height: int
    bands: int
    dtype: str
    nodata: float | None
    pixel_size: tuple[float, float]
    bounds: tuple[float, float, float, float]
    bounds_wgs84: tuple[float, float, float, float]


# --- locating files ------------------------------------------------------------------------------

def check_name(name: str, field: str = "terrain.path") -> PurePosixPath:
    """A relative path that stays inside its directory: no absolute path, no ``..``, no empty
    or over-long component. Refusals of where it points raise TerrainAccessError (403); a name
    that is merely malformed raises ScenarioError (422)."""
    if not name or "\x00" in name:
        raise ScenarioError(field, "must be a non-empty file name without NUL characters")
    if len(name) > MAX_PATH_CHARS:
        raise ScenarioError(field, f"is {len(name)} characters long; at most {MAX_PATH_CHARS}")
    if name.startswith(("/", "\\")) or (len(name) > 1 and name[1] == ":"):
        raise TerrainAccessError(f"{field}: {name!r} is an absolute path; name a file in the "
                                 "terrain directory")
    path = PurePosixPath(name)
    for part in path.parts:
        if part == "..":
            raise TerrainAccessError(f"{field}: {name!r} leads out of the terrain directory")
        if len(part.encode("utf-8", "surrogateescape")) > MAX_NAME_BYTES:
            raise ScenarioError(field, f"a component of {name[:40]!r}... is longer than "
                                f"{MAX_NAME_BYTES} bytes")
    if "\\" in name:
        raise ScenarioError(field, f"{name!r}: use '/' between directories")
    if not path.parts or path.parts == (".",):
        raise ScenarioError(field, f"{name!r} names no file")
    return path


def locate(name: str, files: TerrainFiles | None) -> DemFile | None:
    """Where ``terrain.path`` = ``name`` is; None for a relative path with nowhere to resolve
    it. Confined lookups check the name here (and the symlinks when the file is opened)."""
    if files is not None and files.confined:
        check_name(name)
        if files.root is None:
            raise TerrainAccessError("terrain.path: this service has no terrain directory, so "
                                     "it reads no DEM files")
        return DemFile(files.root / name, name, confined_root=files.root)
    if not name or "\x00" in name or len(name) > MAX_PATH_CHARS:
        raise ScenarioError("terrain.path", "must be a file name of 1 to "
                            f"{MAX_PATH_CHARS} characters without NUL")
    path = Path(name).expanduser()
    if path.is_absolute():
        return DemFile(path, name)
    if files is None or files.root is None:
        return None
    return DemFile((files.root / path).absolute(), name)


@contextmanager
def open_dem(dem: DemFile) -> Iterator[int]:
    """A read-only file descriptor of the DEM. Confined: opened from the root one component at
    a time with O_NOFOLLOW, so a symlink anywhere (or a swap of one while we open) is refused."""
    field = "terrain.path"
    try:
        if dem.confined_root is None:
            fd = os.open(dem.path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
        else:
            fd = _open_confined(dem.confined_root, check_name(dem.name))
    except FileNotFoundError:
        where = "in the terrain directory" if dem.confined_root is not None else f"({dem.path})"
        raise ScenarioError(field, f"no such file {dem.name!r} {where}") from None
    except IsADirectoryError:
        raise ScenarioError(field, f"{dem.name!r} is a directory, not a GeoTIFF") from None
    except PermissionError as exc:
        raise ScenarioError(field, f"cannot read {dem.name!r}: {exc.strerror}") from None
    except OSError as exc:
        if exc.errno in (errno.ELOOP, errno.ENOTDIR) and dem.confined_root is not None:
            raise TerrainAccessError(
                f"{field}: {dem.name!r} goes through a symlink; the terrain directory's files "
                "are read only as plain files") from None
        raise ScenarioError(field, f"cannot open {dem.name!r}: {exc.strerror}") from None
    try:
        mode = os.fstat(fd).st_mode
        if stat.S_ISDIR(mode):
            raise ScenarioError(field, f"{dem.name!r} is a directory, not a GeoTIFF")
        if not stat.S_ISREG(mode):
            raise ScenarioError(field, f"{dem.name!r} is not a regular file")
        yield fd
    finally:
        os.close(fd)


def _open_confined(root: Path, name: PurePosixPath) -> int:
    flags = os.O_RDONLY | getattr(os, "O_CLOEXEC", 0)
    nofollow = getattr(os, "O_NOFOLLOW", 0)
    parent = os.open(root, flags | getattr(os, "O_DIRECTORY", 0))
    try:
        parts = [p for p in name.parts if p != "."]
        for part in parts[:-1]:
            child = os.open(part, flags | getattr(os, "O_DIRECTORY", 0) | nofollow,
                            dir_fd=parent)
            os.close(parent)
            parent = child
        return os.open(parts[-1], flags | nofollow | os.O_NONBLOCK, dir_fd=parent)
    finally:
        os.close(parent)


# --- hashing and the cache -----------------------------------------------------------------------

_lock = threading.Lock()
_hashes: OrderedDict[tuple[int, ...], str] = OrderedDict()
_grids: OrderedDict[tuple[Any, ...], DemGrid] = OrderedDict()
#: Bytes of heights the cache may hold (the least recently used grids go first).
CACHE_BYTES = 256 * 2**20


def file_sha256(fd: int) -> str:
    """SHA-256 of an open file, remembered by (device, inode, size, mtime, ctime)."""
    st = os.fstat(fd)
    key = (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
    with _lock:
        known = _hashes.get(key)
        if known is not None:
            _hashes.move_to_end(key)
            return known
    digest = hashlib.sha256()
    offset = 0
    while chunk := os.pread(fd, 1 << 20, offset):
        digest.update(chunk)
        offset += len(chunk)
    value = digest.hexdigest()
    with _lock:
        _hashes[key] = value
        while len(_hashes) > 256:
            _hashes.popitem(last=False)
    return value


def clear_cache() -> None:
    """Forget every resampled grid and remembered hash (tests, or to free memory)."""
    with _lock:
        _hashes.clear()
        _grids.clear()


def cache_size() -> int:
    """How many resampled grids the cache holds."""
    with _lock:
        return len(_grids)


def _frame_key(geo: GeoLike, bounds: BoundsLike) -> tuple[float, ...]:
    o = geo.origin
    return (float(o.lat), float(o.lon), float(o.alt_amsl_m), float(geo.unit_m),
            float(geo.vertical_unit_m), float(geo.rotation_deg), *map(float, bounds.x),
            *map(float, bounds.y))


# --- resampling ----------------------------------------------------------------------------------

def load_grid(dem: DemFile, band: int, geo: GeoLike, bounds: BoundsLike,
              *, max_nodes: int = MAX_NODES) -> DemGrid:
    """The DEM resampled onto the scenario grid of SPEC §1, from the cache when the same file
    content was resampled for the same band, geo and bounds before."""
    with open_dem(dem) as fd:
        sha = file_sha256(fd)
        key = (sha, band, _frame_key(geo, bounds), max_nodes)
        with _lock:
            cached = _grids.get(key)
            if cached is not None:
                _grids.move_to_end(key)
                return cached
        grid = _resample_fd(fd, dem.name, band, geo, bounds, sha=sha, max_nodes=max_nodes)
    with _lock:
        _grids[key] = grid
        while len(_grids) > 1 and sum(g.heights.nbytes for g in _grids.values()) > CACHE_BYTES:
            _grids.popitem(last=False)
    return grid


def _open_raster(fd: int, name: str) -> Any:
    import rasterio  # type: ignore[import-untyped]
    from rasterio.errors import RasterioIOError  # type: ignore[import-untyped]

    proc = Path(f"/proc/self/fd/{fd}")
    try:
        if proc.exists():  # the inode we opened and checked, not whatever the path is now
            return rasterio.open(proc)
        return rasterio.MemoryFile(_read_all(fd)).open()
    except RasterioIOError as exc:
        raise DemError("terrain.path", f"{name!r} is not a readable GeoTIFF: "
                           f"{_first_line(exc)}") from None


def _read_all(fd: int) -> bytes:
    chunks, offset = [], 0
    while chunk := os.pread(fd, 1 << 20, offset):
        chunks.append(chunk)
        offset += len(chunk)
    return b"".join(chunks)


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


def _check_raster(src: Any, name: str, band: int) -> None:
    if src.driver != "GTiff":
        raise DemError("terrain.path", f"{name!r} is a {src.driver} raster, not a GeoTIFF")
    if src.crs is None:
        raise DemError("terrain.path", f"{name!r} declares no coordinate reference system")
    if src.transform.is_identity or src.transform.determinant == 0:
        raise DemError("terrain.path", f"{name!r} has no affine georeference "
                           "(ground control points and RPCs are not supported)")
    if not 1 <= band <= src.count:
        raise DemError("terrain.band", f"{name!r} has {src.count} band"
                           f"{'s' if src.count != 1 else ''}, not band {band}")
    if not np.issubdtype(np.dtype(src.dtypes[band - 1]), np.number) or np.issubdtype(
            np.dtype(src.dtypes[band - 1]), np.complexfloating):
        raise DemError("terrain.band", f"band {band} of {name!r} holds "
                           f"{src.dtypes[band - 1]}, not elevations")


def pixel_sides_m(src: Any, origin_lat: float) -> tuple[float, float]:
    """(width, height) of one pixel in metres: along a row and along a column of the raster."""
    t = src.transform
    width, height = math.hypot(t.a, t.d), math.hypot(t.b, t.e)
    if src.crs.is_geographic:
        return (width * METRES_PER_DEGREE * math.cos(math.radians(origin_lat)),
                height * METRES_PER_DEGREE)
    factor = float(src.crs.linear_units_factor[1])
    return width * factor, height * factor


def vertical_factor_m(src: Any, band: int, name: str) -> float:
    unit = (src.units[band - 1] or "").strip().lower()
    if unit not in _VERTICAL_UNITS:
        raise DemError("terrain.band", f"band {band} of {name!r} gives heights in "
                           f"{src.units[band - 1]!r}; metres or feet are understood")
    return _VERTICAL_UNITS[unit]


def node_axes(bounds: BoundsLike, d: float) -> tuple[FloatArray, FloatArray]:
    """SPEC §1's node coordinates along x and along y for spacing d."""
    (x0, x1), (y0, y1) = bounds.x, bounds.y
    nx = math.floor((x1 - x0) / d) + 2
    ny = math.floor((y1 - y0) / d) + 2
    xs: FloatArray = x0 + d * np.arange(nx, dtype=np.float64)
    ys: FloatArray = y0 + d * np.arange(ny, dtype=np.float64)
    return xs, ys


def scenario_to_latlon(x: FloatArray, y: FloatArray, geo: GeoLike) -> tuple[FloatArray,
                                                                           FloatArray]:
    """SPEC §4 for arrays of ground points: rotate, scale, ENU (up = 0) -> WGS-84 degrees."""
    theta = math.radians(geo.rotation_deg)
    cos_t, sin_t = math.cos(theta), math.sin(theta)
    east = (x * cos_t - y * sin_t) * geo.unit_m
    north = (x * sin_t + y * cos_t) * geo.unit_m
    o = geo.origin
    lat, lon, _h = pymap3d.enu2geodetic(east, north, np.zeros_like(east), o.lat, o.lon,
                                        o.alt_amsl_m)
    return np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64)


def _resample_fd(fd: int, name: str, band: int, geo: GeoLike, bounds: BoundsLike, *, sha: str,
                 max_nodes: int) -> DemGrid:
    with _quiet_gdal(), _open_raster(fd, name) as src:
        _check_raster(src, name, band)
        side_x, side_y = pixel_sides_m(src, geo.origin.lat)
        pixel_m = min(side_x, side_y)
        d = pixel_m / geo.unit_m
        (x0, x1), (y0, y1) = bounds.x, bounds.y
        nx = math.floor((x1 - x0) / d) + 2
        ny = math.floor((y1 - y0) / d) + 2
        if nx * ny > max_nodes:
            raise DemError(
                "terrain.path", f"{name!r} has {pixel_m:.3g} m pixels, which over these bounds "
                f"make a {nx} x {ny} grid ({nx * ny:,} nodes, at most {max_nodes:,}); use a "
                "coarser DEM (resample it with gdalwarp) or a smaller map")
        xs, ys = node_axes(bounds, d)
        gx, gy = np.meshgrid(xs, ys)
        lat, lon = scenario_to_latlon(gx, gy, geo)
        cols, rows = raster_coordinates(src, lon, lat)
        def node(k: int) -> str:
            return (f"the node at ({gx.flat[k]:.6g}, {gy.flat[k]:.6g}) (lat {lat.flat[k]:.6f}, "
                    f"lon {lon.flat[k]:.6f})")

        heights_m, bound_m = bilinear_at_pixel_centres(src, band, cols, rows, name=name,
                                                       points=_Points("terrain", node))
        heights = (heights_m - geo.origin.alt_amsl_m) / geo.vertical_unit_m
        heights.setflags(write=False)
        return DemGrid(origin=(float(x0), float(y0)), spacing=(d, d), heights=heights,
                       sha256=sha, crs=src.crs.to_string(), pixel_m=pixel_m,
                       error_bound_m=bound_m)


@contextmanager
def _quiet_gdal() -> Iterator[None]:
    """GDAL set to read one file (no directory listing for sidecars) and not to log; rasterio's
    warning about a raster without georeference silenced, as _check_raster refuses it by name."""
    import warnings

    import rasterio
    from rasterio.errors import NotGeoreferencedWarning

    with warnings.catch_warnings(), rasterio.Env(GDAL_DISABLE_READDIR_ON_OPEN="EMPTY_DIR",
                                                 CPL_LOG_ERRORS="OFF"):
        warnings.simplefilter("ignore", NotGeoreferencedWarning)
        yield


def raster_coordinates(src: Any, lon: FloatArray, lat: FloatArray) -> tuple[FloatArray,
                                                                          FloatArray]:
    """WGS-84 degrees -> fractional (column, row) of pixel centres: pixel (c, r)'s centre is at
    (c, r); the raster covers [-0.5, width - 0.5] x [-0.5, height - 0.5]."""
    from pyproj import Transformer

    transformer = Transformer.from_crs("EPSG:4326", src.crs, always_xy=True)
    east, north = transformer.transform(lon, lat, errcheck=False)
    east, north = np.asarray(east, dtype=np.float64), np.asarray(north, dtype=np.float64)
    inverse = ~src.transform
    cols = inverse.a * east + inverse.b * north + inverse.c - 0.5
    rows = inverse.d * east + inverse.e * north + inverse.f - 0.5
    return cols, rows


@dataclass(frozen=True)
class _Points:
    """How errors name the sampled points: ``field`` of the error, ``describe(k)`` one point,
    ``what`` their plural, and a hint for each failure."""

    field: str
    describe: Callable[[int], str]
    what: str = "nodes"
    outside_hint: str = ("the DEM must cover the whole of bounds (check geo.origin and "
                         "geo.unit_m)")
    nodata_hint: str = "fill the holes or move bounds off them"


def bilinear_at_pixel_centres(src: Any, band: int, cols: FloatArray, rows: FloatArray, *,
                              name: str, points: _Points) -> tuple[FloatArray, float]:
    """Elevations (metres) at fractional pixel-centre coordinates, and the resampling error
    bound of the pixels read (:func:`second_difference_bound_m`); errors name the first point
    outside the raster or on nodata."""
    from rasterio.windows import Window  # type: ignore[import-untyped]

    width, height = src.width, src.height
    outside = ~(np.isfinite(cols) & np.isfinite(rows) & (cols >= -0.5) & (cols <= width - 0.5)
                & (rows >= -0.5) & (rows <= height - 0.5))
    if outside.any():
        k = _first(outside)
        raise DemError(
            points.field, f"{points.describe(k)} is outside {name!r}, and "
            f"{int(outside.sum()) - 1} more {points.what} of {outside.size}: "
            f"{points.outside_hint}")
    cc = np.clip(cols, 0.0, width - 1.0)
    rr = np.clip(rows, 0.0, height - 1.0)
    c_lo = np.clip(np.floor(cc).astype(np.int64), 0, max(width - 2, 0))
    r_lo = np.clip(np.floor(rr).astype(np.int64), 0, max(height - 2, 0))
    fc, fr = cc - c_lo, rr - r_lo
    c_min, c_max = int(c_lo.min()), int(min(c_lo.max() + 1, width - 1))
    r_min, r_max = int(r_lo.min()), int(min(r_lo.max() + 1, height - 1))
    window = Window(c_min, r_min, c_max - c_min + 1, r_max - r_min + 1)
    data = src.read(band, window=window, masked=True)
    values = np.ma.getdata(data).astype(np.float64)
    invalid = np.ma.getmaskarray(data) | ~np.isfinite(values)
    scale = float(src.scales[band - 1] or 1.0)
    offset = float(src.offsets[band - 1] or 0.0)
    values = (values * scale + offset) * vertical_factor_m(src, band, name)
    c_hi = np.minimum(c_lo + 1, width - 1)
    r_hi = np.minimum(r_lo + 1, height - 1)
    corners = ((r_lo, c_lo, (1 - fr) * (1 - fc)), (r_lo, c_hi, (1 - fr) * fc),
               (r_hi, c_lo, fr * (1 - fc)), (r_hi, c_hi, fr * fc))
    out = np.zeros(cols.shape)
    bad = np.zeros(cols.shape, dtype=bool)
    for r, c, w in corners:
        rw, cw = r - r_min, c - c_min
        used = w > 0
        bad |= used & invalid[rw, cw]
        out += np.where(used, w * np.where(invalid[rw, cw], 0.0, values[rw, cw]), 0.0)
    if bad.any():
        k = _first(bad)
        raise DemError(
            points.field, f"{points.describe(k)} falls on nodata in {name!r} near pixel "
            f"(column {round(float(cols.flat[k]))}, row {round(float(rows.flat[k]))}), and "
            f"{int(bad.sum()) - 1} more {points.what}: {points.nodata_hint}")
    return out, second_difference_bound_m(values, invalid)


def second_difference_bound_m(values: FloatArray, invalid: NDArray[np.bool_]) -> float:
    """(max |second difference| along rows + along columns) / 4 over valid pixels, metres: the
    bound on bilinear-of-bilinear resampling at the pixel spacing (docs/terrain.md)."""
    def largest(axis: int) -> float:
        if values.shape[axis] < 3:
            return 0.0
        second = np.abs(np.diff(values, 2, axis=axis))
        bad = invalid[:-2] | invalid[1:-1] | invalid[2:] if axis == 0 else (
            invalid[:, :-2] | invalid[:, 1:-1] | invalid[:, 2:])
        second = np.where(bad, 0.0, second)
        return float(second.max()) if second.size else 0.0
    return (largest(0) + largest(1)) / 4.0


def _first(mask: NDArray[np.bool_]) -> int:
    return int(np.flatnonzero(mask.ravel())[0])


def elevations_at(dem: DemFile, band: int, lat: ArrayLike, lon: ArrayLike,
                  labels: list[str]) -> FloatArray:
    """Metres AMSL at WGS-84 points, bilinear between pixel centres as the grid's nodes are;
    ``labels[k]`` names point k (the error's field) when it is outside the raster or on
    nodata."""
    lats = np.atleast_1d(np.asarray(lat, dtype=np.float64))
    lons = np.atleast_1d(np.asarray(lon, dtype=np.float64))
    with open_dem(dem) as fd, _quiet_gdal(), _open_raster(fd, dem.name) as src:
        _check_raster(src, dem.name, band)
        cols, rows = raster_coordinates(src, lons, lats)
        failing: list[int] = []

        def point(k: int) -> str:
            failing.append(k)
            return f"(lat {lats[k]:.6f}, lon {lons[k]:.6f})"

        try:
            values, _bound = bilinear_at_pixel_centres(
                src, band, cols, rows, name=dem.name,
                points=_Points("terrain", point, what="points",
                               outside_hint="the DEM must cover every point",
                               nodata_hint="the DEM has no height there"))
        except DemError as exc:
            raise DemError(labels[failing[0]] if failing else exc.field, exc.message) from None
        return values


# --- validation and listing (the service's terrain directory) ------------------------------------

def inspect_dem(fd: int, name: str) -> DemInfo:
    """Check that an open file is a GeoTIFF the resampler can use, and describe it."""
    from pyproj import Transformer

    with _quiet_gdal(), _open_raster(fd, name) as src:
        _check_raster(src, name, 1)
        vertical_factor_m(src, 1, name)
        left, bottom, right, top = src.bounds
        try:
            transformer = Transformer.from_crs(src.crs, "EPSG:4326", always_xy=True)
            lons, lats = transformer.transform([left, right, right, left],
                                               [bottom, bottom, top, top], errcheck=True)
        except Exception as exc:  # pyproj raises its own error types
            raise DemError("terrain.path", f"{name!r}: its CRS cannot be mapped to WGS-84: "
                               f"{_first_line(exc)}") from None
        t = src.transform
        nodata = src.nodatavals[0]
        return DemInfo(
            crs=src.crs.to_string(), width=src.width, height=src.height, bands=src.count,
            dtype=str(src.dtypes[0]),
            nodata=None if nodata is None else float(nodata),
            pixel_size=(math.hypot(t.a, t.d), math.hypot(t.b, t.e)),
            bounds=(float(left), float(bottom), float(right), float(top)),
            bounds_wgs84=(float(min(lons)), float(min(lats)), float(max(lons)),
                          float(max(lats))),
        )
