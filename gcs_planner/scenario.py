"""Scenario documents (SPEC §1), version 1: a pydantic v2 model with every default of the spec.

Lengths are scenario units, angles degrees. Unknown keys, NaN and infinite numbers are rejected;
:func:`load_scenario` / :meth:`Scenario.from_json` turn pydantic's errors into one
:class:`~gcs_planner.errors.ScenarioError` that names the field.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any, Literal, Protocol

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    SerializationInfo,
    SerializerFunctionWrapHandler,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_serializer,
    model_validator,
)

from gcs_planner import dem
from gcs_planner.errors import ScenarioError
from gcs_planner.geometry import point_zone_distance, vertical_weight

#: SPEC §7: ICEO "Shekel's foxholes", first two columns, as (a_i1, a_i2, c_i).
DEFAULT_SHEKEL_PEAKS: tuple[tuple[float, float, float], ...] = (
    (9.681, 0.667, 0.806), (9.400, 2.041, 0.517), (8.025, 9.152, 0.100),
    (2.196, 0.415, 0.908), (8.074, 8.777, 0.965), (7.650, 5.658, 0.669),
    (1.256, 3.605, 0.524), (8.314, 2.261, 0.902), (0.226, 8.858, 0.531),
    (7.305, 2.228, 0.876), (0.652, 7.027, 0.462), (2.699, 3.516, 0.491),
    (8.327, 3.897, 0.463), (2.132, 7.006, 0.714), (4.707, 5.579, 0.352),
    (8.304, 7.559, 0.869), (8.632, 4.409, 0.813), (4.887, 9.112, 0.811),
    (2.440, 6.686, 0.828), (6.306, 8.583, 0.964), (0.652, 2.343, 0.789),
    (5.558, 1.272, 0.360), (3.352, 7.549, 0.369), (8.798, 0.880, 0.992),
    (1.460, 8.057, 0.332), (0.432, 8.645, 0.817), (0.679, 2.800, 0.632),
    (4.263, 1.074, 0.883), (9.496, 4.830, 0.608), (4.138, 2.562, 0.326),
)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


Interval = Annotated[tuple[float, float], Field(description="[low, high]")]
#: ``[x, y]`` (on the terrain) or ``[x, y, z]`` (absolute height, terrain datum).
PointSpec = Annotated[list[float], Field(min_length=2, max_length=3)]


def _ordered(value: tuple[float, float], name: str) -> tuple[float, float]:
    if not value[0] < value[1]:
        raise ValueError(f"{name} must be [low, high] with low < high, got {list(value)}")
    return value


class Bounds(_Strict):
    """The mission space, an axis-aligned box (eqs. 13-14 use x and y)."""

    x: Interval
    y: Interval
    z: Interval = (0.0, 1.5)

    @field_validator("x", "y", "z")
    @classmethod
    def _check_order(cls, value: tuple[float, float]) -> tuple[float, float]:
        return _ordered(value, "interval")

    def contains_xy(self, x: float, y: float) -> bool:
        return self.x[0] <= x <= self.x[1] and self.y[0] <= y <= self.y[1]


class ShekelTerrain(_Strict):
    """Eq. (26): h(x, y) = sum_i scale / ((x - a_i1)^2 + (y - a_i2)^2 + c_i)."""

    kind: Literal["shekel"] = "shekel"
    scale: float = 0.1
    peaks: list[tuple[float, float, Annotated[float, Field(gt=0)]]] = Field(
        default_factory=lambda: list(DEFAULT_SHEKEL_PEAKS), min_length=1
    )


class GridTerrain(_Strict):
    """Heights on a regular grid, bilinear in between: ``heights[r][c]`` lies at
    (x0 + c dx, y0 + r dy)."""

    kind: Literal["grid"]
    origin: tuple[float, float]
    spacing: tuple[Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)]]
    heights: list[list[float]] = Field(min_length=2)

    @field_validator("heights")
    @classmethod
    def _rectangular(cls, rows: list[list[float]]) -> list[list[float]]:
        width = len(rows[0])
        if width < 2:
            raise ValueError("each row needs at least 2 heights")
        for r, row in enumerate(rows):
            if len(row) != width:
                raise ValueError(f"row {r} has {len(row)} heights, row 0 has {width}")
        return rows

    def extent(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """((x_min, x_max), (y_min, y_max)) covered by the grid."""
        x0, y0 = self.origin
        dx, dy = self.spacing
        return (x0, x0 + dx * (len(self.heights[0]) - 1)), (y0, y0 + dy * (len(self.heights) - 1))


class FlatTerrain(_Strict):
    kind: Literal["flat"]
    height: float = 0.0


class GeotiffTerrain(_Strict):
    """A real elevation raster (metres AMSL, any CRS), resampled onto SPEC §1's grid for the
    scenario's ``geo`` and ``bounds`` (gcs_planner.dem). ``path`` is relative to the scenario
    file (it is made absolute when the file is loaded, so a result names the DEM it used); in
    the service it names a file in the terrain directory."""

    kind: Literal["geotiff"]
    path: Annotated[str, Field(min_length=1, max_length=dem.MAX_PATH_CHARS)]
    band: Annotated[int, Field(ge=1)] = 1
    _file: dem.DemFile | None = PrivateAttr(None)
    _files: dem.TerrainFiles | None = PrivateAttr(None)
    _frame: tuple[Geo, Bounds] | None = PrivateAttr(None)

    @model_validator(mode="after")
    def _locate(self, info: ValidationInfo) -> GeotiffTerrain:
        files = (info.context or {}).get("terrain_files")
        located = dem.locate(self.path, files)
        if located is not None and files is not None and not files.confined:
            object.__setattr__(self, "path", str(located.path))
        self._file, self._files = located, files
        return self

    def grid(self) -> dem.DemGrid:
        """The resampled grid (cached per file content, band, geo and bounds); a DEM that
        cannot serve raises ScenarioError naming the field."""
        if self._file is None:
            raise ScenarioError("terrain.path", f"{self.path!r} is relative, and the scenario "
                                "was not read from a file it could be relative to: load it "
                                "with load_scenario(file), or give an absolute path")
        if self._frame is None:
            raise ScenarioError("terrain", "a geotiff terrain is resampled for a scenario's "
                                "geo and bounds: build it from the Scenario")
        try:
            return dem.load_grid(self._file, self.band, *self._frame)
        except dem.DemError as exc:
            raise ScenarioError(exc.field, exc.message) from None


TerrainSpec = Annotated[
    ShekelTerrain | GridTerrain | FlatTerrain | GeotiffTerrain, Field(discriminator="kind")
]


class Missile(_Strict):
    """A kill zone (eqs. 3-4): ball (3-D distance) or cylinder (horizontal distance)."""

    at: PointSpec
    radius: Annotated[float, Field(gt=0)] = 0.25
    shape: Literal["ball", "cylinder"] = "ball"


class Radar(_Strict):
    """A detection zone (eqs. 5-6); ``intensity`` is delta of eq. (5)."""

    at: PointSpec
    radius: Annotated[float, Field(gt=0)] = 0.75
    intensity: Annotated[float, Field(gt=0)] = 0.25
    shape: Literal["ball", "cylinder"] = "ball"


class Clearance(_Strict):
    """SPEC §1 ``limits.clearance`` (scenario units): the least height above the terrain and the
    least distance from every kill zone's surface that a flyable path keeps."""

    terrain: Annotated[float, Field(ge=0)] = 0.1
    zones: Annotated[float, Field(ge=0)] = 0.05


