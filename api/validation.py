"""Everything that could make a job fail is found at submission: request bodies parsed strictly,
and a scenario checked against the library's model, this service's caps, the planners that
exist, and a dry run of its mission. Each finds every problem it can, not just the first, and
raises :class:`~api.errors.InvalidInput` with all of them (422; 415 for a media type)."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from typing import Any

from pydantic import ValidationError

from api.errors import InvalidInput, Issue, issue, loc_of, validation_issues
from api.settings import Settings
from gcs_planner.errors import GcsPlannerError, MissionError, ScenarioError
from gcs_planner.scenario import Scenario

#: Media types of a JSON body; GeoJSON is taken by POST /plan once the library can convert it.
JSON_MEDIA_TYPE = "application/json"
GEOJSON_MEDIA_TYPE = "application/geo+json"
#: Seeds are unsigned 64-bit integers (what every seeded RNG and job store can keep exactly).
MAX_SEED = 2**64 - 1
_BOM = b"\xef\xbb\xbf"


def media_type(content_type: str | None) -> str:
    return (content_type or "").split(";", 1)[0].strip().lower()


def check_media_type(content_type: str | None, accepted: tuple[str, ...]) -> str:
    """The body's media type, or 415 naming the accepted ones."""
    kind = media_type(content_type)
    charset = next((p.split("=", 1)[1].strip().strip('"').lower()
                    for p in (content_type or "").split(";")[1:] if "=" in p
                    and p.split("=", 1)[0].strip().lower() == "charset"), "utf-8")
    if kind not in accepted or charset not in ("utf-8", "utf8"):
        shown = content_type or "none"
        message = (f"Content-Type {shown} is not accepted here; send "
                   f"{' or '.join(accepted)} (UTF-8)")
        raise InvalidInput([issue(["header", "content-type"], message,
                                  "unsupported_media_type")], status=415, detail=message)
    return kind


def _refuse_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    doc: dict[str, Any] = {}
    for key, value in pairs:
        if key in doc:
            raise ValueError(f"duplicate key {key!r} in one object")
        doc[key] = value
    return doc


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")


def parse_json(raw: bytes) -> Any:
    """A request body as JSON: UTF-8 without a BOM, no duplicate keys, no NaN or Infinity."""
    def invalid(message: str) -> InvalidInput:
        return InvalidInput([issue(["body"], message, "json_invalid")])

    if raw.startswith(_BOM):
        raise invalid("the body starts with a byte order mark (BOM); send UTF-8 without one")
    if not raw.strip():
        raise InvalidInput([issue(["body"], "the body is empty; send a JSON document",
                                  "missing")])
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise invalid(f"not UTF-8: byte {exc.start} is invalid") from None
    try:
        data = json.loads(text, object_pairs_hook=_refuse_duplicates,
                          parse_constant=_refuse_constant)
    except RecursionError:
        raise invalid("not valid JSON: nested too deeply") from None
    except ValueError as exc:  # JSONDecodeError, duplicates, constants, a 5000-digit number
        raise invalid(f"not valid JSON: {exc}") from None
    nul = next(_nul_strings(data, ["body"]), None)
    if nul is not None:  # valid JSON, but no store keeps it (PostgreSQL text and json refuse it)
        raise InvalidInput([issue(nul, "a NUL character (\\u0000) is not accepted in a string",
                                  "string_pattern_mismatch")])
    return data


def _nul_strings(value: Any, loc: list[str | int]) -> Iterator[list[str | int]]:
    """The place of every string (object keys too) of a JSON document that holds U+0000."""
    if isinstance(value, str):
        if "\x00" in value:
            yield loc
    elif isinstance(value, dict):
        for key, item in value.items():
            if "\x00" in key:
                yield [*loc, key]
            yield from _nul_strings(item, [*loc, key])
    elif isinstance(value, list):
        for index, item in enumerate(value):
            yield from _nul_strings(item, [*loc, index])


