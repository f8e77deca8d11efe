"""Scenarios for the operator's page: the committed scenario files (read only, by name from one
directory, never by path), a job's scenario, and GeoJSON / QGroundControl imports turned into
SPEC §1 scenarios without planning them. The terrain image and the altitude profile are in
:mod:`api.routers.terrain_view`."""

from __future__ import annotations

import asyncio
import json
import re
import threading
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Request, Response
from fastapi import Path as PathParam
from pydantic import BaseModel, Field

from api.conditional import conditional
from api.deps import ManagerDep, SettingsDep
from api.errors import InvalidInput, JobNotFoundError, issue, loc_of
from api.logs import job_id_var
from api.routers import terrain_view
from api.settings import Settings
from api.validation import GEOJSON_MEDIA_TYPE, JSON_MEDIA_TYPE, check_media_type, parse_json
from gcs_planner.errors import ScenarioError

router = APIRouter(tags=["page"])

#: Error answers an operation may give (problem+json bodies: api/openapi.py).
Responses = dict[int | str, dict[str, Any]]
router.include_router(terrain_view.router)

#: The source tree's scenarios/, the default GCS_SCENARIO_DIR when the service runs from one.
SOURCE_SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
#: A scenario's name: its file name without ``.json``; nothing else is ever opened.
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")
#: The most files listed (a directory with more lists the first, by name).
MAX_FILES = 500
#: The largest scenario file read, bytes.
MAX_FILE_BYTES = 5_000_000

_NOT_FOUND: Responses = {
    404: {"description": "No scenario of this name in the scenario directory."}}
_INVALID: Responses = {422: {"description": "Invalid input: `errors` lists every invalid field."}}
_BODY: Responses = {413: {"description": "The body is larger than GCS_MAX_BODY_BYTES."},
         415: {"description": "The body is not of an accepted media type."}}


class ScenarioFile(BaseModel):
    """One committed scenario, summarised."""

    name: str = Field(description="Its name in GET /scenarios/{name} (the file name without "
                      ".json).")
    title: str | None = Field(description="The scenario's own `name` (null: unreadable file).")
    missiles: int = Field(description="Kill zones (count).")
    cylinders: int = Field(description="Kill zones that are cylinders (count).")
    radars: int = Field(description="Radars (count).")
    vias: int = Field(description="Vias (count).")
    terrain: str | None = Field(description="terrain.kind (shekel by default).")
    geo: bool = Field(description="The file gives a geo origin (it can be flown without "
                      "force).")
    algorithm: str | None = Field(description="planner.algorithm, when the file names one.")
    error: str | None = Field(None, description="Why the file could not be summarised (it is "
                              "not a JSON object).")


class ScenarioList(BaseModel):
    directory: str | None = Field(description="Where the files are (GCS_SCENARIO_DIR), null "
                                  "when none is configured or found.")
    scenarios: list[ScenarioFile] = Field(description="The files, in natural order of name.")


class ImportedScenario(BaseModel):
    scenario: dict[str, Any] = Field(description="The SPEC §1 scenario, as POST /plan takes "
                                     "it.")
    notes: list[str] = Field(description="What the import decided or left out, one line each.")


def scenario_directory(settings: Settings) -> Path | None:
    """GCS_SCENARIO_DIR, else the source tree's scenarios/ when it exists."""
    if settings.scenario_dir is not None:
        return settings.scenario_dir
    return SOURCE_SCENARIOS if SOURCE_SCENARIOS.is_dir() else None


def _natural(name: str) -> list[Any]:
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name)]


def scenario_files(directory: Path | None) -> dict[str, Path]:
    """name -> file of every ``*.json`` directly in ``directory`` that resolves inside it (a
    symbolic link out of it is left out)."""
    if directory is None or not directory.is_dir():
        return {}
    root = directory.resolve()
    found: dict[str, Path] = {}
    for path in sorted(root.glob("*.json"), key=lambda p: _natural(p.name)):
        name = path.name[: -len(".json")]
        if not NAME.match(name):
            continue
        try:
            real = path.resolve(strict=True)
        except OSError:
            continue
        if real.parent != root or not real.is_file():
            continue
        found[name] = real
        if len(found) >= MAX_FILES:
            break
    return found


_summaries: dict[tuple[str, int, int], ScenarioFile] = {}
_summaries_lock = threading.Lock()


def _summary(name: str, path: Path) -> ScenarioFile:
    stat = path.stat()
    key = (str(path), stat.st_mtime_ns, stat.st_size)
    with _summaries_lock:
        known = _summaries.get(key)
    if known is not None:
        return known
    try:
        if stat.st_size > MAX_FILE_BYTES:
            raise ValueError(f"larger than {MAX_FILE_BYTES} bytes")
        doc = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(doc, dict):
            raise ValueError("not a JSON object")
        missiles = [m for m in doc.get("missiles", []) if isinstance(m, dict)]
        terrain = doc.get("terrain", {})
        planner = doc.get("planner", {})
        geo = doc.get("geo", {})
        summary = ScenarioFile(
            name=name, title=str(doc.get("name", "scenario")), missiles=len(missiles),
            cylinders=sum(1 for m in missiles if m.get("shape") == "cylinder"),
            radars=len(doc.get("radars", [])), vias=len(doc.get("vias", [])),
            terrain=str(terrain.get("kind", "shekel")) if isinstance(terrain, dict) else None,
            geo=isinstance(geo, dict) and "origin" in geo,
            algorithm=planner.get("algorithm") if isinstance(planner, dict) else None)
    except (OSError, ValueError, TypeError, AttributeError) as exc:
        summary = ScenarioFile(name=name, title=None, missiles=0, cylinders=0, radars=0,
                               vias=0, terrain=None, geo=False, algorithm=None,
                               error=str(exc)[:200])
    with _summaries_lock:
        if len(_summaries) > 4 * MAX_FILES:
            _summaries.clear()
        _summaries[key] = summary
    return summary


