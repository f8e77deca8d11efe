"""Figures of a result: the path over the terrain (the paper's Fig. 9 view) with the altitude
profile along its track, and its convergence.

The profile shows what the dense verification checks (SPEC §1, §3): the path's height, the
terrain under it, the terrain plus the clearance required there (ramping from the start, goal
and fixed points), and every kill zone the track crosses in plan view, drawn as the band of
heights it covers there (widened by the zones clearance) and marked as passed over, under or
through.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch
from numpy.typing import ArrayLike, NDArray

from gcs_planner.result import PlanResult, headline
from gcs_planner.scenario import Scenario
from gcs_planner.terrain import terrain_from_spec

if TYPE_CHECKING:
    from gcs_planner.evaluation import Problem

FloatArray = NDArray[np.float64]

KILL, RADAR = "tab:red", "tab:orange"
#: how a crossed zone is marked, by the path's relation to it
RELATION_COLOUR = {"over": "tab:green", "under": "tab:purple", "through": "black"}


def draw_scenario(ax: Axes, scenario: Scenario, *, resolution: int = 200) -> None:
    """Terrain contours, kill zones (red) and radar zones (orange) of ``scenario`` on ``ax``:
    balls as outlines, cylinders filled (they stand from the ground to the ceiling)."""
    b = scenario.bounds
    xs = np.linspace(b.x[0], b.x[1], resolution)
    ys = np.linspace(b.y[0], b.y[1], resolution)
    grid_x, grid_y = np.meshgrid(xs, ys)
    heights = terrain_from_spec(scenario.terrain).height(grid_x, grid_y)
    filled = ax.contourf(grid_x, grid_y, heights, levels=14, cmap="terrain", alpha=0.8)
    ax.contour(grid_x, grid_y, heights, levels=14, colors="k", linewidths=0.3, alpha=0.4)
    ax.figure.colorbar(filled, ax=ax, shrink=0.8, label="terrain height (scenario units)")
    for radar in scenario.radars:
        cylinder = radar.shape == "cylinder"
        ax.add_patch(Circle((radar.at[0], radar.at[1]), radar.radius, fill=cylinder,
                            facecolor=RADAR, alpha=0.15 if cylinder else 1.0,
                            edgecolor=RADAR, linestyle="--", linewidth=0.8))
    for missile in scenario.missiles:
        cylinder = missile.shape == "cylinder"
        ax.add_patch(Circle((missile.at[0], missile.at[1]), missile.radius,
                            facecolor=KILL if cylinder else "none",
                            alpha=0.35 if cylinder else 1.0, edgecolor=KILL, linewidth=1.0))
    ax.set_xlim(*b.x)
    ax.set_ylim(*b.y)
    ax.set_aspect("equal")
    ax.set_xlabel("x (scenario units)")
    ax.set_ylabel("y (scenario units)")


def zone_legend() -> list[Patch | Line2D]:
    """Legend entries for the zone kinds :func:`draw_scenario` draws."""
    return [
        Patch(facecolor="none", edgecolor=KILL, label="kill zone, ball"),
        Patch(facecolor=KILL, alpha=0.35, edgecolor=KILL, label="kill zone, cylinder"),
        Patch(facecolor="none", edgecolor=RADAR, linestyle="--", label="radar, ball"),
        Patch(facecolor=RADAR, alpha=0.15, edgecolor=RADAR, linestyle="--",
              label="radar, cylinder"),
    ]


def draw_path(ax: Axes, path: np.ndarray, *, label: str | None = None, color: str = "tab:blue",
              fixed_points: list[list[float]] | None = None) -> None:
    """A path (N_w, 3) with its waypoints; start, goal and fixed points marked."""
    ax.plot(path[:, 0], path[:, 1], "-o", color=color, markersize=3.5, linewidth=1.6,
            label=label)
    ax.plot(*path[0, :2], marker="s", color="k", markersize=8, linestyle="none", label="start")
    ax.plot(*path[-1, :2], marker="*", color="k", markersize=12, linestyle="none", label="goal")
    if fixed_points:
        fp = np.asarray(fixed_points)
        ax.plot(fp[:, 0], fp[:, 1], marker="D", color="m", markersize=7, linestyle="none",
                label="fixed point")


@dataclass(frozen=True)
class Crossing:
    """A kill zone the path's track crosses in plan view, from along-track ``start`` to ``end``
    (scenario units), and whether the path passes over, under or through it there (its
    clearance included)."""

    missile: int
    shape: str
    start: float
    end: float
    relation: str  # "over", "under" or "through"
    where: FloatArray  # (k,) indices into the profile's samples
    bottom: FloatArray  # (k,) the zone's lowest height there, clearance included
    top: FloatArray  # (k,) its highest


@dataclass(frozen=True)
class Profile:
    """The path sampled along its track: horizontal distance ``along`` from the start (S,),
    the path's height ``z``, the ``terrain`` under it and the clearance ``required`` there, all
    in scenario units; ``waypoints`` (N,) are the path points' distances; ``crossings`` the
    kill zones the track crosses."""

    along: FloatArray
    z: FloatArray
    terrain: FloatArray
    required: FloatArray
    waypoints: FloatArray
    crossings: tuple[Crossing, ...]


def profile(result: PlanResult, *, samples: int = 2000) -> Profile:
    """The altitude profile of ``result``'s path (:class:`Profile`)."""
    from gcs_planner.flyability import result_problem

    return track_profile(result_problem(result), result.path, samples=samples)