class Limits(_Strict):
    max_turn_deg: Annotated[float, Field(gt=0, le=180)] = 60.0
    slope: tuple[float, float] = (-1.0, 1.0)
    clearance: Clearance = Field(default_factory=Clearance)

    @field_validator("slope")
    @classmethod
    def _check_slope(cls, value: tuple[float, float]) -> tuple[float, float]:
        if not value[0] <= value[1]:
            raise ValueError(f"slope must be [alpha, beta] with alpha <= beta, got {list(value)}")
        return value


class Preferences(_Strict):
    """Table III: a run succeeds when f1 < path_length_ratio, f2 <= kill, f3 < radar and
    f4 < altitude."""

    path_length_ratio: Annotated[float, Field(gt=0)] = 1.5
    kill: Annotated[float, Field(ge=0)] = 0.0
    radar: Annotated[float, Field(ge=0)] = 30.0
    altitude: Annotated[float, Field(ge=0)] = 0.5


class PlannerSettings(_Strict):
    algorithm: str = "separate-jade-plus"
    coordinates: Literal["rotated", "cartesian"] = "rotated"
    waypoints: Annotated[int, Field(ge=3)] = 20
    dividing_points: Annotated[int, Field(ge=1)] = 6
    population: Annotated[int, Field(ge=4)] = 10
    generations: Annotated[int, Field(ge=1)] = 100
    seed: Annotated[int, Field(ge=0)] = 1
    auto_fixed_points: bool = True
    #: wall-clock budget (s) of planners that honour one (separate-jade-plus: past it the best
    #: path so far is returned); null: the planner's default
    time_budget_s: Annotated[float, Field(gt=0)] | None = None


