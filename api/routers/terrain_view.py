"""What the operator's page draws that needs the terrain: a hillshade image of a scenario's
terrain with contour lines (matplotlib and numpy, cached by content), and the altitude profile
along a path (the path's height, the terrain, the terrain plus the clearance the path must keep
there, and the kill and radar zones the track passes, with their vertical extent).

Both take the scenario as POST /plan does and check it the same way (api/validation), so that
the page shows what the planner will see; a geotiff terrain is read where the service reads it.
"""

from __future__ import annotations

import asyncio
import base64
import hashlib
import io
import json
import math
import threading
from collections import OrderedDict
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, Request, Response
from fastapi import Path as PathParam
from pydantic import BaseModel, Field, ValidationError

from api.conditional import conditional
from api.deps import ManagerDep, SettingsDep
from api.errors import InvalidInput, Issue, JobNotReadyError, issue
from api.logs import job_id_var
from api.settings import Settings
from api.validation import (
    JSON_MEDIA_TYPE,
    body_issues,
    check_media_type,
    parse_json,
    parse_scenario,
)
from gcs_planner.scenario import GeotiffTerrain, Scenario

router = APIRouter(tags=["page"])

#: Error answers an operation may give (problem+json bodies: api/openapi.py).
Responses = dict[int | str, dict[str, Any]]

#: Pixels along the longer side of a terrain image.
IMAGE_PX = 512
#: Terrain images kept (the most recently used).
CACHE_SIZE = 32
#: Samples along a profile, and the most a request may ask for.
PROFILE_SAMPLES = 600
MAX_PROFILE_SAMPLES = 4000
MAX_PATH_POINTS = 2000

_INVALID: Responses = {
    422: {"description": "Invalid input: `errors` lists every invalid field with its path."}}
_BODY: Responses = {413: {"description": "The body is larger than GCS_MAX_BODY_BYTES."},
         415: {"description": "The body is not JSON (Content-Type application/json, UTF-8)."}}


# -- terrain image ---------------------------------------------------------------------------------
class Extent(BaseModel):
    x: list[float] = Field(description="[low, high] east-west, scenario units.")
    y: list[float] = Field(description="[low, high] north-south, scenario units.")


class TerrainImage(BaseModel):
    """A scenario's terrain as an image to lay over its bounds."""

    image: str = Field(description="The PNG as a data: URL (hillshaded colour relief, contour "
                       "lines), north up, covering `extent` exactly.")
    key: str = Field(description="Content key of the image (same terrain, bounds and geo: "
                     "same key).")
    extent: Extent = Field(description="What the image covers: the scenario's bounds.")
    pixels: list[int] = Field(description="[width, height] of the image.")
    height_range: list[float] = Field(description="[least, greatest] terrain height over "
                                      "the bounds, scenario units.")
    height_range_m: list[float] | None = Field(description="The same in metres above mean "
                                               "sea level (null: the scenario gives no geo).")
    contour_interval: float | None = Field(description="Height between two contour lines, "
                                           "scenario units (null: flat, no lines).")
    vertical_exaggeration: float = Field(description="Of the hillshade, dimensionless.")


class TerrainRequest(BaseModel):
    """The parts of a scenario (SPEC §1) its terrain image depends on."""

    model_config = {"extra": "forbid"}

    bounds: dict[str, Any] = Field(description="Scenario bounds (SPEC §1).")
    terrain: dict[str, Any] | None = Field(None, description="Scenario terrain (SPEC §1; "
                                           "default shekel).")
    geo: dict[str, Any] | None = Field(None, description="Scenario geo (SPEC §1): heights in "
                                       "metres, and a geotiff's frame.")


_cache: OrderedDict[str, TerrainImage] = OrderedDict()
_cache_lock = threading.Lock()
#: matplotlib's pyplot-free API is safe per figure; one render at a time keeps memory bounded
_render_lock = threading.Lock()