def track_profile(problem: Problem, path: ArrayLike, *, samples: int = 2000) -> Profile:
    """The altitude profile of any ``path`` (N, 3) over ``problem``: a path still being
    planned, too (the service's page draws it as the run improves it)."""
    path = np.asarray(path, dtype=np.float64)
    legs = np.hypot(*np.diff(path[:, :2], axis=0).T)
    waypoints = np.concatenate([[0.0], np.cumsum(legs)])
    along = np.unique(np.concatenate([np.linspace(0.0, waypoints[-1], samples), waypoints]))
    k = np.clip(np.searchsorted(waypoints, along, side="right") - 1, 0, len(path) - 2)
    span = np.where(legs[k] > 0, legs[k], 1.0)
    t = np.clip((along - waypoints[k]) / span, 0.0, 1.0)[:, None]
    pts = path[k] + t * (path[k + 1] - path[k])
    terrain = problem.ground(pts)
    required = problem.required_clearance(pts)
    crossings = []
    m = problem.n_missiles
    top_of_space = float(problem.bounds[2, 1])
    for j in range(m):
        c, r = problem.threat_centre[j], problem.threat_radius[j] + problem.zone_margin
        cylinder = problem.threat_vertical_weight[j] == 0
        dh = np.hypot(pts[:, 0] - c[0], pts[:, 1] - c[1])
        inside = dh < r
        # each contiguous run of samples within the zone's disc is one crossing
        edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(np.int8), [0]])))
        for first, last in zip(edges[::2], edges[1::2], strict=True):
            idx = np.arange(first, last)
            half = np.sqrt(np.maximum(r * r - dh[idx] ** 2, 0.0))
            # what lies below the ground is no airspace: a ball's band starts at the terrain
            bottom = terrain[idx] if cylinder else np.maximum(c[2] - half, terrain[idx])
            top = np.full(len(idx), top_of_space) if cylinder else c[2] + half
            z = pts[idx, 2]
            relation = ("over" if np.all(z > top) else
                        "under" if np.all(z < bottom) else "through")
            keep = top > bottom  # a ball buried under the terrain there covers no heights
            idx, bottom, top = idx[keep], bottom[keep], top[keep]
            if idx.size == 0:
                continue
            crossings.append(Crossing(j, "cylinder" if cylinder else "ball",
                                      float(along[idx[0]]), float(along[idx[-1]]), relation,
                                      idx, bottom, top))
    return Profile(along, pts[:, 2], terrain, required, waypoints, tuple(crossings))


def verdict_title(result: PlanResult, width: int = 110) -> tuple[str, bool]:
    """The figure's headline: flyable, or NOT flyable and why (the first reason), and whether
    it is flyable; a result without the assessment is re-checked."""
    from gcs_planner.flyability import recheck

    if result.flyable is None:
        fresh, _ = recheck(result)
        flyable, reasons = fresh.flyable, list(fresh.reasons)
    else:
        flyable, reasons = bool(result.flyable), list(result.unflyable_reasons or [])
    if flyable:
        return f"{result.scenario.name}: flyable", True
    more = f" (+{len(reasons) - 1} more)" if len(reasons) > 1 else ""
    text = f"{result.scenario.name}: NOT flyable: {headline(flyable, reasons)}{more}"
    return "\n".join(textwrap.wrap(text, width)[:3]), False


