"""GeoJSON (RFC 7946) -> a SPEC §1 scenario.

The input is a FeatureCollection of Points, each with ``properties.role`` = ``start``, ``goal``,
``via``, ``missile`` or ``radar`` and, where they apply, ``radius_m``, ``shape`` (``ball`` /
``cylinder``), ``intensity`` and ``alt_m`` (metres above mean sea level; without it a point lies
on the terrain). Coordinates are [longitude, latitude]; a third coordinate is an ellipsoidal
height in RFC 7946, so it is not taken as an altitude (``alt_m`` is).

The collection's own ``properties`` (a foreign member, RFC 7946 §6.1) carry the rest of SPEC §1:
``name``, ``terrain``, ``limits`` (without ``clearance``), ``preferences``, ``planner``,
``mission``, and the import's own ``clearance_m`` ({"terrain": m, "zones": m}), ``origin``
({"lat", "lon", "alt_amsl_m"}; default: the start), ``unit_m``, ``vertical_unit_m``,
``margin_m`` and ``altitude_amsl_m`` ([low, high] of the mission space).

The mission GeoJSON this project exports (a ``path`` LineString with AMSL altitudes, a ``home``
Point, ``missile`` / ``radar`` circles with their centre and radius) is read too: its path's first
and last points are the start and goal, its circles the zones.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gcs_planner import dem
from gcs_planner.errors import ScenarioError
from gcs_planner.imports.geodetic import (
    ROLES,
    GeoFeature,
    ImportResult,
    build_scenario,
    check_lat_lon,
    number,
    read_json_file,
)
from gcs_planner.scenario import Scenario

#: Keys of the collection's ``properties`` the import understands.
COLLECTION_KEYS = frozenset({
    "name", "terrain", "limits", "preferences", "planner", "mission", "clearance_m", "origin",
    "unit_m", "vertical_unit_m", "margin_m", "altitude_amsl_m",
})
FEATURE_KEYS = frozenset({"role", "radius_m", "shape", "intensity", "alt_m", "name"})


def scenario_from_geojson(doc: Any, *, terrain_files: dem.TerrainFiles | None = None
                          ) -> Scenario:
    """The scenario of a GeoJSON document (a parsed dict); ScenarioError names the item."""
    return import_geojson(doc, terrain_files=terrain_files).scenario


def load_geojson(path: str | Path) -> ImportResult:
    """Read a GeoJSON file; a geotiff terrain's path is relative to it."""
    file = Path(path)
    return import_geojson(read_json_file(file),
                          terrain_files=dem.TerrainFiles(file.absolute().parent),
                          default_name=file.stem)


def import_geojson(doc: Any, *, terrain_files: dem.TerrainFiles | None = None,
                   default_name: str = "geojson") -> ImportResult:
    """The scenario of a parsed GeoJSON FeatureCollection, and the import's notes."""
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
        raise ScenarioError("type", "a geodetic scenario is a GeoJSON FeatureCollection")
    features_doc = doc.get("features")
    if not isinstance(features_doc, list):
        raise ScenarioError("features", "must be a list of Features")
    props = doc.get("properties") or {}
    if not isinstance(props, dict):
        raise ScenarioError("properties", "must be an object")
    unknown = sorted(set(props) - COLLECTION_KEYS)
    if unknown:
        raise ScenarioError(f"properties.{unknown[0]}", "unknown key (the collection's "
                            f"properties are {', '.join(sorted(COLLECTION_KEYS))})")
    notes: list[str] = []
    features: list[GeoFeature] = []
    for k, feature in enumerate(features_doc):
        features += _read_feature(feature, f"features.{k}", notes)
    if not any(f.role == "start" for f in features):
        raise ScenarioError("features", "no feature has properties.role 'start'")
    name = props.get("name", doc.get("name", default_name))
    if not isinstance(name, str):
        raise ScenarioError("properties.name", "must be a string")
    unit_m = number(props.get("unit_m"), "properties.unit_m", positive=True)
    vertical = number(props.get("vertical_unit_m"), "properties.vertical_unit_m", positive=True)
    margin = number(props.get("margin_m"), "properties.margin_m")
    if margin is not None and margin < 0:
        raise ScenarioError("properties.margin_m", "must be >= 0")
    altitude = props.get("altitude_amsl_m")
    if altitude is not None and not (isinstance(altitude, list) and len(altitude) == 2):
        raise ScenarioError("properties.altitude_amsl_m", "must be [low, high] in metres AMSL")
    clearance = props.get("clearance_m")
    if clearance is not None and not isinstance(clearance, dict):
        raise ScenarioError("properties.clearance_m", "must be {\"terrain\": m, \"zones\": m}")
    try:
        return build_scenario(
            features, {k: props[k] for k in ("terrain", "limits", "preferences", "planner",
                                             "mission") if k in props},
            name=name, origin=props.get("origin"), unit_m=unit_m, vertical_unit_m=vertical,
            margin_m=margin, clearance_m=clearance,
            altitude_amsl_m=[number(a, "properties.altitude_amsl_m", allow_none=False) or 0.0
                             for a in altitude] if altitude is not None else None,
            terrain_files=terrain_files, notes=notes)
    except ScenarioError as exc:
        if exc.field.split(".")[0] in {"terrain", "limits", "preferences", "planner", "mission",
                                       "clearance_m", "origin", "altitude_amsl_m"}:
            raise ScenarioError(f"properties.{exc.field}", exc.message) from None
        raise


