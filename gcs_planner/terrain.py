"""Terrain height functions map(x, y) of eqs. (7), (12) and (26), vectorised over any shape."""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs_planner.errors import TerrainError
from gcs_planner.scenario import FlatTerrain, GridTerrain, ShekelTerrain

FloatArray = NDArray[np.float64]


class Terrain(Protocol):
    """Height of the ground, scenario units, on the scenario's datum."""

    def height(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        """Heights at (x, y), broadcast together; raises TerrainError where undefined."""
        ...

    def height_clamped(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """Heights with (x, y) clamped into the terrain's extent: for evaluating candidates that
        stray outside the map (they are penalised by the map limit, eq. 13, not here)."""
        ...

    def height_at(self, x: float, y: float) -> float:
        ...


class Shekel:
    """Eq. (26) with SPEC §7's peaks by default."""

    def __init__(self, peaks: ArrayLike, scale: float = 0.1) -> None:
        table = np.asarray(peaks, dtype=np.float64).reshape(-1, 3)
        self.a1 = table[:, 0].copy()
        self.a2 = table[:, 1].copy()
        self.c = table[:, 2].copy()
        self.scale = float(scale)
        # (x - a1)^2 + (y - a2)^2 + c as one product [x', y', x'^2 + y'^2, 1] @ table, in
        # coordinates x' = x - centre taken about the peaks' centroid to keep cancellation small
        # (agrees with the direct sum of eq. (26) to ~1e-14 on the paper's map)
        self._centre = np.array([self.a1.mean(), self.a2.mean()])
        p1, p2 = self.a1 - self._centre[0], self.a2 - self._centre[1]
        self._table = np.stack([-2.0 * p1, -2.0 * p2, np.ones_like(p1), p1 * p1 + p2 * p2 + self.c])
        self._weights = np.full(len(self.c), self.scale)

    def height(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        xa, ya = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        if xa.shape != ya.shape:
            xa, ya = np.broadcast_arrays(xa, ya)
        aug = np.empty((*xa.shape, 4))
        xs = np.subtract(xa, self._centre[0], out=aug[..., 0])
        ys = np.subtract(ya, self._centre[1], out=aug[..., 1])
        np.add(xs * xs, ys * ys, out=aug[..., 2])
        aug[..., 3] = 1.0
        inverse = aug @ self._table
        np.reciprocal(inverse, out=inverse)
        result: FloatArray = inverse @ self._weights
        return result

    height_clamped = height

    def height_at(self, x: float, y: float) -> float:
        return float(self.height(x, y))


class Flat:
    def __init__(self, height: float = 0.0) -> None:
        self.level = float(height)

    def height(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        shape = np.broadcast_shapes(np.shape(x), np.shape(y))
        return np.full(shape, self.level)

    height_clamped = height

    def height_at(self, x: float, y: float) -> float:
        return self.level


class Grid:
    """Bilinear interpolation of a regular grid: ``heights[r][c]`` at (x0 + c dx, y0 + r dy),
    each cell's four corners weighted by the point's offsets in it (numpy only: no scipy import
    inside a plan's time budget, and no per-call overhead)."""

    def __init__(self, origin: tuple[float, float], spacing: tuple[float, float],
                 heights: ArrayLike) -> None:
        table = np.array(heights, dtype=np.float64)  # its own copy
        rows, cols = table.shape
        self.xs = origin[0] + spacing[0] * np.arange(cols)
        self.ys = origin[1] + spacing[1] * np.arange(rows)
        self._table = table
        self._origin = (float(origin[0]), float(origin[1]))
        self._spacing = (float(spacing[0]), float(spacing[1]))

    def height(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        xa, ya = np.broadcast_arrays(np.asarray(x, dtype=np.float64),
                                     np.asarray(y, dtype=np.float64))
        inside = (xa >= self.xs[0]) & (xa <= self.xs[-1]) & (ya >= self.ys[0]) & (
            ya <= self.ys[-1])
        if not inside.all():
            bad = np.argwhere(~inside)[0]
            raise TerrainError(
                f"({float(xa[tuple(bad)])}, {float(ya[tuple(bad)])}) is outside the terrain grid "
                f"x [{self.xs[0]}, {self.xs[-1]}], y [{self.ys[0]}, {self.ys[-1]}]"
            )
        rows, cols = self._table.shape
        fx = (xa - self._origin[0]) / self._spacing[0]
        fy = (ya - self._origin[1]) / self._spacing[1]
        c = np.clip(np.floor(fx), 0, cols - 2).astype(np.intp)
        r = np.clip(np.floor(fy), 0, rows - 2).astype(np.intp)
        tx, ty = np.clip(fx - c, 0.0, 1.0), np.clip(fy - r, 0.0, 1.0)
        t = self._table
        low = t[r, c] + tx * (t[r, c + 1] - t[r, c])
        high = t[r + 1, c] + tx * (t[r + 1, c + 1] - t[r + 1, c])
        out: FloatArray = low + ty * (high - low)
        return out

    def height_clamped(self, x: FloatArray, y: FloatArray) -> FloatArray:
        return self.height(np.clip(x, self.xs[0], self.xs[-1]), np.clip(y, self.ys[0], self.ys[-1]))

    def height_at(self, x: float, y: float) -> float:
        return float(self.height(x, y))


def terrain_from_spec(spec: ShekelTerrain | GridTerrain | FlatTerrain | object) -> Terrain:
    """Build the height function a scenario's ``terrain`` describes."""
    if isinstance(spec, ShekelTerrain):
        return Shekel(spec.peaks, spec.scale)
    if isinstance(spec, GridTerrain):
        return Grid(spec.origin, spec.spacing, spec.heights)
    if isinstance(spec, FlatTerrain):
        return Flat(spec.height)
    if getattr(spec, "kind", None) == "geotiff":  # a DEM resampled onto a grid (gcs_planner.dem)
        grid = spec.grid()  # type: ignore[attr-defined]
        return Grid(grid.origin, grid.spacing, grid.heights)
    raise TerrainError(f"unsupported terrain {spec!r}")