class GeoOrigin(_Strict):
    lat: Annotated[float, Field(ge=-90, le=90)] = -35.363261
    lon: Annotated[float, Field(ge=-180, le=180)] = 149.16523
    alt_amsl_m: float = 584.0


class Geo(_Strict):
    origin: GeoOrigin = Field(default_factory=GeoOrigin)
    unit_m: Annotated[float, Field(gt=0)] = 100.0
    vertical_unit_m: Annotated[float, Field(gt=0)] = 100.0
    rotation_deg: float = 0.0


class MissionSettings(_Strict):
    autopilot: Literal["ardupilot", "px4"] = "ardupilot"
    altitude_frame: Literal["amsl", "relative", "terrain"] = "relative"
    takeoff_alt_m: Annotated[float, Field(gt=0)] = 20.0
    acceptance_radius_m: Annotated[float, Field(ge=0)] = 5.0
    speed_m_s: Annotated[float, Field(gt=0)] | None = None
    end: Literal["rtl", "land", "none"] = "rtl"
    final_alt_m: Annotated[float, Field(
        gt=0, description="Least height above the terrain of the last waypoint, metres, when "
        "the mission does not land there (end rtl or none): the planned goal lies on the "
        "ground (default 20).")] = 20.0


class Scenario(_Strict):
    """A planning problem: SPEC §1 version 1."""

    version: Literal[1] = 1
    name: str = "scenario"
    bounds: Bounds
    terrain: TerrainSpec = Field(default_factory=ShekelTerrain)
    start: PointSpec
    goal: PointSpec
    missiles: list[Missile] = Field(default_factory=list)
    radars: list[Radar] = Field(default_factory=list)
    vias: list[PointSpec] = Field(default_factory=list)
    limits: Limits = Field(default_factory=Limits)
    preferences: Preferences = Field(default_factory=Preferences)
    planner: PlannerSettings = Field(default_factory=PlannerSettings)
    geo: Geo = Field(default_factory=Geo)
    mission: MissionSettings = Field(default_factory=MissionSettings)

    @model_validator(mode="after")
    def _bind_terrain(self, info: ValidationInfo) -> Scenario:
        if isinstance(self.terrain, GeotiffTerrain):
            terrain = self.terrain.model_copy()  # its own copy: the frame is this scenario's
            terrain._frame = (self.geo, self.bounds)
            object.__setattr__(self, "terrain", terrain)
            if info.context is not None and terrain._file is not None:
                terrain.grid()  # a file given with its directory is read now, errors and all
        return self

    @property
    def geo_defaulted(self) -> bool:
        """True when ``geo`` or its origin was not given: the scenario plans in units, but its
        place on Earth is only the default (SPEC §6: nothing flies it unless forced)."""
        return "geo" not in self.model_fields_set or "origin" not in self.geo.model_fields_set

    @property
    def terrain_files(self) -> dem.TerrainFiles | None:
        """Where this scenario's geotiff path was looked up (None: nowhere, or no geotiff)."""
        return self.terrain._files if isinstance(self.terrain, GeotiffTerrain) else None

    @model_serializer(mode="wrap")
    def _dump(self, handler: SerializerFunctionWrapHandler,
              info: SerializationInfo) -> dict[str, Any]:
        # A defaulted geo (or origin) is left out, so that reading the document back knows it
        # was defaulted; every other default is written out.
        data: dict[str, Any] = handler(self)
        if "geo" not in self.model_fields_set:
            data.pop("geo", None)
        elif "origin" not in self.geo.model_fields_set and isinstance(data.get("geo"), dict):
            data["geo"].pop("origin", None)
        return data

    @model_validator(mode="after")
    def _check_geometry(self) -> Scenario:
        # checks that need the terrain's heights (vias against kill zones) are made when the
        # route is built: see check_vias
        if isinstance(self.terrain, GridTerrain):
            (gx0, gx1), (gy0, gy1) = self.terrain.extent()
            if gx0 > self.bounds.x[0] or gx1 < self.bounds.x[1] or gy0 > self.bounds.y[0] or (
                gy1 < self.bounds.y[1]
            ):
                raise ScenarioError(
                    "terrain.heights",
                    f"the grid covers x {[gx0, gx1]}, y {[gy0, gy1]} but bounds are "
                    f"x {list(self.bounds.x)}, y {list(self.bounds.y)}",
                )
        named = [("start", self.start), ("goal", self.goal)]
        named += [(f"vias.{k}", via) for k, via in enumerate(self.vias)]
        for field, point in named:
            if not self.bounds.contains_xy(point[0], point[1]):
                raise ScenarioError(
                    field,
                    f"{point[:2]} is outside bounds x {list(self.bounds.x)}, "
                    f"y {list(self.bounds.y)}",
                )
        if math.hypot(self.goal[0] - self.start[0], self.goal[1] - self.start[1]) == 0:
            raise ScenarioError("goal", "start and goal must differ horizontally")
        return self

    @classmethod
    def from_json(cls, text: str | bytes, *,
                  terrain_files: dem.TerrainFiles | None = None) -> Scenario:
        """Parse a scenario document; errors become one ScenarioError naming the field."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ScenarioError("", f"not valid JSON: {exc}") from None
        return cls.from_dict(data, terrain_files=terrain_files)

    @classmethod
    def from_dict(cls, data: Any, *, terrain_files: dem.TerrainFiles | None = None) -> Scenario:
        """Validate a scenario document. ``terrain_files`` says where a relative geotiff path
        is (and, confined, that nothing outside that directory may be read)."""
        context = None if terrain_files is None else {"terrain_files": terrain_files}
        try:
            return cls.model_validate(data, context=context)
        except ValidationError as exc:
            raise scenario_error_from(exc) from None

    def with_planner(self, **changes: Any) -> Scenario:
        """A copy with some planner settings replaced, validated like the original."""
        data = self.model_dump(mode="json")
        data["planner"].update({k: v for k, v in changes.items() if v is not None})
        return Scenario.from_dict(data, terrain_files=self.terrain_files)


class HeightField(Protocol):
    """What resolving points needs of a terrain (gcs_planner.terrain builds them)."""

    def height_at(self, x: float, y: float) -> float:
        ...


def resolve_point(point: list[float] | tuple[float, ...],
                  terrain: HeightField) -> tuple[float, float, float]:
    """``[x, y]`` -> (x, y, h(x, y)); ``[x, y, z]`` as given."""
    if len(point) == 3:
        return (float(point[0]), float(point[1]), float(point[2]))
    return (float(point[0]), float(point[1]), float(terrain.height_at(point[0], point[1])))


def check_vias(scenario: Scenario, terrain: HeightField) -> None:
    """Raise ScenarioError naming the first via that lies inside a kill zone widened by
    ``limits.clearance.zones`` (no flyable path passes through it). Made when a route is built,
    since vias and zone centres given as [x, y] need the terrain's heights."""
    if not scenario.vias or not scenario.missiles:
        return
    vias = np.array([resolve_point(v, terrain) for v in scenario.vias])
    centres = np.array([resolve_point(m.at, terrain) for m in scenario.missiles])
    weights = np.array([vertical_weight(m.shape) for m in scenario.missiles])
    radii = np.array([m.radius for m in scenario.missiles])
    margin = scenario.limits.clearance.zones
    gap = point_zone_distance(vias, centres, weights) - radii  # (vias, missiles)
    for k, m in zip(*np.nonzero(gap < margin), strict=True):
        via, shape = scenario.vias[k], scenario.missiles[m].shape
        if gap[k, m] <= 0:
            raise ScenarioError(f"vias.{k}", f"{via} lies inside the kill zone missiles.{m} "
                                f"({shape})")
        raise ScenarioError(f"vias.{k}", f"{via} lies {gap[k, m]:.4g} from the kill zone "
                            f"missiles.{m} ({shape}), less than limits.clearance.zones "
                            f"{margin:g}")


def scenario_error_from(exc: ValidationError) -> ScenarioError:
    """The first error of a pydantic ValidationError as a ScenarioError naming its field."""
    first = exc.errors(include_url=False)[0]
    loc = [str(p) for p in first["loc"] if not (isinstance(p, str) and p in _UNION_TAGS)]
    message = str(first["msg"])
    ctx_error = (first.get("ctx") or {}).get("error")
    if isinstance(ctx_error, ScenarioError):
        return ctx_error
    message = message.removeprefix("Value error, ")
    if first["type"] == "extra_forbidden":
        message = "unknown key"
    extra = len(exc.errors()) - 1
    if extra:
        message += f" (and {extra} more error{'s' if extra > 1 else ''})"
    return ScenarioError(".".join(loc), message)


_UNION_TAGS = {"shekel", "grid", "flat", "geotiff"}


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario file; a missing file or bad content raises ScenarioError."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError("", f"cannot read {path}: {exc.strerror}") from None
    return Scenario.from_json(text, terrain_files=dem.TerrainFiles(Path(path).absolute().parent))