def _read_feature(feature: Any, where: str, notes: list[str]) -> list[GeoFeature]:
    if not isinstance(feature, dict) or feature.get("type") != "Feature":
        raise ScenarioError(where, "must be a GeoJSON Feature")
    geometry = feature.get("geometry")
    props = feature.get("properties") or {}
    if not isinstance(props, dict):
        raise ScenarioError(f"{where}.properties", "must be an object")
    if not isinstance(geometry, dict):
        raise ScenarioError(f"{where}.geometry", "must be a geometry object")
    if "role" not in props and "kind" in props:
        return _exported_feature(geometry, props, where)
    role = props.get("role")
    if role not in ROLES:
        raise ScenarioError(f"{where}.properties.role",
                            f"must be one of {', '.join(ROLES)}, got {role!r}")
    unknown = sorted(set(props) - FEATURE_KEYS)
    if unknown:
        raise ScenarioError(f"{where}.properties.{unknown[0]}", "unknown key (a point's "
                            f"properties are {', '.join(sorted(FEATURE_KEYS))})")
    if geometry.get("type") != "Point":
        raise ScenarioError(f"{where}.geometry", f"a {role} is a Point; {geometry.get('type')} "
                            "geometries are not modelled yet")
    coords = geometry.get("coordinates")
    if not (isinstance(coords, list) and len(coords) in (2, 3)):
        raise ScenarioError(f"{where}.geometry.coordinates", "must be [longitude, latitude]")
    lat, lon = check_lat_lon(coords[1], coords[0], f"{where}.geometry.coordinates")
    if len(coords) == 3:
        notes.append(f"{where}: its third coordinate (an ellipsoidal height in RFC 7946) is not "
                     "an altitude; alt_m gives one")
    shape = props.get("shape")
    if shape is not None and shape not in ("ball", "cylinder"):
        raise ScenarioError(f"{where}.properties.shape", f"must be 'ball' or 'cylinder', "
                            f"got {shape!r}")
    if role not in ("missile", "radar"):
        for key in ("radius_m", "shape", "intensity"):
            if key in props:
                raise ScenarioError(f"{where}.properties.{key}", f"a {role} has no {key}")
    if role == "missile" and "intensity" in props:
        raise ScenarioError(f"{where}.properties.intensity", "a missile has no intensity")
    return [GeoFeature(
        role=role, lat=lat, lon=lon, where=where,
        alt_amsl_m=number(props.get("alt_m"), f"{where}.properties.alt_m"),
        radius_m=number(props.get("radius_m"), f"{where}.properties.radius_m", positive=True),
        shape=shape,
        intensity=number(props.get("intensity"), f"{where}.properties.intensity",
                         positive=True))]


def _exported_feature(geometry: dict[str, Any], props: dict[str, Any],
                      where: str) -> list[GeoFeature]:
    """A feature of the mission GeoJSON export (``properties.kind``)."""
    kind = props["kind"]
    if kind == "path":
        coords = geometry.get("coordinates")
        if geometry.get("type") != "LineString" or not isinstance(coords, list) or len(
                coords) < 2:
            raise ScenarioError(f"{where}.geometry", "a path is a LineString of 2 or more points")
        amsl = props.get("altitude") == "amsl_m"
        ends = []
        for role, index in (("start", 0), ("goal", -1)):
            point = coords[index]
            if not (isinstance(point, list) and len(point) >= 2):
                raise ScenarioError(f"{where}.geometry.coordinates", "points are [lon, lat, alt]")
            lat, lon = check_lat_lon(point[1], point[0], f"{where}.geometry.coordinates")
            alt = number(point[2], f"{where}.geometry.coordinates") if amsl and len(
                point) > 2 else None
            ends.append(GeoFeature(role=role, lat=lat, lon=lon, where=where,  # type: ignore[arg-type]
                                   alt_amsl_m=alt))
        return ends
    if kind == "home":
        return []  # the path's first point is the start
    if kind in ("missile", "radar"):
        centre = props.get("center")
        if not (isinstance(centre, list) and len(centre) == 2):
            raise ScenarioError(f"{where}.properties.center", "must be [lon, lat]")
        lat, lon = check_lat_lon(centre[1], centre[0], f"{where}.properties.center")
        shape = props.get("shape")
        return [GeoFeature(
            role=kind, lat=lat, lon=lon, where=where,
            alt_amsl_m=number(props.get("alt_amsl_m"), f"{where}.properties.alt_amsl_m"),
            radius_m=number(props.get("radius_m"), f"{where}.properties.radius_m",
                            positive=True),
            shape=shape if shape in ("ball", "cylinder") else None,
            intensity=number(props.get("intensity"), f"{where}.properties.intensity",
                             positive=True))]
    raise ScenarioError(f"{where}.properties.kind", f"{kind!r} is not a feature of a mission "
                        "export (path, home, missile, radar); give properties.role instead")
