"""Real-world inputs -> SPEC §1 scenarios: GeoJSON (RFC 7946) and QGroundControl ``.plan``
files, placed on the Earth by the same geodesy as the mission conversion (gcs_planner.geo)."""

from gcs_planner.imports.geodetic import ImportResult
from gcs_planner.imports.geojson import import_geojson, load_geojson, scenario_from_geojson
from gcs_planner.imports.qgc import import_qgc_plan, load_qgc_plan, scenario_from_qgc_plan

__all__ = [
    "ImportResult",
    "import_geojson",
    "import_qgc_plan",
    "load_geojson",
    "load_qgc_plan",
    "scenario_from_geojson",
    "scenario_from_qgc_plan",
]
