"""``gcs-planner scenario import``: a GeoJSON or QGroundControl .plan file -> a SPEC §1 scenario."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from gcs_planner.errors import GcsPlannerError, ScenarioError


def register(subparsers: Any) -> None:
    scenario = subparsers.add_parser(
        "scenario", help="make scenarios from real-world inputs (GeoJSON, QGroundControl .plan)",
        description="Scenario tools.")
    actions = scenario.add_subparsers(dest="action", required=True, metavar="ACTION")
    imp = actions.add_parser(
        "import", help="a GeoJSON or .plan file as a SPEC §1 scenario",
        description="Convert a GeoJSON FeatureCollection (points with properties.role start, "
        "goal, via, missile, radar) or a QGroundControl .plan (home and last item as start and "
        "goal, geofence circles as kill zones and bounds) into a scenario: origin at the start, "
        "bounds = the points' extent plus a margin, unit_m so that the map spans about 10 "
        "units. What the import chose or left out goes to stderr.")
    imp.add_argument("file", metavar="FILE")
    imp.add_argument("--format", choices=("geojson", "qgc"), default=None,
                     help="default: from the file's suffix (.plan: qgc, else geojson)")
    imp.add_argument("-o", "--output", metavar="SCENARIO.json",
                     help="where to write the scenario (default: stdout)")
    imp.add_argument("--vias", action="store_true",
                     help="qgc: the waypoints between the first and the last become vias")
    imp.add_argument("--terrain", metavar="DEM.tif",
                     help="a GeoTIFF to plan over (replaces the file's terrain)")
    imp.add_argument("--unit-m", type=float, metavar="M",
                     help="metres per scenario unit (default: the map spans about 10 units)")
    imp.add_argument("--margin-m", type=float, metavar="M",
                     help="room around the points' extent (default: 10 %% of the map, at least "
                     "the largest zone radius and 50 m)")
    imp.set_defaults(handler=run_import)


def run_import(args: argparse.Namespace) -> int:
    from gcs_planner.imports import load_geojson, load_qgc_plan

    source = Path(args.file)
    fmt = args.format or ("qgc" if source.suffix.lower() == ".plan" else "geojson")
    output = Path(args.output) if args.output else None
    if output is not None and output.is_dir():
        raise GcsPlannerError(f"-o {output}: is a directory")
    for flag, value in (("--unit-m", args.unit_m), ("--margin-m", args.margin_m)):
        if value is not None and not (value >= 0 and value < float("inf")):
            raise ScenarioError(flag, f"must be a finite number >= 0, got {value}")
    terrain = ({"kind": "geotiff", "path": str(Path(args.terrain).absolute())}
               if args.terrain else None)
    if fmt == "qgc":
        settings = {"terrain": terrain} if terrain else {}
        result = load_qgc_plan(source, vias=args.vias, settings=settings, unit_m=args.unit_m,
                               margin_m=args.margin_m)
    else:
        if args.vias:
            raise ScenarioError("--vias", "GeoJSON vias are the points with role 'via'")
        result = _load_geojson(source, terrain, args.unit_m, args.margin_m, load_geojson)
    doc = result.scenario.model_dump(mode="json")
    if doc["terrain"]["kind"] == "geotiff" and output is not None:
        # relative to the scenario file, as SPEC §1 reads it
        doc["terrain"]["path"] = os.path.relpath(doc["terrain"]["path"],
                                                 output.absolute().parent)
    text = json.dumps(doc, indent=1) + "\n"
    for note in result.notes:
        print(f"gcs-planner scenario import: {note}", file=sys.stderr)
    if output is None:
        sys.stdout.write(text)
        return 0
    tmp = output.with_name(output.name + ".tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(output)
    except OSError as exc:
        raise GcsPlannerError(f"-o {output}: {exc.strerror}") from None
    print(f"scenario   {output}  ({result.scenario.name}: {len(result.scenario.missiles)} "
          f"missiles, {len(result.scenario.radars)} radars, {len(result.scenario.vias)} vias; "
          f"unit_m {result.scenario.geo.unit_m:g} m)")
    return 0


def _load_geojson(source: Path, terrain: dict[str, Any] | None, unit_m: float | None,
                  margin_m: float | None, load: Any) -> Any:
    if terrain is None and unit_m is None and margin_m is None:
        return load(source)
    from gcs_planner import dem
    from gcs_planner.imports import import_geojson
    from gcs_planner.imports.geodetic import read_json_file

    doc = read_json_file(source)
    if not isinstance(doc, dict):
        raise ScenarioError("type", "a geodetic scenario is a GeoJSON FeatureCollection")
    props = dict(doc.get("properties") or {})
    for key, value in (("terrain", terrain), ("unit_m", unit_m), ("margin_m", margin_m)):
        if value is not None:
            props[key] = value
    return import_geojson(dict(doc, properties=props),
                          terrain_files=dem.TerrainFiles(source.absolute().parent),
                          default_name=source.stem)
