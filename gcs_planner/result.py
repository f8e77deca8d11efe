"""Planning results (SPEC §3, version 1) and per-generation progress reports.

The documents are pydantic v2 models: :class:`ResultDocument` is the result JSON, validated on
the way out (:meth:`PlanResult.to_dict`) and on the way in (:meth:`PlanResult.from_dict`);
:class:`Progress` is what a planner reports after each generation. The service's response
models reuse both, so the API documents exactly what the library writes.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from gcs_planner.dem import TerrainFiles
from gcs_planner.errors import ResultError
from gcs_planner.scenario import GeotiffTerrain, Scenario, scenario_error_from

_DOC = ConfigDict(frozen=True, extra="forbid", ser_json_inf_nan="null")

#: A non-finite value (an overflow) is written as null: JSON has no infinity.
Number = float | None


class Metrics(BaseModel):
    """The global functions (eqs. 2-14) of a path with the scenario's N_d dividing points.
    Preferences (f1-f4) are dimensionless or in scenario units; constraints (g1-g4) count
    violations, 0 for a feasible path. null: not finite or not computed."""

    model_config = _DOC

    path_length_ratio: Number = Field(
        None, description="f1, eq. (2): path length over the straight start-goal distance "
        "(dimensionless, >= 1). Success needs it below preferences.path_length_ratio.")
    kill: Number = Field(
        None, description="f2, eqs. (3)-(4): summed kill probability over the dividing points "
        "(dimensionless). Success needs it at most preferences.kill (0 by default).")
    radar: Number = Field(
        None, description="f3, eqs. (5)-(6): summed radar detection over the dividing points "
        "(dimensionless). Success needs it below preferences.radar.")
    altitude: Number = Field(
        None, description="f4, eq. (7): mean height above the terrain of the waypoints after "
        "the start, in scenario units. Success needs it below preferences.altitude.")
    turn_violations: int | None = Field(
        None, description="g1, eq. (9): turns sharper than limits.max_turn_deg (count).")
    slope_violations: int | None = Field(
        None, description="g2, eq. (10): segments steeper than limits.slope (count).")
    terrain_violations: int | None = Field(
        None, description="g3, eqs. (11)-(12): dividing points below the terrain plus its "
        "required clearance (count).")
    map_violations: int | None = Field(
        None, description="g4, eqs. (13)-(14): waypoints outside bounds.x, bounds.y (count).")


#: The metric names, in the order of the evaluation's columns: the one list of them.
METRIC_KEYS: tuple[str, ...] = tuple(Metrics.model_fields)
MetricName = Literal[
    "path_length_ratio", "kill", "radar", "altitude",
    "turn_violations", "slope_violations", "terrain_violations", "map_violations",
]


Point3 = Annotated[list[float], Field(min_length=3, max_length=3,
                                      description="[x, y, z] in scenario units.")]


class Progress(BaseModel):
    """What a planner reports after each generation: the best path kept so far."""

    model_config = ConfigDict(frozen=True, extra="forbid", ser_json_inf_nan="null")

    generation: int = Field(ge=0, description="Generations done (1-based; 0 before the first).")
    generations: int = Field(ge=0, description="Generations the run does at most.")
    metrics: Metrics = Field(description="Global metrics of the best path so far.")
    success: bool = Field(description="The best path so far meets every constraint and "
                          "preference (SPEC §2.12).")
    feasible: bool = Field(description="The best path so far meets every constraint.")
    elapsed_s: float = Field(description="Seconds since the run started.")
    path: list[Point3] | None = Field(
        None, description="The best path so far, Cartesian in scenario units, start first and "
        "goal last, its fixed points included (null: the planner does not report it). The "
        "operator's page draws it as the run improves it.")


class Convergence(BaseModel):
    """SPEC §2.12: the first generation (1-based) whose selected path meets the constraints
    (G_c), also PLR and PKill (G_s), also RRD and FA (G_t); null: never."""

    model_config = _DOC

    constraints: int | None = Field(None, description="G_c (generation).")
    primary: int | None = Field(None, description="G_s (generation).")
    all: int | None = Field(None, description="G_t (generation).")


class HistoryEntry(BaseModel):
    """The kept path after one generation."""

    model_config = _DOC

    generation: int = Field(description="Generation (1-based).")
    path_length_ratio: Number = Field(None, description="f1 (dimensionless).")
    kill: Number = Field(None, description="f2 (dimensionless).")
    radar: Number = Field(None, description="f3 (dimensionless).")
    altitude: Number = Field(None, description="f4 (scenario units).")
    violations: int | None = Field(None, description="g1 + g2 + g3 + g4 (count).")


class Verification(BaseModel):
    """The dense check of the returned path (SPEC §3), independent of N_d
    (gcs_planner.verification): exact segment-to-zone distances, the height above the terrain
    along every segment against the clearance required there, bounded safely between samples,
    and whether every point lies inside bounds. Lengths in scenario units.

    Beside the fields below it reports where: ``kill_zone_margin`` (kill_zone_clearance minus
    limits.clearance.zones), ``nearest_missile_shape``, ``kill_zone_segment`` (segment k runs
    from path point k to k + 1) and ``kill_zone_point``; ``zones_violated`` (every missile
    nearer than the zones clearance, nearest first); ``terrain_clearance_segment`` and
    ``_point``; ``terrain_margin`` (least height above the terrain minus the clearance required
    there, min(terrain, s d(p)), over the whole path: >= 0 when kept), its ``_segment``,
    ``_point`` and ``_required``; ``outside_point`` (the first point outside bounds);
    ``required_zone_clearance``, ``required_terrain_clearance``; and ``metres``, the figures
    in metres when the scenario gives geo (heights by vertical_unit_m, distances to cylinders
    by unit_m, to balls by the smaller unit), else null."""

    model_config = ConfigDict(frozen=True, extra="allow", ser_json_inf_nan="null")

    collision_free: bool = Field(
        description="True only when every clearance is at least limits.clearance and the path "
        "lies inside bounds.")
    kill_zone_clearance: Number = Field(
        None, description="Least distance from the path to a kill zone's surface, scenario "
        "units (null: no kill zones).")
    nearest_missile: int | None = Field(
        None, description="Index into missiles of the zone at that distance (null: none).")
    terrain_clearance: Number = Field(
        None, description="Least height above the terrain where the full terrain clearance "
        "applies (beyond the ramps at the start, goal and fixed points), a safe lower bound, "
        "scenario units.")
    terrain_step: Number = Field(
        None, description="Horizontal sampling step of the terrain check, scenario units "
        "(null: flat ground, no sampling needed).")
    terrain_error_bound: Number = Field(
        None, description="How far the terrain may rise above the sampled clearance between "
        "samples: the most the safe terrain figures lie below the true ones, scenario units.")
    terrain_samples: int | None = Field(None, description="Terrain samples checked (count).")
    inside_bounds: bool | None = Field(
        None, description="Every path point lies inside bounds (x, y and z).")


class DemSource(BaseModel):
    """The DEM a geotiff terrain was resampled from when the path was planned (and verified)."""

    model_config = ConfigDict(frozen=True, extra="allow", ser_json_inf_nan="null")

    path: str = Field(description="terrain.path as planned (the file's name in the service's "
                      "terrain directory, or its path for the command line).")
    band: int = Field(description="terrain.band.")
    sha256: str = Field(description="SHA-256 of the file's content then, as GET /terrain lists "
                        "it: a name may later hold another DEM, this says which one was used.")
    crs: str = Field(description="The raster's CRS.")
    pixel_m: float = Field(description="The raster's smaller pixel side, metres (the grid's "
                           "spacing).")
    error_bound_m: float = Field(description="How far the grid's bilinear surface may lie "
                                 "from the raster's between nodes, metres (docs/terrain.md).")


class ResultDocument(BaseModel):
    """The planning result, SPEC §3 JSON (version 1). ``input`` is the scenario as planned,
    every default filled in, so that a result alone is enough to build and upload its
    mission. Planner-specific extras (e.g. ``plus``) may follow."""

    model_config = ConfigDict(frozen=True, extra="allow", ser_json_inf_nan="null")

    version: Literal[1] = Field(description="Result format version.")
    scenario: str = Field("scenario", description="The scenario's name.")
    algorithm: str = Field(description="The planner that ran (planner.algorithm).")
    seed: int | None = Field(None, description="The seed of the run (planner.seed).")
    parameters: dict[str, int] = Field(
        default_factory=dict,
        description="N_w (waypoints, as planned), N_d (dividing_points), N_p (population), "
        "generations (as run).")
    success: bool = Field(False, description="Every constraint and preference met (SPEC "
                          "§2.12).")
    feasible: bool = Field(False, description="Every constraint met.")
    flyable: bool | None = Field(
        None, description="success and verification.collision_free: what a ground station may "
        "fly and what an upload needs without force (null: not assessed).")
    unflyable_reasons: list[str] | None = Field(
        None, description="Why the path is not flyable, one line each naming the zone, the "
        "clearance or the preference and where; the first is the headline. Empty when "
        "flyable (null: not assessed).")
    path: list[Point3] = Field(
        min_length=2, description="The path, Cartesian in scenario units, start first and goal "
        "last, every fixed point included.")
    fixed_points: list[Point3] = Field(
        default_factory=list, description="Intermediate fixed points (vias and automatic IF) "
        "the path passes through, scenario units.")
    metrics: Metrics = Field(description="The global functions of the path.")
    convergence: Convergence = Field(default_factory=Convergence,
                                     description="G_c, G_s, G_t (SPEC §2.12).")
    history: list[HistoryEntry] = Field(default_factory=list,
                                        description="The kept path after each generation.")
    elapsed_s: float = Field(0.0, description="Wall time of the whole plan, seconds.")
    stopped_early: bool = Field(False, description="The run was asked to stop (cancelled) and "
                                "this is its best path so far.")
    verification: Verification | None = Field(
        None, description="The dense check of the path (null: not checked).")
    dem: DemSource | None = Field(
        None, description="The DEM the terrain was resampled from (terrain kind geotiff; "
        "null for every other terrain).")
    input: Scenario = Field(description="The scenario as planned, defaults filled in "
                            "(SPEC §1; a geo or geo.origin the scenario did not give is left "
                            "out, so reading it back still knows).")
    geo_defaulted: bool = Field(
        False, description="The scenario gave no geo origin: it was planned in units at the "
        "default origin, which nothing may fly without force (SPEC §6).")


#: The headline of a result that carries no assessment (``flyable`` null: written before it).
NOT_ASSESSED = "not assessed"
#: The headline of a result that says it is not flyable and gives no reason (an edited one).
NO_REASON = "not flyable, no reason given"


def headline(flyable: bool | None, reasons: Sequence[str] | None) -> str:
    """A result's verdict in one line, in the words every report uses (``gcs-planner plan``'s
    summary, the plot's title, the service's ``unflyable_reason``, ``scripts/curl/plan.sh``):
    ``flyable``, ``not assessed``, or the first reason it is not flyable."""
    if flyable:
        return "flyable"
    if flyable is None:
        return NOT_ASSESSED
    return reasons[0] if reasons else NO_REASON


#: Result fields written only when set.
OPTIONAL_FIELDS = ("verification", "flyable", "unflyable_reasons", "dem")


def dem_source(scenario: Scenario) -> dict[str, Any] | None:
    """What a result records of the DEM its scenario's geotiff terrain is read from (the
    result's ``dem``); None for every other terrain."""
    terrain = scenario.terrain
    if not isinstance(terrain, GeotiffTerrain):
        return None
    grid = terrain.grid()  # the grid planned over: cached by the file's content
    return DemSource(path=terrain.path, band=terrain.band, sha256=grid.sha256, crs=grid.crs,
                     pixel_m=grid.pixel_m, error_bound_m=grid.error_bound_m).model_dump()


