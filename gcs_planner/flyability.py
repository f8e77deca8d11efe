"""Whether a planned path may be flown (SPEC §3 ``flyable``), and why not, in words.

``flyable`` = ``success`` (every constraint and preference of the paper's model, SPEC §2.12) and
``verification.collision_free`` (the dense check of every clearance, :mod:`gcs_planner.
verification`). ``unflyable_reasons`` says what fails, one line each, the headline first: the
free-space analysis' obstructions (a goal enclosed by kill zones cannot be reached by any path),
then the kill zones the path comes too near, the terrain clearance it breaks, the bounds it
leaves, the constraints and the preferences it misses, each with by how much and where.

Uploads need a flyable result and a scenario that set its ``geo`` (SPEC §6):
:func:`upload_refusal` re-checks a result document from its path, so a stale or edited ``flyable``
cannot let an unsafe mission through.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gcs_planner.errors import NotFlyable
from gcs_planner.evaluation import Preferences, Problem, evaluate_paths, meets, metrics_dict
from gcs_planner.result import PlanResult, headline
from gcs_planner.scenario import Scenario
from gcs_planner.verification import Verification, verify_path

FloatArray = NDArray[np.float64]

#: How a command says "planned, but not flyable" (``gcs-planner plan``, ``upload`` refusing,
#: ``scripts/curl/plan.sh``).
EXIT_NOT_FLYABLE = 3


@dataclass(frozen=True)
class Flyability:
    """``flyable`` and the one-line ``reasons`` (empty when flyable), the headline first."""

    flyable: bool
    reasons: tuple[str, ...]

    @property
    def headline(self) -> str:
        return headline(self.flyable, self.reasons)


def in_metres(scenario: Scenario) -> bool:
    """Whether the scenario gave its ``geo`` (scenario units to metres, and maybe the origin):
    then figures are reported in metres too."""
    return "geo" in scenario.model_fields_set


def assess(scenario: Scenario, *, success: bool, metrics: Mapping[str, Any],
           verification: Verification, obstructions: Sequence[str] = ()) -> Flyability:
    """``flyable`` and its reasons for a path with the global ``metrics`` (the result's
    ``metrics``), the paper's ``success`` and the dense ``verification``; ``obstructions``
    (the free-space analysis) lead the reasons."""
    flyable = bool(success) and verification.collision_free
    if flyable:
        return Flyability(True, ())
    words = _Words(scenario)
    reasons = [*obstructions, *words.verification(verification), *words.model(metrics)]
    if not reasons:
        reasons.append("the planner reports no success")
    return Flyability(False, tuple(dict.fromkeys(reasons)))


def result_fields(scenario: Scenario, problem: Problem, path: FloatArray, *, success: bool,
                  metrics: Mapping[str, Any], verification: Verification | None = None,
                  obstructions: Sequence[str] = ()) -> dict[str, Any]:
    """What every result carries about safety (SPEC §3), as PlanResult keyword arguments:
    ``verification`` (the dense check of ``path`` for ``problem``, its figures also in metres
    when the scenario sets ``geo``), ``flyable`` and ``unflyable_reasons``."""
    v = verification if verification is not None else verify_path(problem, np.asarray(path))
    verdict = assess(scenario, success=success, metrics=metrics, verification=v,
                     obstructions=obstructions)
    return {"verification": document(scenario, v), "flyable": verdict.flyable,
            "unflyable_reasons": list(verdict.reasons)}


def document(scenario: Scenario, verification: Verification) -> dict[str, Any]:
    """The result's ``"verification"``: in metres too when the scenario gives ``geo``."""
    v = verification.in_metres(scenario.geo) if in_metres(scenario) else verification
    return v.to_dict()


def result_problem(result: PlanResult) -> Problem:
    """The problem of a result's path: its scenario, with the result's fixed points (exempt
    from the terrain check like the goal, anchors of the terrain clearance's ramp)."""
    problem = Problem.from_scenario(result.scenario)
    path = np.asarray(result.path, dtype=np.float64)
    fixed = np.asarray(result.fixed_points, dtype=np.float64).reshape(-1, 3)
    if not len(fixed):
        return problem
    match = np.all(np.isclose(path[None, 1:-1], fixed[:, None], rtol=0, atol=1e-9), axis=2)
    indices = tuple(sorted({int(k) + 1 for k in np.nonzero(match)[1]}))
    return problem.with_fixed_points(fixed, indices)