def draw_profile(ax: Axes, result: PlanResult, prof: Profile) -> None:
    """The altitude profile on ``ax``: heights in metres when the scenario gives geo."""
    from gcs_planner.flyability import in_metres

    metres = in_metres(result.scenario)
    geo = result.scenario.geo
    hs, vs = (geo.unit_m, geo.vertical_unit_m) if metres else (1.0, 1.0)
    unit = "m" if metres else "scenario units"
    x = prof.along * hs
    ax.fill_between(x, 0 if prof.terrain.min() >= 0 else prof.terrain.min() * vs,
                    prof.terrain * vs, color="peru", alpha=0.5, label="terrain")
    ax.plot(x, (prof.terrain + prof.required) * vs, color="saddlebrown", linestyle="--",
            linewidth=1.0, label="terrain + required clearance")
    for crossing in prof.crossings:
        xs = x[crossing.where]
        ax.fill_between(xs, crossing.bottom * vs, crossing.top * vs, color=KILL, alpha=0.25,
                        linewidth=0)
        ax.text(float(xs.mean()), float(crossing.top.max() * vs), f"{crossing.missile}: "
                f"{crossing.relation}", ha="center", va="bottom", fontsize=6,
                color=RELATION_COLOUR[crossing.relation])
    ax.plot(x, prof.z * vs, color="tab:blue", linewidth=1.5, label="path")
    ax.plot(prof.waypoints * hs, np.interp(prof.waypoints, prof.along, prof.z) * vs, "o",
            color="tab:blue", markersize=3)
    handles = ax.get_legend_handles_labels()[0]
    if prof.crossings:
        handles.append(Patch(facecolor=KILL, alpha=0.25, label="kill zone crossed "
                             "(with its clearance)"))
    ax.legend(handles=handles, loc="best", fontsize=6, ncol=2)
    ax.set_xlim(float(x[0]), float(x[-1]))
    ax.set_xlabel(f"distance along the track ({unit})")
    ax.set_ylabel(f"height ({unit})")


def plot_path(result: PlanResult, output: str | Path) -> None:
    """Write the Fig. 9 view of ``result`` with its altitude profile to ``output`` (PNG); the
    title says whether the path is flyable, and why not."""
    fig, (ax, low) = plt.subplots(2, 1, figsize=(7.5, 9.5), dpi=120,
                                  gridspec_kw={"height_ratios": [3, 1.4]})
    draw_scenario(ax, result.scenario)
    m = result.metrics
    path = np.asarray(result.path)
    draw_path(ax, path, label=f"{result.algorithm} (PLR {m['path_length_ratio']:.3f})",
              fixed_points=result.fixed_points)
    prof = profile(result)
    for crossing in prof.crossings:
        centre = result.scenario.missiles[crossing.missile].at
        ax.annotate(f"{crossing.missile}: {crossing.relation}", (centre[0], centre[1]),
                    fontsize=6, ha="center", va="center",
                    color=RELATION_COLOUR[crossing.relation])
    handles, _ = ax.get_legend_handles_labels()
    ax.legend(handles=[*handles, *zone_legend()], loc="lower right", fontsize=6)
    status = "success" if result.success else ("feasible" if result.feasible else "infeasible")
    ax.set_title(f"{status}, kill {m['kill']:.3g}, radar {m['radar']:.2f}, "
                 f"altitude {m['altitude']:.3f}", fontsize=8)
    title, flyable = verdict_title(result)
    fig.suptitle(title, fontsize=9, color="darkgreen" if flyable else "darkred")
    draw_profile(low, result, prof)
    fig.tight_layout()
    fig.savefig(output)
    plt.close(fig)


def plot_convergence(result: PlanResult, output: str | Path) -> None:
    """Write the per-generation history of the kept path to ``output`` (PNG): each objective with
    its preference (Table III) and the constraint violations; G_c, G_s, G_t marked."""
    hist = result.history
    if not hist:
        raise ValueError("the result has no history to draw")
    gens = np.array([h["generation"] for h in hist])
    prefs = result.scenario.preferences
    panels = [("path_length_ratio", "PLR f1", prefs.path_length_ratio),
              ("kill", "PKill f2", prefs.kill), ("radar", "RRD f3", prefs.radar),
              ("altitude", "FA f4", prefs.altitude), ("violations", "violations g1-g4", 0.0)]
    fig, axes = plt.subplots(len(panels), 1, figsize=(7, 8.5), dpi=110, sharex=True)
    for ax, (key, label, pref) in zip(axes, panels, strict=True):
        ax.plot(gens, [h[key] for h in hist], color="tab:blue", linewidth=1.3)
        ax.axhline(pref, color="tab:red", linestyle=":", linewidth=1)
        ax.set_ylabel(label, fontsize=8)
        for name, style in (("constraints", "--"), ("primary", "-."), ("all", ":")):
            g = result.convergence.get(name)
            if g is not None:
                ax.axvline(g, color="gray", linestyle=style, linewidth=0.8)
    axes[-1].set_xlabel("generation (G_c --, G_s -., G_t ..)")
    axes[0].set_title(f"{result.scenario.name}, {result.algorithm}, seed {result.seed}: best path "
                      "kept so far", fontsize=9)
    fig.tight_layout()
    fig.savefig(output)
    plt.close(fig)