def _terrain_scenario(request: TerrainRequest, settings: Settings) -> Scenario:
    """The request as a scenario (start and goal at opposite corners), checked as POST /plan
    checks one; issues are placed at the request's own fields."""
    data: dict[str, Any] = {"name": "terrain", "bounds": request.bounds}
    for key in ("terrain", "geo"):
        if getattr(request, key) is not None:
            data[key] = getattr(request, key)
    try:
        b = Scenario.model_validate({"bounds": request.bounds, "start": [0, 0],
                                     "goal": [1, 1]}).bounds
    except Exception:
        b = None  # the full check below names the field
    if b is not None:
        data["start"], data["goal"] = [b.x[0], b.y[0]], [b.x[1], b.y[1]]
    else:
        data["start"], data["goal"] = [0.0, 0.0], [1.0, 1.0]
    try:
        return parse_scenario(data, settings)
    except InvalidInput as exc:
        kept = [i for i in exc.issues if len(i.loc) < 2 or i.loc[1] in ("bounds", "terrain",
                                                                           "geo", "body")]
        raise InvalidInput(kept or exc.issues) from None


def _cache_key(scenario: Scenario) -> str:
    doc = scenario.model_dump(mode="json", include={"bounds", "terrain", "geo"})
    doc["geo_given"] = not scenario.geo_defaulted
    if isinstance(scenario.terrain, GeotiffTerrain):  # the file's state is part of the key
        files = scenario.terrain_files
        path = Path(scenario.terrain.path)
        if files is not None and files.root is not None and not path.is_absolute():
            path = files.root / path
        try:
            stat = path.stat()
            doc["file"] = [str(path), stat.st_mtime_ns, stat.st_size]
        except OSError:
            doc["file"] = None
    text = json.dumps(doc, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(f"terrain-image-1:{IMAGE_PX}:{text}".encode()).hexdigest()[:32]


def render_terrain(scenario: Scenario, *, long_side_px: int = IMAGE_PX) -> TerrainImage:
    """The hillshade image of ``scenario``'s terrain over its bounds (cached by content)."""
    key = _cache_key(scenario)
    with _cache_lock:
        if key in _cache:
            _cache.move_to_end(key)
            return _cache[key]
    with _render_lock:
        image = _render(scenario, key, long_side_px)
    with _cache_lock:
        _cache[key] = image
        while len(_cache) > CACHE_SIZE:
            _cache.popitem(last=False)
    return image


def _nice_step(span: float, lines: int = 10) -> float:
    raw = span / lines
    exponent = math.floor(math.log10(raw))
    for factor in (1.0, 2.0, 2.5, 5.0, 10.0):
        if factor * 10**exponent >= raw:
            return float(factor * 10**exponent)
    return float(10 ** (exponent + 1))


def _render(scenario: Scenario, key: str, long_side_px: int) -> TerrainImage:
    from matplotlib import colormaps
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import LightSource, ListedColormap
    from matplotlib.figure import Figure

    from gcs_planner.terrain import terrain_from_spec

    b = scenario.bounds
    (x0, x1), (y0, y1) = b.x, b.y
    aspect = (x1 - x0) / (y1 - y0)
    width = long_side_px if aspect >= 1 else max(16, round(long_side_px * aspect))
    height = long_side_px if aspect < 1 else max(16, round(long_side_px / aspect))
    dx, dy = (x1 - x0) / width, (y1 - y0) / height
    xs = x0 + dx * (np.arange(width) + 0.5)
    ys = y0 + dy * (np.arange(height) + 0.5)
    terrain = terrain_from_spec(scenario.terrain)
    X, Y = np.meshgrid(xs, ys)
    Z = np.asarray(terrain.height(X, Y), dtype=np.float64)  # row 0 = southern edge
    lo, hi = float(Z.min()), float(Z.max())
    geo = scenario.geo
    # heights and distances in the same unit for the shading: metres through geo
    zm = Z * geo.vertical_unit_m
    span = hi - lo
    # colours and relief from the bulk of the map, so that one sharp peak does not flatten
    # the rest: the 2nd-98th percentile of heights, the 90th percentile of slopes
    low, high = (float(v) for v in np.percentile(Z, [2.0, 98.0]))
    if high - low < 0.05 * span:
        low, high = lo, hi
    slope = np.hypot(*np.gradient(zm, dy * geo.unit_m, dx * geo.unit_m))
    typical = float(np.percentile(slope, 90.0)) if slope.size else 0.0
    exaggeration = float(np.clip(0.5 / typical, 1.0, 30.0)) if typical > 0 else 1.0
    # the land part of matplotlib's 'terrain' map, lightened so that zones and paths stand out
    land = colormaps["terrain"](np.linspace(0.25, 0.95, 256))
    land[:, :3] = 0.3 + 0.7 * land[:, :3]
    cmap = ListedColormap(land)
    norm = np.clip((Z - low) / (high - low), 0.0, 1.0) if span > 0 else np.full_like(Z, 0.3)
    shaded = cmap(norm)
    if span > 0:  # shade_rgb takes row 0 as the northern edge: flipped before and after
        shaded = LightSource(azdeg=315, altdeg=45).shade_rgb(
            shaded[::-1, :, :3], zm[::-1], fraction=1.0, blend_mode="soft",
            vert_exag=exaggeration, dx=dx * geo.unit_m, dy=dy * geo.unit_m)[::-1]
    figure = Figure(figsize=(width / 100, height / 100), dpi=100)
    FigureCanvasAgg(figure)
    axes = figure.add_axes((0.0, 0.0, 1.0, 1.0))
    axes.set_axis_off()
    axes.imshow(shaded, origin="lower", extent=(x0, x1, y0, y1), interpolation="bilinear",
                aspect="auto")
    step: float | None = None
    if span > 1e-9:
        step = _nice_step(max(high - low, 0.25 * span), 12)
        first = math.ceil(lo / step) * step
        levels = np.arange(first, hi, step)
        if len(levels):
            axes.contour(X, Y, Z, levels=levels, colors="#3b3024", linewidths=0.5, alpha=0.45)
    axes.set_xlim(x0, x1)
    axes.set_ylim(y0, y1)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=100)
    png = base64.b64encode(buffer.getvalue()).decode("ascii")
    metres = None
    if not scenario.geo_defaulted:
        metres = [geo.origin.alt_amsl_m + lo * geo.vertical_unit_m,
                  geo.origin.alt_amsl_m + hi * geo.vertical_unit_m]
    return TerrainImage(image=f"data:image/png;base64,{png}", key=key,
                        extent=Extent(x=[x0, x1], y=[y0, y1]), pixels=[width, height],
                        height_range=[lo, hi], height_range_m=metres, contour_interval=step,
                        vertical_exaggeration=round(exaggeration, 3))