def recheck(result: PlanResult) -> tuple[Flyability, Verification]:
    """Flyability of a result's path computed afresh from its scenario: the metrics of the
    paper's model and the dense verification, with the result's fixed points."""
    scenario = result.scenario
    path = np.asarray(result.path, dtype=np.float64)
    problem = result_problem(result)
    metrics = evaluate_paths(problem, path[None])[0]
    _, _, success = meets(metrics, Preferences.from_scenario(scenario))
    verification = verify_path(problem, path)
    return assess(scenario, success=bool(success), metrics=metrics_dict(metrics),
                  verification=verification), verification


def upload_refusal(result: PlanResult) -> list[str]:
    """Why ``result``'s mission must not be uploaded without force (SPEC §6); empty: it may.
    The result's own reasons come first; the path is re-checked, so a result written before
    the clearance existed, or edited, is judged as it is."""
    fresh, _ = recheck(result)
    reasons: list[str] = []
    if result.flyable is False or not fresh.flyable:
        reasons += list(result.unflyable_reasons or ()) + list(fresh.reasons)
        if not reasons:
            reasons.append("the result is marked not flyable")
    if result.scenario.geo_defaulted:
        origin = result.scenario.geo.origin
        reasons.append(f"the scenario gives no geo origin: the mission sits at the default one "
                       f"({origin.lat}, {origin.lon}), not a place the operator chose")
    return list(dict.fromkeys(reasons))


def check_upload(result: PlanResult, *, force: bool = False) -> list[str]:
    """The reasons :func:`upload_refusal` finds; raises NotFlyable when there are some and the
    upload is not ``force``d (then the caller records it as forced)."""
    reasons = upload_refusal(result)
    if reasons and not force:
        raise NotFlyable(reasons)
    return reasons


#: The key under which a JSON export (.plan, GeoJSON) says the mission is not flyable.
EXPORT_KEY = "gcsPlannerSafety"


def annotate_export(text: str, fmt: str, reasons: Sequence[str]) -> str:
    """A mission export that says it is not flyable, where its format has room (SPEC §6):
    a top-level ``gcsPlannerSafety`` member in a QGroundControl .plan and in GeoJSON (a foreign
    member, RFC 7946 §6.1; both readers ignore keys they do not know), a ``<description>`` of
    the KML document. Items JSON (a bare list) and WPL (no comments) have none: the CLI's
    stderr and the API's ``X-Flyable`` header say it instead."""
    if not reasons:
        return text
    if fmt in ("qgc", "geojson"):
        import json

        doc = json.loads(text)
        doc[EXPORT_KEY] = {"flyable": False, "unflyable_reasons": list(reasons)}
        return json.dumps(doc, indent=2 if fmt == "qgc" else 1) + "\n"
    if fmt == "kml":
        from xml.sax.saxutils import escape

        note = escape("NOT FLYABLE (uploads refuse it without force): " + "; ".join(reasons))
        head, sep, tail = text.partition("<Document>")
        if sep:
            return f"{head}{sep}\n    <description>{note}</description>{tail}"
    return text


