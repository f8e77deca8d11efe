"""Tuning of separate-jade-plus (docs/plus.md says how each value was chosen)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PlusSettings:
    """Every constant of separate-jade-plus in one place."""

    #: wall-clock budget (s) of the whole plan (elapsed_s) when the scenario sets none: past it
    #: the best path so far is returned; the first seed is always made
    budget_s: float = 0.05
    #: time kept for the final smoothing and check: this share of the budget, at most this long
    final_share: float = 0.2
    final_reserve_s: float = 0.02
    #: how long past the budget the search may go on while no path succeeds (s, from the start)
    rescue_s: float = 2.0
    #: generations without a better path before the populations restart around the best one,
    #: and (after a restart) before the run stops
    patience: int = 3
    restarts: int = 1
    #: the seeds in the order they are tried, as (lattice margin: how far a node keeps from the
    #: kill zones, radar weight: the cost of radar risk against length, see
    #: lattice.cheapest_paths); the first is always made, the others while time remains
    seeds: tuple[tuple[float, float], ...] = ((0.02, 0.01), (0.03, 0.0), (0.02, 0.0),
                                              (0.02, 0.04))
    #: a lattice node flies max(cruise, required(p) + lift) above the terrain (required(p) the
    #: scenario's terrain clearance, SPEC §1)
    cruise: float = 0.1
    lift: float = 0.1
    #: with a terrain clearance, the path may leave the start (and reach the goal, each fixed
    #: point) by a chord to a lattice node this far from it (lattice.mark_ends)
    end_reach: float = 0.5
    #: the lattice covers this band around each leg's line first (the whole map when the
    #: band's path comes within ``band_edge`` of its edge)
    lattice_band: float | None = 3.0
    band_edge: float = 0.3
    #: chords of the shortcut and the smoothing keep these from zones and terrain
    chord_zone_margin: float = 0.01
    chord_terrain_margin: float = 0.02
    #: a path counts as collision-free when the dense check finds it keeps these beyond the
    #: scenario's clearances (a safety margin against rounding)
    check_zone_margin: float = 0.002
    check_terrain_margin: float = 0.002
    #: the evolution sees kill zones and terrain inflated by these
    evolution_zone_margin: float = 0.03
    evolution_terrain_margin: float = 0.015
    #: half-sizes of the boxes around the seed's waypoints: across (y') and up (z)
    box_across: float = 0.3
    box_up: float = 0.25
    #: spread of the initial population around the seed, as a share of the box
    spread: float = 0.3
    #: at least this many intermediate waypoints per leg for the evolution to move
    min_waypoints: int = 1
    #: run the separate evolution at all (off: seed, shortcut and smoothing only)
    evolve: bool = True


DEFAULT = PlusSettings()