def _numbers(value: Any, loc: list[str | int]) -> Iterator[tuple[list[str | int], float]]:
    """Every number of a JSON document with its place."""
    if isinstance(value, bool):
        return
    if isinstance(value, int | float):
        yield loc, value
    elif isinstance(value, dict):
        for key, item in value.items():
            yield from _numbers(item, [*loc, key])
    elif isinstance(value, list):
        for index, item in enumerate(value):
            yield from _numbers(item, [*loc, index])


def _coordinates(scenario: Scenario) -> Iterator[tuple[list[str | int], float]]:
    """Every coordinate of the scenario (scenario units) with its place."""
    for axis in ("x", "y", "z"):
        for k, v in enumerate(getattr(scenario.bounds, axis)):
            yield ["body", "bounds", axis, k], v
    for name in ("start", "goal"):
        for k, v in enumerate(getattr(scenario, name)):
            yield ["body", name, k], v
    for j, via in enumerate(scenario.vias):
        for k, v in enumerate(via):
            yield ["body", "vias", j, k], v
    for group in ("missiles", "radars"):
        for j, zone in enumerate(getattr(scenario, group)):
            for k, v in enumerate(zone.at):
                yield ["body", group, j, "at", k], v
            yield ["body", group, j, "radius"], zone.radius


def check_caps(scenario: Scenario, settings: Settings) -> list[Issue]:
    """This service's caps (Settings, stated in the OpenAPI schema too)."""
    p = scenario.planner
    found: list[Issue] = []
    counts: tuple[tuple[list[str | int], float, float], ...] = (
        (["body", "planner", "waypoints"], p.waypoints, settings.max_waypoints),
        (["body", "planner", "population"], p.population, settings.max_population),
        (["body", "planner", "generations"], p.generations, settings.max_generations),
        (["body", "planner", "dividing_points"], p.dividing_points,
         settings.max_dividing_points),
        (["body", "planner", "time_budget_s"], p.time_budget_s or 0.0,
         settings.max_time_budget_s),
        (["body", "planner", "seed"], p.seed, MAX_SEED),
        (["body", "missiles"], len(scenario.missiles), settings.max_threats),
        (["body", "radars"], len(scenario.radars), settings.max_threats),
        (["body", "vias"], len(scenario.vias), settings.max_vias),
    )
    for loc, value, cap in counts:
        if value > cap:
            shown = f"{value:.6g}" if isinstance(value, float) else str(value)
            if len(shown) > 40:
                shown = shown[:20] + "..." + f" ({len(shown)} digits)"
            found.append(issue(loc, f"{shown} is above this service's limit of {cap}",
                               "less_than_equal"))
    limit = settings.max_coordinate
    for where, value in _coordinates(scenario):
        if abs(value) > limit:
            found.append(issue(where, f"{value:.6g} is beyond this service's limit of "
                               f"{limit:g} scenario units (GCS_MAX_COORDINATE)",
                               "less_than_equal"))
    reach = _map_reach_m(scenario)
    if reach > settings.max_map_reach_m:
        found.append(issue(["body", "bounds"], f"the map reaches {reach:.4g} m from geo.origin "
                           f"(bounds x geo.unit_m), beyond this service's limit of "
                           f"{settings.max_map_reach_m:g} m (GCS_MAX_MAP_REACH_M)",
                           "less_than_equal"))
    terrain = scenario.terrain
    points = (len(terrain.heights) * len(terrain.heights[0]) if terrain.kind == "grid"
              else len(terrain.peaks) if terrain.kind == "shekel" else 0)
    if points > settings.max_terrain_points:
        found.append(issue(["body", "terrain"], f"{points} terrain values are above this "
                           f"service's limit of {settings.max_terrain_points}",
                           "less_than_equal"))
    return found


def _map_reach_m(scenario: Scenario) -> float:
    b, geo = scenario.bounds, scenario.geo
    corner = max(math.hypot(x, y) for x in b.x for y in b.y)
    return max(corner * geo.unit_m, max(abs(z) for z in b.z) * geo.vertical_unit_m)