_SCENARIO_PARTS_BODY = {"requestBody": {"required": True, "content": {JSON_MEDIA_TYPE: {
    "schema": {"$ref": "#/components/schemas/TerrainRequest"},
    "example": {"bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.5]},
                "terrain": {"kind": "shekel"}}}}}}


@router.post("/scenario/terrain", response_model=TerrainImage, operation_id="terrain_image",
             summary="The terrain as an image", openapi_extra=_SCENARIO_PARTS_BODY,
             responses={**_BODY, **_INVALID,
                        304: {"description": "Not modified: If-None-Match names this "
                                             "image's ETag."}})
async def terrain_image(request: Request, settings: SettingsDep) -> Response:
    """A hillshade with contour lines of the terrain over the bounds (a whole scenario may be
    sent: only bounds, terrain and geo matter). Cached by content; ETag = the image's key."""
    check_media_type(request.headers.get("content-type"), (JSON_MEDIA_TYPE,))
    data = await asyncio.to_thread(parse_json, await request.body())
    if isinstance(data, dict) and {"bounds", "start"} <= set(data):
        data = {k: data[k] for k in ("bounds", "terrain", "geo") if k in data}
    try:
        parts = TerrainRequest.model_validate(data)
    except ValidationError as exc:
        raise InvalidInput(body_issues(exc)) from None
    scenario = await asyncio.to_thread(_terrain_scenario, parts, settings)
    image = await asyncio.to_thread(render_terrain, scenario)
    return conditional(request, image.model_dump_json().encode(), "application/json")