@router.get("/scenarios", response_model=ScenarioList, operation_id="list_scenarios",
            summary="The committed scenarios")
async def list_scenarios(settings: SettingsDep) -> ScenarioList:
    """The scenario files of GCS_SCENARIO_DIR (read only), summarised, in natural order."""
    directory = scenario_directory(settings)

    def read() -> list[ScenarioFile]:
        return [_summary(name, path) for name, path in scenario_files(directory).items()]

    return ScenarioList(directory=str(directory) if directory is not None else None,
                        scenarios=await asyncio.to_thread(read))


ScenarioName = Annotated[str, PathParam(description="A name from GET /scenarios.",
                                        max_length=100)]


@router.get("/scenarios/{name}", operation_id="get_scenario", summary="A committed scenario",
            response_class=Response,
            responses={200: {"description": "The scenario file as it is (SPEC §1 JSON; it "
                             "may ask for more than this service's caps allow).",
                             "content": {"application/json": {"schema": {
                                 "type": "object", "description": "A SPEC §1 scenario."}}}},
                       304: {"description": "Not modified (If-None-Match)."},
                       **_NOT_FOUND})
async def get_scenario(request: Request, name: ScenarioName, settings: SettingsDep) -> Response:
    """The file itself, by its name only: nothing outside the scenario directory is read."""
    files = await asyncio.to_thread(scenario_files, scenario_directory(settings))
    path = files.get(name) if NAME.match(name) else None
    if path is None:
        raise ScenarioNotFound(name)
    body = await asyncio.to_thread(path.read_bytes)
    return conditional(request, body, "application/json")


class ScenarioNotFound(JobNotFoundError):
    """No committed scenario of that name (404, like an unknown job)."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.args = (f"no scenario {name!r} in the scenario directory",)


JobId = Annotated[str, PathParam(description="The job's id.", max_length=64)]


@router.get("/plan/{job_id}/scenario", operation_id="plan_scenario",
            summary="The scenario a job plans", response_class=Response,
            responses={200: {"description": "The job's scenario as it was accepted (SPEC §1, "
                             "defaults filled in), also before the job has a result.",
                             "content": {"application/json": {"schema": {
                                 "$ref": "#/components/schemas/Scenario"}}}},
                       304: {"description": "Not modified (If-None-Match)."},
                       404: {"description": "No job with this id."}})
async def plan_scenario(request: Request, job_id: JobId, manager: ManagerDep) -> Response:
    """What a page needs to draw a job that is still queued or running."""
    job_id_var.set(job_id)
    record, _ = await manager.get(job_id)
    body = json.dumps(record.scenario, separators=(",", ":"), allow_nan=False).encode()
    return conditional(request, body, "application/json")


_IMPORT_BODY = {"requestBody": {"required": True, "content": {
    GEOJSON_MEDIA_TYPE: {"schema": {"type": "object", "description": "A GeoJSON "
                                    "FeatureCollection of points with properties.role "
                                    "start / goal / via / missile / radar."}},
    JSON_MEDIA_TYPE: {"schema": {"type": "object", "description": "A QGroundControl .plan "
                                 "(fileType Plan): home and the last item become start and "
                                 "goal, exclusion circles cylinders."}},
}}}


@router.post("/scenario/import", response_model=ImportedScenario,
             operation_id="import_scenario", summary="A geodetic file as a scenario",
             openapi_extra=_IMPORT_BODY, responses={**_BODY, **_INVALID})
async def import_scenario(request: Request, settings: SettingsDep) -> ImportedScenario:
    """A GeoJSON FeatureCollection (application/geo+json) or a QGroundControl .plan
    (application/json) as a SPEC §1 scenario, with the import's notes; nothing is planned."""
    kind = check_media_type(request.headers.get("content-type"),
                            (GEOJSON_MEDIA_TYPE, JSON_MEDIA_TYPE))
    data = await asyncio.to_thread(parse_json, await request.body())
    files = settings.terrain_files

    def convert() -> ImportedScenario:
        from gcs_planner.imports.geojson import import_geojson
        from gcs_planner.imports.qgc import import_qgc_plan

        try:
            if kind == GEOJSON_MEDIA_TYPE:
                imported = import_geojson(data, terrain_files=files)
            elif isinstance(data, dict) and data.get("fileType") == "Plan":
                imported = import_qgc_plan(data, terrain_files=files)
            else:
                raise ScenarioError("fileType", "send a QGroundControl .plan (fileType Plan) "
                                    "as application/json, or GeoJSON as application/geo+json")
        except ScenarioError as exc:
            raise InvalidInput([issue(loc_of(exc.field), exc.message, "scenario")]) from None
        return ImportedScenario(scenario=imported.scenario.model_dump(mode="json"),
                                notes=list(imported.notes))

    return await asyncio.to_thread(convert)