@dataclass(frozen=True)
class PlanResult:
    """The best path a run found over all its generations, with how it got there."""

    scenario: Scenario
    algorithm: str
    seed: int
    parameters: dict[str, int]
    success: bool
    feasible: bool
    path: list[list[float]]
    fixed_points: list[list[float]]
    metrics: dict[str, float]
    convergence: dict[str, int | None]
    history: list[dict[str, float]]
    elapsed_s: float
    stopped_early: bool = False
    #: the dense check of the path (gcs_planner.verification.Verification.to_dict)
    verification: dict[str, Any] | None = None
    #: set by the flyability check (SPEC §3): success and collision_free, with the reasons
    flyable: bool | None = None
    unflyable_reasons: list[str] | None = None
    #: the DEM of a geotiff terrain as planned over (:func:`dem_source`), its content's hash
    dem: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def document(self) -> ResultDocument:
        """The result as its validated SPEC §3 document."""
        values: dict[str, Any] = {
            "version": 1,
            "scenario": self.scenario.name,
            "algorithm": self.algorithm,
            "seed": self.seed,
            "parameters": self.parameters,
            "success": self.success,
            "feasible": self.feasible,
            "path": self.path,
            "fixed_points": self.fixed_points,
            "metrics": self.metrics,
            "convergence": self.convergence,
            "history": self.history,
            "elapsed_s": self.elapsed_s,
            "stopped_early": self.stopped_early,
            "input": self.scenario,
            "geo_defaulted": self.scenario.geo_defaulted,
        }
        for name in OPTIONAL_FIELDS:
            if getattr(self, name) is not None:
                values[name] = getattr(self, name)
        try:
            return ResultDocument.model_validate({**self.extra, **values})
        except ValidationError as exc:
            raise _result_error(exc) from None

    def to_dict(self) -> dict[str, Any]:
        """The SPEC §3 document as plain JSON types (non-finite numbers as null)."""
        doc: dict[str, Any] = json.loads(self.document().model_dump_json())
        for name in OPTIONAL_FIELDS:
            if doc.get(name) is None:
                doc.pop(name, None)
        return doc

    def to_json(self, *, indent: int | None = 1) -> str:
        return json.dumps(self.to_dict(), indent=indent)

    @classmethod
    def from_dict(cls, doc: Any, *, terrain_files: TerrainFiles | None = None) -> PlanResult:
        """A result read back from its document; ResultError names the offending field.
        ``terrain_files``: where its scenario's geotiff path is (Scenario.from_dict)."""
        if not isinstance(doc, dict):
            raise ResultError("a result document must be a JSON object")
        if doc.get("version") != 1:
            raise ResultError(f"version: unsupported result version {doc.get('version')!r}")
        try:
            parsed = ResultDocument.model_validate(
                doc, context=None if terrain_files is None else {"terrain_files": terrain_files})
        except ValidationError as exc:
            raise _result_error(exc) from None
        values = parsed.model_dump(mode="json", exclude={"input"})
        scenario = parsed.input
        known = set(ResultDocument.model_fields)
        return cls(
            scenario=scenario,
            algorithm=parsed.algorithm,
            seed=parsed.seed if parsed.seed is not None else scenario.planner.seed,
            parameters=dict(parsed.parameters),
            success=parsed.success,
            feasible=parsed.feasible,
            path=[list(p) for p in parsed.path],
            fixed_points=[list(p) for p in parsed.fixed_points],
            metrics={k: v for k, v in values["metrics"].items() if k in doc["metrics"]},
            convergence=values["convergence"],
            history=[{k: v for k, v in h.items() if v is not None} for h in values["history"]],
            elapsed_s=parsed.elapsed_s,
            stopped_early=parsed.stopped_early,
            verification=values["verification"],
            flyable=parsed.flyable,
            unflyable_reasons=parsed.unflyable_reasons,
            dem=values["dem"],
            extra={k: v for k, v in doc.items() if k not in known},
        )


def _result_error(exc: ValidationError) -> ResultError:
    """The first error of a result document's validation, naming its field."""
    first = exc.errors(include_url=False)[0]
    loc = [str(p) for p in first["loc"]]
    if loc and loc[0] == "input":
        inner = scenario_error_from(exc)
        return ResultError(f"input.{inner.field.removeprefix('input.')}: {inner.message}")
    extra = len(exc.errors()) - 1
    message = str(first["msg"]).removeprefix("Value error, ")
    if first["type"] == "missing":
        message = "missing from the result document"
    if extra:
        message += f" (and {extra} more error{'s' if extra > 1 else ''})"
    return ResultError(f"{'.'.join(loc)}: {message}" if loc else message)


def load_result(path: str | Path) -> PlanResult:
    """Read a result file written by ``gcs-planner plan``."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ResultError(f"cannot read {path}: {exc.strerror}") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ResultError(f"{path} is not valid JSON: {exc}") from None
    return PlanResult.from_dict(doc)
