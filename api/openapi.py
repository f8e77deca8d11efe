"""The OpenAPI document: FastAPI's, completed with the library's Scenario schema (every field
described, with its unit and default, and this service's caps), the known algorithm names,
problem+json error bodies, the API-key security schemes, and examples taken from the committed
scenarios and the committed example result."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from pydantic import BaseModel

from api.errors import PROBLEM_MEDIA_TYPE, Problem
from api.settings import Settings
from api.validation import MAX_SEED

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = Path(__file__).resolve().parent / "examples"
#: Committed scenarios shown as request examples (when the source tree is there).
EXAMPLE_SCENARIOS = ("paper-7", "paper-30", "flank-30")

#: What each scenario field means, its unit and its default (SPEC §1); "Model.field".
SCENARIO_DOCS: dict[str, str] = {
    "Scenario.version": "Scenario format version (1).",
    "Scenario.name": "A name for the scenario; results and missions carry it.",
    "Scenario.bounds": "The mission space, an axis-aligned box in scenario units.",
    "Scenario.terrain": "The ground: shekel (the paper's eq. 26, the default), grid, flat.",
    "Scenario.start": "Where the path starts: [x, y] on the terrain or [x, y, z], scenario "
                      "units.",
    "Scenario.goal": "Where the path ends: [x, y] on the terrain or [x, y, z], scenario units.",
    "Scenario.missiles": "Kill zones (eqs. 3-4); none by default.",
    "Scenario.radars": "Detection zones (eqs. 5-6); none by default.",
    "Scenario.vias": "Points the path must pass through, in order ([x, y] or [x, y, z], "
                     "scenario units); none by default.",
    "Scenario.limits": "Turning, slope and clearance limits of a flyable path.",
    "Scenario.preferences": "Thresholds of a successful path (Table III).",
    "Scenario.planner": "Which planner runs, and its settings.",
    "Scenario.geo": "How scenario units map to the Earth (WGS-84).",
    "Scenario.mission": "How the path becomes a MAVLink mission.",
    "Bounds.x": "[low, high] east-west extent, scenario units.",
    "Bounds.y": "[low, high] north-south extent, scenario units.",
    "Bounds.z": "[low, high] altitude band, scenario units (default [0, 1.5]).",
    "ShekelTerrain.kind": "`shekel`: the paper's eq. (26).",
    "ShekelTerrain.scale": "s of eq. (26), scenario units (default 0.1).",
    "ShekelTerrain.peaks": "[a_i1, a_i2, c_i] rows of eq. (26) (default: the 30 rows of "
                           "SPEC §7; c_i > 0).",
    "GridTerrain.kind": "`grid`: heights on a regular grid, bilinear in between.",
    "GridTerrain.origin": "[x0, y0] of heights[0][0], scenario units.",
    "GridTerrain.spacing": "[dx, dy] between grid nodes, scenario units (> 0).",
    "GridTerrain.heights": "heights[r][c] at (x0 + c dx, y0 + r dy), scenario units; the grid "
                           "must cover bounds.",
    "FlatTerrain.kind": "`flat`: level ground.",
    "FlatTerrain.height": "Height of the ground, scenario units (default 0).",
    "GeotiffTerrain.kind": "`geotiff`: a real elevation raster (not available in every build).",
    "GeotiffTerrain.path": "The raster, under the server's terrain directory.",
    "GeotiffTerrain.band": "Raster band holding the heights (default 1).",
    "Missile.at": "Centre: [x, y] on the terrain or [x, y, z], scenario units.",
    "Missile.radius": "R_PKmax, scenario units (default 0.25).",
    "Missile.shape": "`ball` (3-D distance, the default) or `cylinder` (horizontal distance: "
                     "the zone stands from the ground to the top of the space).",
    "Radar.at": "Centre: [x, y] on the terrain or [x, y, z], scenario units.",
    "Radar.radius": "R_RRDmax, scenario units (default 0.75).",
    "Radar.intensity": "delta of eq. (5), dimensionless (default 0.25).",
    "Radar.shape": "`ball` (the default) or `cylinder`, as for missiles.",
    "Limits.max_turn_deg": "Largest turn between two segments, degrees (default 60).",
    "Limits.slope": "[alpha, beta]: least and greatest climb dz / horizontal length, "
                    "dimensionless (default [-1, 1]).",
    "Limits.clearance": "Margins a flyable path keeps from the terrain and the kill zones.",
    "Clearance.terrain": "Least height above the terrain, scenario units (default 0.1; it "
                         "ramps up from 0 at the start, goal and fixed points).",
    "Clearance.zones": "Least distance from every kill zone's surface, scenario units "
                       "(default 0.05).",
    "Preferences.path_length_ratio": "Success needs f1 below this, dimensionless (default "
                                     "1.5).",
    "Preferences.kill": "Success needs f2 at most this, dimensionless (default 0).",
    "Preferences.radar": "Success needs f3 below this, dimensionless (default 30).",
    "Preferences.altitude": "Success needs f4 below this, scenario units (default 0.5).",
    "PlannerSettings.algorithm": "The planner (default separate-jade-plus).",
    "PlannerSettings.coordinates": "`rotated` (eq. 25, the default) or `cartesian` frame of "
                                   "the waypoints.",
    "PlannerSettings.waypoints": "N_w, start and goal included (default 20).",
    "PlannerSettings.dividing_points": "N_d per segment (default 6).",
    "PlannerSettings.population": "N_p per waypoint (default 10).",
    "PlannerSettings.generations": "Generations to run (default 100).",
    "PlannerSettings.seed": "Seed of the run, an unsigned 64-bit integer (default 1).",
    "PlannerSettings.auto_fixed_points": "Add intermediate fixed points where a leg's end is "
                                         "walled in (default true).",
    "PlannerSettings.time_budget_s": "Wall-clock budget of planners that have one, seconds "
                                     "(null, the default: the planner's own, 0.05 s for "
                                     "separate-jade-plus).",
    "Geo.origin": "Where scenario (0, 0, 0) lies on the Earth.",
    "Geo.unit_m": "Metres per horizontal scenario unit (default 100).",
    "Geo.vertical_unit_m": "Metres per vertical scenario unit (default 100).",
    "Geo.rotation_deg": "Rotation of the scenario's x axis from east, counter-clockwise, "
                        "degrees (default 0).",
    "GeoOrigin.lat": "Latitude, degrees (default -35.363261).",
    "GeoOrigin.lon": "Longitude, degrees (default 149.16523).",
    "GeoOrigin.alt_amsl_m": "Altitude of z = 0 above mean sea level, metres (default 584).",
    "MissionSettings.autopilot": "`ardupilot` (home at seq 0, the default) or `px4`.",
    "MissionSettings.altitude_frame": "`amsl`, `relative` (to the start, the default) or "
                                      "`terrain` (above the scenario's terrain; not for PX4).",
    "MissionSettings.takeoff_alt_m": "Take-off altitude, metres (default 20).",
    "MissionSettings.acceptance_radius_m": "Waypoint acceptance radius, metres (default 5).",
    "MissionSettings.speed_m_s": "Ground speed, m/s (null, the default: the vehicle's own).",
    "MissionSettings.end": "`rtl` (return to launch, the default), `land` at the goal, or "
                           "`none`.",
}


def _set_cap(prop: dict[str, Any], key: str, value: float | int, note: str) -> None:
    target = next((alt for alt in prop.get("anyOf", []) if alt.get("type") in
                   ("number", "integer")), prop)
    target[key] = value
    prop["description"] = f"{prop.get('description', '').rstrip()} {note}".strip()


def _describe_scenario(components: dict[str, Any]) -> None:
    for name, text in SCENARIO_DOCS.items():
        model, _, field = name.partition(".")
        prop = components.get(model, {}).get("properties", {}).get(field)
        if prop is not None:
            prop["description"] = text


def _apply_caps(components: dict[str, Any], settings: Settings) -> None:
    from gcs_planner.planners import ALGORITHMS

    planner = components["PlannerSettings"]["properties"]
    planner["algorithm"]["enum"] = sorted(ALGORITHMS)
    for field, cap in (("waypoints", settings.max_waypoints),
                       ("population", settings.max_population),
                       ("generations", settings.max_generations),
                       ("dividing_points", settings.max_dividing_points)):
        _set_cap(planner[field], "maximum", cap, f"This service: at most {cap}.")
    _set_cap(planner["seed"], "maximum", MAX_SEED, "At most 2**64 - 1.")
    _set_cap(planner["time_budget_s"], "maximum", settings.max_time_budget_s,
             f"This service: at most {settings.max_time_budget_s:g} s.")
    scenario = components["Scenario"]["properties"]
    for field, cap in (("missiles", settings.max_threats), ("radars", settings.max_threats),
                       ("vias", settings.max_vias)):
        scenario[field]["maxItems"] = cap
        scenario[field]["description"] += f" This service: at most {cap}."
    limit = settings.max_coordinate
    note = f"Each coordinate within ±{limit:g} here."

    def bound_items(prop: dict[str, Any]) -> None:
        for item in [prop.get("items"), *prop.get("prefixItems", [])]:
            if isinstance(item, dict) and item.get("type") == "number":
                item["minimum"], item["maximum"] = -limit, limit
        prop["description"] = f"{prop.get('description', '')} {note}".strip()

    for field in ("start", "goal"):
        bound_items(scenario[field])
    for model in ("Missile", "Radar"):
        props = components[model]["properties"]
        bound_items(props["at"])
        _set_cap(props["radius"], "maximum", limit, f"This service: at most {limit:g}.")
    for axis in ("x", "y", "z"):
        bound_items(components["Bounds"]["properties"][axis])
    components["Scenario"]["description"] = (
        "A planning problem, SPEC §1 (version 1). Unknown keys are an error. This service "
        f"also refuses any number beyond ±{settings.max_number:g}, a map reaching farther "
        f"than {settings.max_map_reach_m:g} m from geo.origin, more than "
        f"{settings.max_terrain_points} terrain values, and settings its mission cannot take "
        "(PX4 with the terrain frame).")


def _examples() -> dict[str, Any]:
    found = {}
    for name in EXAMPLE_SCENARIOS:
        path = ROOT / "scenarios" / f"{name}.json"
        if path.is_file():
            found[name] = {"summary": f"scenarios/{name}.json",
                           "value": json.loads(path.read_text(encoding="utf-8"))}
    if not found:
        found["small"] = {"summary": "Two threats", "value": {
            "name": "example", "bounds": {"x": [0, 10], "y": [0, 10]}, "start": [0.5, 0.5],
            "goal": [9.6, 9.6], "missiles": [{"at": [4.0, 5.0]}], "radars": [{"at": [4.0, 5.0]}],
            "planner": {"waypoints": 7, "generations": 10}}}
    return found


def example_job() -> dict[str, Any] | None:
    """The committed example job (a finished plan of a committed scenario), if present."""
    path = EXAMPLES / "job-paper-7.json"
    if not path.is_file():
        return None
    doc: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    return doc


def build(app: FastAPI, settings: Settings, scenario_types: tuple[str, ...],
          request_models: tuple[type[BaseModel], ...] = ()) -> dict[str, Any]:
    """The OpenAPI document. ``request_models``: the bodies that routes parse themselves and
    name by ``$ref`` (their schemas go into the components)."""
    from gcs_planner.scenario import Scenario

    schema = get_openapi(title=app.title, version=app.version, description=app.description,
                         routes=app.routes)
    components = schema.setdefault("components", {}).setdefault("schemas", {})
    scenario = Scenario.model_json_schema(ref_template="#/components/schemas/{model}")
    components.update(scenario.pop("$defs", {}))
    components["Scenario"] = scenario
    _describe_scenario(components)
    _apply_caps(components, settings)
    problem = Problem.model_json_schema(ref_template="#/components/schemas/{model}")
    components.update(problem.pop("$defs", {}))
    components["Problem"] = problem
    components["UploadProblem"] = {
        "allOf": [{"$ref": "#/components/schemas/Problem"}, {
            "type": "object", "required": ["upload"],
            "properties": {"upload": {"$ref": "#/components/schemas/UploadResult"}}}],
        "description": "A failed upload: the problem and the recorded outcome.",
    }
    for model in request_models:
        body = model.model_json_schema(ref_template="#/components/schemas/{model}")
        for name, part in body.pop("$defs", {}).items():
            components.setdefault(name, part)  # the scenario's parts keep their caps
        components.setdefault(model.__name__, body)
    for unused in ("HTTPValidationError", "ValidationError"):
        components.pop(unused, None)
    schema["components"]["securitySchemes"] = {
        "APIKeyHeader": {"type": "apiKey", "in": "header", "name": "X-API-Key",
                         "description": "The service's key (GCS_API_KEY). Needed by every "
                         "endpoint but /healthz and the documentation when the service has "
                         "one."},
        "HTTPBearer": {"type": "http", "scheme": "bearer",
                       "description": "The same key as a bearer token."},
    }
    examples = _examples()
    job = example_job()
    for path, operations in schema["paths"].items():
        for method, operation in operations.items():
            if settings.api_key is not None and path not in ("/healthz",):
                operation["security"] = [{"APIKeyHeader": []}, {"HTTPBearer": []}]
            for code, response in operation.get("responses", {}).items():
                if code.isdigit() and int(code) >= 400:
                    ref = ("UploadProblem" if operation.get("operationId") == "upload_plan"
                           and code in ("502", "504") else "Problem")
                    response["content"] = {PROBLEM_MEDIA_TYPE: {
                        "schema": {"$ref": f"#/components/schemas/{ref}"}}}
            if operation.get("operationId") == "submit_plan":
                operation["requestBody"] = {
                    "required": True, "description": "A scenario, SPEC §1 (version 1).",
                    "content": {kind: {"schema": {"$ref": "#/components/schemas/Scenario"},
                                       **({"examples": examples}
                                          if kind == "application/json" else {})}
                                for kind in scenario_types},
                }
            if job is not None and operation.get("operationId") in ("get_plan",
                                                                     "submit_plan"):
                code = "202" if method == "post" else "200"
                content = operation["responses"][code].setdefault("content", {})
                content.setdefault("application/json", {"schema": {
                    "$ref": "#/components/schemas/JobStatus"}})["example"] = job
    return schema