# -- altitude profile ------------------------------------------------------------------------------
class ProfileZone(BaseModel):
    """A kill zone the track passes under, over or through (gcs_planner.plot.Crossing): its
    vertical extent, widened by limits.clearance.zones, above the samples it spans."""

    kind: str = Field(description="`missiles` (kill zones).")
    index: int = Field(description="Index into the scenario's missiles.")
    shape: str = Field(description="`ball` or `cylinder`.")
    relation: str = Field(description="How the path passes it: `over`, `under` or `through`.")
    where: list[int] = Field(description="Samples (indices into `distance`) the zone spans.")
    bottom: list[float] = Field(description="The zone's lowest height there, clearance "
                                "included, never below the terrain, scenario units.")
    top: list[float] = Field(description="Its highest height there, scenario units.")


class Profile(BaseModel):
    """The altitude profile along a path's horizontal track, in scenario units."""

    distance: list[float] = Field(description="Horizontal distance along the track of each "
                                  "sample, scenario units.")
    x: list[float] = Field(description="x of each sample, scenario units.")
    y: list[float] = Field(description="y of each sample, scenario units.")
    z: list[float] = Field(description="The path's height at each sample, scenario units.")
    ground: list[float] = Field(description="Terrain height under each sample, scenario "
                                "units.")
    required: list[float] = Field(description="Clearance the path must keep above the terrain "
                                  "there (SPEC §1: min(terrain, s d)), scenario units.")
    vertices: list[float] = Field(description="Distance along the track of each path point.")
    fixed: list[float] = Field(description="Distance along the track of each fixed point.")
    zones: list[ProfileZone] = Field(description="Kill zones the track passes.")
    bounds_z: list[float] = Field(description="bounds.z, scenario units.")
    unit_m: float = Field(description="geo.unit_m: metres per horizontal unit.")
    vertical_unit_m: float = Field(description="geo.vertical_unit_m: metres per vertical "
                                   "unit.")
    alt_amsl_m: float = Field(description="geo.origin.alt_amsl_m: metres AMSL of z = 0.")
    geo_defaulted: bool = Field(description="The scenario gives no geo origin (metres are "
                                "those of the default geo).")


class ProfileRequest(BaseModel):
    model_config = {"extra": "forbid"}

    scenario: dict[str, Any] = Field(description="The scenario (SPEC §1), as POST /plan takes "
                                     "it.")
    path: Annotated[list[Annotated[list[float], Field(min_length=3, max_length=3)]],
                    Field(min_length=2, max_length=MAX_PATH_POINTS)] = Field(
        description="[x, y, z] points, start first, scenario units.")
    fixed_points: list[Annotated[list[float], Field(min_length=3, max_length=3)]] = Field(
        default_factory=list, max_length=MAX_PATH_POINTS,
        description="The path's intermediate fixed points (vias and IFs), scenario units.")
    samples: int = Field(PROFILE_SAMPLES, ge=10, le=MAX_PROFILE_SAMPLES,
                         description="Samples along the track (path points come on top).")


def _round(values: Any) -> list[float]:
    return [float(f"{v:.6g}") for v in np.asarray(values, dtype=np.float64).tolist()]