def check_numbers(data: Any, settings: Settings) -> list[Issue]:
    """No number of the document beyond ``max_number`` in magnitude: nothing the planner
    computes from them can overflow (radii of 1e300, terrain scales of 1e308 ...)."""
    limit = settings.max_number
    return [issue(["body", *loc], f"{value:.6g} is beyond this service's limit of {limit:g} "
                  "(GCS_MAX_NUMBER)", "less_than_equal")
            for loc, value in _numbers(data, [])
            if abs(value) > limit and loc[-1:] != ["seed"]]


def check_algorithm(scenario: Scenario) -> list[Issue]:
    from gcs_planner.planners import ALGORITHMS

    name = scenario.planner.algorithm
    if name in ALGORITHMS:
        return []
    return [issue(["body", "planner", "algorithm"],
                  f"unknown algorithm {name!r}; known: {', '.join(sorted(ALGORITHMS))}",
                  "enum")]


def check_route_and_mission(scenario: Scenario) -> list[Issue]:
    """What the model cannot check without the terrain (vias in kill zones, vias on top of the
    point before them: the route's own checks), and a dry run of the mission through the map's
    corners at its ceiling: settings the autopilot cannot take (PX4 with the terrain frame),
    altitudes and coordinates it cannot hold."""
    from gcs_planner.evaluation import Problem
    from gcs_planner.fixed_points.route import user_points
    from gcs_planner.mission.build import build_mission_from_path
    from gcs_planner.scenario import resolve_point
    from gcs_planner.terrain import terrain_from_spec

    found: list[Issue] = []
    try:
        terrain = terrain_from_spec(scenario.terrain)
        user_points(scenario, Problem.from_scenario(scenario))
    except ScenarioError as exc:
        return [issue(loc_of(exc.field), exc.message, "scenario")]
    except GcsPlannerError as exc:
        return [issue(["body", "terrain"], str(exc), "terrain")]
    b = scenario.bounds
    try:
        start = resolve_point(scenario.start, terrain)
        goal = resolve_point(scenario.goal, terrain)
        top = b.z[1]
        path = [start, *[(x, y, top) for x in b.x for y in b.y], goal]
        build_mission_from_path(scenario, path)
    except MissionError as exc:
        message = str(exc)
        loc: list[str | int] = ["body", "mission"]
        if "terrain-relative" in message:
            loc = ["body", "mission", "altitude_frame"]
        elif "latitude" in message or "longitude" in message:
            loc = ["body", "geo"]
        found.append(issue(loc, f"the mission could not be built: {message}", "mission"))
    except GcsPlannerError as exc:
        found.append(issue(["body"], str(exc), "scenario"))
    return found


def body_issues(exc: ValidationError) -> list[Issue]:
    """A body model's validation errors, each placed under ``body``."""
    return [i if i.loc[:1] == ["body"] else issue(["body", *i.loc], i.msg, i.type)
            for i in validation_issues(exc.errors())]


def parse_scenario(data: Any, settings: Settings) -> Scenario:
    """A parsed body as a Scenario this service will plan, or InvalidInput with every issue."""
    numbers = check_numbers(data, settings)
    try:
        scenario = Scenario.model_validate(
            data, context={"terrain_files": settings.terrain_files})
    except ValidationError as exc:
        raise InvalidInput(_merge(numbers, body_issues(exc))) from None
    except ScenarioError as exc:
        raise InvalidInput([*numbers, issue(loc_of(exc.field), exc.message, "scenario")]
                           ) from None
    except (ValueError, TypeError, ArithmeticError, RecursionError) as exc:
        raise InvalidInput([*numbers, issue(["body"], f"invalid scenario: {exc}")]) from None
    found = _merge(numbers, check_caps(scenario, settings))
    found += check_algorithm(scenario)
    if not found:
        found += check_route_and_mission(scenario)
    if found:
        raise InvalidInput(found)
    return scenario


def _merge(first: list[Issue], second: list[Issue]) -> list[Issue]:
    """Both lists, one issue per place (the first list's wins)."""
    seen = {tuple(i.loc) for i in first}
    return [*first, *(i for i in second if tuple(i.loc) not in seen)]
