"""How a path's intermediate waypoints are encoded for search: the rotated frame of eq. (25) with
its external restriction (SPEC §2.7), or plain Cartesian coordinates inside the bounds."""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class Encoding(Protocol):
    """A coordinate map shared by all intermediate waypoints, plus a search box for each."""

    #: (N_w - 2, 3) lower and upper corners of each intermediate waypoint's box, encoded.
    lower: FloatArray
    upper: FloatArray

    def decode(self, encoded: FloatArray) -> FloatArray:
        """Encoded (..., 3) -> Cartesian (..., 3)."""
        ...

    def encode(self, cartesian: FloatArray) -> FloatArray:
        """Cartesian (..., 3) -> encoded (..., 3)."""
        ...


class RotatedFrame:
    """x' along the horizontal start -> goal direction, y' to its left, z' = z (eq. 25).

    Eq. (25) writes the map in polar form, x = x1 + cos(varphi + phi) sqrt(x'^2 + y'^2); that is
    the rotation by phi implemented here. Intermediate waypoint k = 1..N_w-2 may take
    x' in [(k-1) L/(N_w-2), k L/(N_w-2)] (the external restriction), y' in [-W, W] with W the
    farthest any corner of the map lies from the start-goal line (:attr:`width`), z' in the
    bounds' z. Every planner that works in a leg's frame uses this one (the lattice of
    separate-jade-plus, the fixed points' sweeps)."""

    def __init__(self, start: FloatArray, goal: FloatArray, bounds: FloatArray,
                 n_waypoints: int) -> None:
        self.origin = np.array([start[0], start[1], 0.0])
        dx, dy = float(goal[0] - start[0]), float(goal[1] - start[1])
        self.angle_rad = math.atan2(dy, dx)
        self.length = math.hypot(dx, dy)
        c, s = math.cos(self.angle_rad), math.sin(self.angle_rad)
        # rows map encoded -> Cartesian offsets: x = c x' - s y', y = s x' + c y'
        self._to_cartesian = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        self._to_encoded = self._to_cartesian.T.copy()
        corners = np.array([[x, y, 0.0] for x in bounds[0] for y in bounds[1]])
        #: the farthest any corner of the map lies from the start-goal line (y' half-range)
        self.width = width = float(np.abs(self.encode(corners)[:, 1]).max())
        n_int = n_waypoints - 2
        k = np.arange(n_int, dtype=np.float64)
        self.lower = np.column_stack(
            [k * self.length / n_int, np.full(n_int, -width), np.full(n_int, bounds[2, 0])]
        )
        self.upper = np.column_stack(
            [(k + 1) * self.length / n_int, np.full(n_int, width), np.full(n_int, bounds[2, 1])]
        )

    def decode(self, encoded: FloatArray) -> FloatArray:
        out: FloatArray = encoded @ self._to_cartesian + self.origin
        return out

    def encode(self, cartesian: FloatArray) -> FloatArray:
        out: FloatArray = (cartesian - self.origin) @ self._to_encoded
        return out

    def to_frame(self, xy: FloatArray) -> FloatArray:
        """Horizontal Cartesian (..., 2) -> (..., 2) of (x', y')."""
        rot = self._to_encoded[:2, :2]
        out: FloatArray = (xy - self.origin[:2]) @ rot
        return out

    def to_xy(self, xp: FloatArray, yp: FloatArray) -> FloatArray:
        """(x', y') of matching shapes -> (..., 2) horizontal Cartesian x, y."""
        rot = self._to_cartesian[:2, :2]
        out: FloatArray = xp[..., None] * rot[0] + yp[..., None] * rot[1] + self.origin[:2]
        return out


class CartesianFrame:
    """Waypoints as (x, y, z) anywhere inside the bounds (the paper's Planner E)."""

    def __init__(self, bounds: FloatArray, n_waypoints: int) -> None:
        n_int = n_waypoints - 2
        self.lower = np.tile(bounds[:, 0], (n_int, 1))
        self.upper = np.tile(bounds[:, 1], (n_int, 1))

    def decode(self, encoded: FloatArray) -> FloatArray:
        return np.array(encoded, dtype=np.float64)

    def encode(self, cartesian: FloatArray) -> FloatArray:
        return np.array(cartesian, dtype=np.float64)


def make_encoding(kind: str, start: FloatArray, goal: FloatArray, bounds: FloatArray,
                  n_waypoints: int) -> Encoding:
    """``kind`` is ``planner.coordinates``: "rotated" or "cartesian"."""
    if kind == "rotated":
        return RotatedFrame(start, goal, bounds, n_waypoints)
    return CartesianFrame(bounds, n_waypoints)