def compute_profile(scenario: Scenario, path: Any, fixed_points: Any = (),
                    samples: int = PROFILE_SAMPLES) -> Profile:
    """The altitude profile of ``path`` (n, 3) over ``scenario`` (gcs_planner.plot's, as the
    CLI draws it), with each sample's x and y for the map."""
    from gcs_planner.evaluation import Problem
    from gcs_planner.plot import track_profile

    P = np.asarray(path, dtype=np.float64).reshape(-1, 3)
    fixed = np.asarray(fixed_points, dtype=np.float64).reshape(-1, 3)
    problem = Problem.from_scenario(scenario)
    if len(fixed):
        problem = problem.with_fixed_points(fixed)
    track = track_profile(problem, P, samples=samples)
    x = np.interp(track.along, track.waypoints, P[:, 0])
    y = np.interp(track.along, track.waypoints, P[:, 1])
    zones = [ProfileZone(kind="missiles", index=c.missile, shape=c.shape, relation=c.relation,
                         where=[int(k) for k in c.where], bottom=_round(c.bottom),
                         top=_round(c.top)) for c in track.crossings]
    fixed_s = [float(track.waypoints[k]) for k in range(len(P))
               if len(fixed) and np.any(np.all(np.isclose(fixed, P[k], rtol=0, atol=1e-9),
                                               axis=1))]
    geo = scenario.geo
    return Profile(
        distance=_round(track.along), x=_round(x), y=_round(y), z=_round(track.z),
        ground=_round(track.terrain), required=_round(track.required),
        vertices=_round(track.waypoints), fixed=_round(fixed_s), zones=zones,
        bounds_z=[float(problem.bounds[2, 0]), float(problem.bounds[2, 1])],
        unit_m=geo.unit_m, vertical_unit_m=geo.vertical_unit_m,
        alt_amsl_m=geo.origin.alt_amsl_m, geo_defaulted=scenario.geo_defaulted)


_PROFILE_BODY = {"requestBody": {"required": True, "content": {JSON_MEDIA_TYPE: {
    "schema": {"$ref": "#/components/schemas/ProfileRequest"}}}}}


def _under(prefix: str, issues: list[Issue]) -> list[Issue]:
    """Issues of a nested document placed under ``body.prefix``."""
    return [issue(["body", prefix, *i.loc[1:]] if i.loc[:1] == ["body"] else i.loc, i.msg,
                  i.type) for i in issues]


@router.post("/scenario/profile", response_model=Profile, operation_id="path_profile",
             summary="The altitude profile of a path", openapi_extra=_PROFILE_BODY,
             responses={**_BODY, **_INVALID})
async def path_profile(request: Request, settings: SettingsDep) -> Profile:
    """Heights along the horizontal track of any path over a scenario: what the page draws
    while a plan runs (GET /plan/{id}/profile gives a finished job's)."""
    check_media_type(request.headers.get("content-type"), (JSON_MEDIA_TYPE,))
    data = await asyncio.to_thread(parse_json, await request.body())
    try:
        body = ProfileRequest.model_validate(data)
    except ValidationError as exc:
        raise InvalidInput(body_issues(exc)) from None

    def compute() -> Profile:
        try:
            scenario = parse_scenario(body.scenario, settings)
        except InvalidInput as exc:
            raise InvalidInput(_under("scenario", exc.issues)) from None
        return compute_profile(scenario, body.path, body.fixed_points, body.samples)

    return await asyncio.to_thread(compute)


JobId = Annotated[str, PathParam(description="The job's id.", max_length=64)]


@router.get("/plan/{job_id}/profile", response_model=Profile, operation_id="plan_profile",
            summary="The altitude profile of a job's path",
            responses={304: {"description": "Not modified (If-None-Match)."},
                       404: {"description": "No job with this id."},
                       409: {"description": "The job has no result (yet)."}})
async def plan_profile(request: Request, job_id: JobId, manager: ManagerDep) -> Response:
    """The profile of the job's result: its path, fixed points and scenario."""
    job_id_var.set(job_id)
    record, _ = await manager.get(job_id)
    if record.result is None:
        raise JobNotReadyError(f"job {job_id} is {record.status} and has no result")
    result = record.result

    def compute() -> bytes:
        from gcs_planner.result import PlanResult

        parsed = PlanResult.from_dict(result)
        profile = compute_profile(parsed.scenario, parsed.path, parsed.fixed_points)
        return profile.model_dump_json().encode()

    return conditional(request, await asyncio.to_thread(compute), "application/json")
