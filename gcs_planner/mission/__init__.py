"""Missions of SPEC §4: MISSION_ITEM_INT lists built from a planning result, validated, and
written as items JSON, QGroundControl .plan, QGC WPL 110, GeoJSON or KML.

This package knows results and scenarios, never the planner; the MAVLink layer knows only
:class:`Mission` and :class:`MissionItem`.
"""

from __future__ import annotations

from gcs_planner.mission.build import (
    CHOICES,
    FRAMES,
    build_mission,
    build_mission_from_path,
    with_mission_settings,
)
from gcs_planner.mission.formats import (
    FORMATS,
    MEDIA_TYPES,
    SUFFIXES,
    export_mission,
    import_mission,
    import_qgc_plan,
    import_wpl,
)
from gcs_planner.mission.items import (
    FenceCircle,
    Mission,
    MissionItem,
    Threat,
    command_name,
    validate_items,
)

__all__ = [
    "CHOICES",
    "FORMATS",
    "FRAMES",
    "MEDIA_TYPES",
    "SUFFIXES",
    "FenceCircle",
    "Mission",
    "MissionItem",
    "Threat",
    "build_mission",
    "build_mission_from_path",
    "command_name",
    "export_mission",
    "import_mission",
    "import_qgc_plan",
    "import_wpl",
    "validate_items",
    "with_mission_settings",
]