class _Words:
    """Sentences about one scenario's figures: lengths in metres when its geo is given (also
    the position as latitude, longitude), else in scenario units."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.metres = in_metres(scenario)
        self.located = not scenario.geo_defaulted

    def length(self, units: float, scale: float) -> str:
        if self.metres:
            return f"{units * scale:.2f} m"
        return f"{units:.4g} units"

    def horizontal(self, units: float) -> str:
        return self.length(units, self.scenario.geo.unit_m)

    def vertical(self, units: float) -> str:
        return self.length(units, self.scenario.geo.vertical_unit_m)

    def zone_length(self, units: float, shape: str | None) -> str:
        geo = self.scenario.geo
        scale = geo.unit_m if shape == "cylinder" else min(geo.unit_m, geo.vertical_unit_m)
        return self.length(units, scale)

    def where(self, segment: int, point: Sequence[float] | None) -> str:
        if point is None:
            return ""
        x, y, z = (float(v) for v in point)
        text = f" on segment {segment} (waypoints {segment}-{segment + 1}) at x {x:.3f}, " \
               f"y {y:.3f}, z {z:.3f}"
        if self.located:
            from gcs_planner.geo import scenario_to_geodetic

            p = scenario_to_geodetic(x, y, z, self.scenario.geo)
            text += f" ({p.lat:.6f}, {p.lon:.6f})"
        return text

    def verification(self, v: Verification) -> list[str]:
        out: list[str] = []
        z = v.required_zone_clearance
        if v.zones_violated:
            k, shape = v.nearest_missile, v.nearest_missile_shape
            clearance = v.kill_zone_clearance
            need = self.zone_length(z, shape)
            if clearance <= 0:
                what = f"the path enters kill zone {k} ({shape}, missiles.{k}) by " \
                       f"{self.zone_length(-clearance, shape)}"
            else:
                what = f"the path passes {self.zone_length(clearance, shape)} from kill " \
                       f"zone {k} ({shape}, missiles.{k})"
            where = self.where(v.kill_zone_segment, v.kill_zone_point)
            need = f" where the zones clearance is {need} (limits.clearance.zones {z:g})" \
                if z > 0 else ""
            out.append(f"{what}{need}{where}")
            others = [m for m in v.zones_violated if m != k]
            if others:
                listed = ", ".join(str(m) for m in others[:10])
                more = f" and {len(others) - 10} more" if len(others) > 10 else ""
                out.append(f"the path also comes nearer than the zones clearance to kill "
                           f"zones {listed}{more}")
        if not v.terrain_margin >= -1e-9:
            height = v.terrain_margin + v.terrain_margin_required
            need = self.vertical(v.terrain_margin_required)
            t = v.required_terrain_clearance
            state = (f"{self.vertical(height)} above" if height > 0 else
                     f"{self.vertical(-height)} below")
            ramp = "" if v.terrain_margin_required >= t else \
                " (less near the start, goal and fixed points, within the slope limits)"
            bound = "" if v.terrain_error_bound == 0 else \
                f" (a safe bound: the check errs by at most {self.vertical(v.terrain_error_bound)})"
            need = f" where {need} are required (limits.clearance.terrain {t:g}{ramp})" \
                if v.terrain_margin_required > 0 else ""
            where = self.where(v.terrain_margin_segment, v.terrain_margin_point)
            out.append(f"the path is {state} the terrain{need}{where}{bound}")
        if not v.inside_bounds:
            k = v.outside_point
            b = self.scenario.bounds
            out.append(f"waypoint {k} lies outside bounds (x {list(b.x)}, y {list(b.y)}, "
                       f"z {list(b.z)})")
        return out

    def model(self, metrics: Mapping[str, Any]) -> list[str]:
        """The constraints (eqs. 9-14) and the preferences (Table III) the path misses."""
        s = self.scenario
        lim, prefs = s.limits, s.preferences
        out: list[str] = []

        def count(key: str) -> int:
            value = metrics.get(key)
            return int(value) if isinstance(value, int | float) and math.isfinite(value) else 0

        def value(key: str) -> float:
            v = metrics.get(key)
            return float(v) if isinstance(v, int | float) else math.inf

        if n := count("turn_violations"):
            out.append(f"{n} turn{'s' if n > 1 else ''} sharper than {lim.max_turn_deg:g} deg "
                       "(limits.max_turn_deg)")
        if n := count("slope_violations"):
            out.append(f"{n} segment{'s' if n > 1 else ''} steeper than the slope limits "
                       f"{list(lim.slope)} (limits.slope)")
        if n := count("terrain_violations"):
            out.append(f"{n} dividing point{'s' if n > 1 else ''} below the terrain plus its "
                       "clearance (eqs. 11-12)")
        if n := count("map_violations"):
            out.append(f"{n} waypoint{'s' if n > 1 else ''} outside the map (eqs. 13-14)")
        f1, f2, f3, f4 = (value(k) for k in ("path_length_ratio", "kill", "radar", "altitude"))
        if not f1 < prefs.path_length_ratio:
            out.append(f"path length ratio {f1:.4g} is not below {prefs.path_length_ratio:g} "
                       f"(preferences.path_length_ratio) by {f1 - prefs.path_length_ratio:.3g}")
        if not f2 <= prefs.kill:
            out.append(f"kill probability {f2:.4g} exceeds {prefs.kill:g} (preferences.kill) "
                       f"by {f2 - prefs.kill:.3g}")
        if not f3 < prefs.radar:
            out.append(f"radar detection {f3:.4g} is not below {prefs.radar:g} "
                       f"(preferences.radar) by {f3 - prefs.radar:.3g}")
        if not f4 < prefs.altitude:
            out.append(f"flight altitude {f4:.4g} is not below {prefs.altitude:g} "
                       f"(preferences.altitude) by {f4 - prefs.altitude:.3g}")
        return out


__all__ = ["EXIT_NOT_FLYABLE", "EXPORT_KEY", "Flyability", "annotate_export", "assess",
           "check_upload", "document", "in_metres", "recheck", "result_fields", "result_problem",
           "upload_refusal"]
