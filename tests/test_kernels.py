"""The compiled kernels (gcs_planner.kernels) compute what the numpy reference computes: the
local and global functions on random batches, and a generation of Table I, within 1e-9
relative (violation counts exactly), over balls, cylinders, Shekel, grid, flat, raised and
DEM-backed terrains, with and without clearance, fixed points and headings."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rasterio
from pyproj import Transformer
from rasterio.transform import Affine

from gcs_planner import kernels
from gcs_planner.encoding import CartesianFrame, RotatedFrame
from gcs_planner.evaluation import (
    G1,
    Preferences,
    Problem,
    evaluate_paths,
    evaluate_paths_numpy,
    evaluate_waypoints,
    evaluate_waypoints_numpy,
    meets,
    select_final,
    select_final_numpy,
)
from gcs_planner.planners.plus.problems import inflated
from gcs_planner.planners.separate_jade import SeparateJADE
from gcs_planner.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parent.parent
RTOL = 1e-9


def scenario_file(name: str, **changes: Any) -> Scenario:
    doc = load_scenario(ROOT / "scenarios" / f"{name}.json").model_dump(mode="json")
    doc.update(changes)
    return Scenario.from_dict(doc)


def mixed_doc(terrain: dict[str, Any], clearance: dict[str, float]) -> dict[str, Any]:
    rng = np.random.default_rng(5)
    sites = rng.uniform(1.0, 9.0, size=(40, 2)).round(3).tolist()
    return {
        "bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.5]},
        "terrain": terrain,
        "start": [0.5, 0.5], "goal": [9.6, 9.6],
        "vias": [[6.0, 2.0]],
        "missiles": [{"at": s, "radius": 0.2 + 0.01 * i,
                      "shape": "cylinder" if i % 3 == 0 else "ball"} for i, s in enumerate(sites)],
        "radars": [{"at": s, "radius": 0.75, "intensity": 0.25,
                    "shape": "cylinder" if i % 4 == 0 else "ball"}
                   for i, s in enumerate(sites[::2])] + [{"at": [5.0, 5.0, 0.3], "radius": 1.1}],
        "limits": {"clearance": clearance, "slope": [-0.8, 1.2], "max_turn_deg": 70},
    }


def grid_terrain() -> dict[str, Any]:
    rng = np.random.default_rng(8)
    heights = rng.uniform(0.0, 0.6, size=(23, 31)).round(4).tolist()
    return {"kind": "grid", "origin": [-0.2, -0.3], "spacing": [0.35, 0.48],
            "heights": heights}


def dem_scenario(tmp_path: Path) -> Scenario:
    """A DEM in UTM 55S around the default origin, 30 m pixels, read as a geotiff terrain."""
    lat, lon = -35.363261, 149.16523
    east, north = Transformer.from_crs("EPSG:4326", "EPSG:32755", always_xy=True).transform(
        lon, lat)
    size, pixel = 120, 30.0
    transform = (Affine.translation(east - size * pixel / 2, north + size * pixel / 2)
                 @ Affine.scale(pixel, -pixel))
    cols, rows = np.meshgrid(np.arange(size) + 0.5, np.arange(size) + 0.5)
    e, n = transform.c + pixel * cols, transform.f - pixel * rows
    data = (600.0 + 60.0 * np.sin(e / 400.0) * np.cos(n / 300.0)).astype("float32")
    with rasterio.open(tmp_path / "dem.tif", "w", driver="GTiff", height=size, width=size,
                       count=1, dtype="float32", crs="EPSG:32755", transform=transform) as dst:
        dst.write(data, 1)
    doc = mixed_doc({"kind": "geotiff", "path": "dem.tif"}, {"terrain": 0.1, "zones": 0.05})
    doc.update(bounds={"x": [-8, 8], "y": [-6, 7], "z": [-2.0, 3.0]}, start=[-7.0, -5.0],
               goal=[7.0, 6.0], vias=[],
               geo={"origin": {"lat": lat, "lon": lon, "alt_amsl_m": 560.0}, "unit_m": 100.0,
                    "vertical_unit_m": 100.0})
    doc["missiles"] = [dict(m, at=[m["at"][0] * 1.6 - 8, m["at"][1] * 1.3 - 6])
                       for m in doc["missiles"]]
    doc["radars"] = [dict(r, at=[r["at"][0] * 1.6 - 8, r["at"][1] * 1.3 - 6])
                     for r in doc["radars"]]
    path = tmp_path / "dem.json"
    path.write_text(Scenario.model_validate(doc).model_dump_json(), encoding="utf-8")
    return load_scenario(path)


def problems(tmp_path: Path) -> dict[str, Problem]:
    default = {"terrain": 0.1, "zones": 0.05}
    paper = Problem.from_scenario(scenario_file("paper-120"))
    flank = Problem.from_scenario(scenario_file("flank-60"))
    mixed = Problem.from_scenario(Scenario.from_dict(mixed_doc({"kind": "shekel"}, default)))
    grid = Problem.from_scenario(Scenario.from_dict(mixed_doc(grid_terrain(),
                                                              {"terrain": 0.2, "zones": 0.1})))
    flat = Problem.from_scenario(Scenario.from_dict(mixed_doc({"kind": "flat", "height": 0.2},
                                                              default)))
    east = np.array([1.0, 0.0, 0.0])
    leg = replace(grid.leg(np.array([6.0, 2.0, 0.4]), grid.goal), start_heading=east,
                  goal_heading=np.array([0.0, 1.0, 0.0]), start_tolerance=math.radians(20),
                  goal_tolerance=math.radians(35))
    return {
        "paper-120 (balls, Shekel, no clearance)": paper,
        "flank-60 (cylinders, default clearance)": flank,
        "mixed zones, via anchor, Shekel": mixed,
        "mixed zones, grid terrain, wide clearance": grid,
        "flat terrain raised by a margin": inflated(flat, 0.03, 0.015),
        "a leg with headings and route anchors": leg,
        "DEM-backed grid": Problem.from_scenario(dem_scenario(tmp_path)),
    }


@pytest.fixture(scope="module")
def cases(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Problem]:
    return problems(tmp_path_factory.mktemp("dem"))


CASES = ["paper-120 (balls, Shekel, no clearance)", "flank-60 (cylinders, default clearance)",
         "mixed zones, via anchor, Shekel", "mixed zones, grid terrain, wide clearance",
         "flat terrain raised by a margin", "a leg with headings and route anchors",
         "DEM-backed grid"]


def random_points(problem: Problem, rng: np.random.Generator, shape: tuple[int, ...]
                  ) -> np.ndarray:
    """Points over the bounds and a little beyond, from the ground to the ceiling, some of
    them on the start (the heading term), some repeated (zero-length segments)."""
    b = problem.bounds
    pad = 0.05 * (b[:2, 1] - b[:2, 0])
    lo = np.array([b[0, 0] - pad[0], b[1, 0] - pad[1], b[2, 0]])
    hi = np.array([b[0, 1] + pad[0], b[1, 1] + pad[1], b[2, 1]])
    pts = lo + (hi - lo) * rng.random((*shape, 3))
    ground = problem.ground(pts)
    low = rng.random(shape) < 0.5  # half of them near the ground, where the clearance bites
    pts[..., 2] = np.where(low, ground + rng.uniform(-0.05, 0.25, shape), pts[..., 2])
    return pts


def assert_rows_equal(ours: np.ndarray, reference: np.ndarray) -> None:
    """Counts exactly, objectives within RTOL (and 1e-12 absolute: FA of a point on the ground
    is the difference of two evaluations of the terrain there, 0 up to their rounding)."""
    np.testing.assert_array_equal(ours[..., G1:], reference[..., G1:])
    np.testing.assert_allclose(ours[..., :G1], reference[..., :G1], rtol=RTOL, atol=1e-12)


def test_the_kernels_are_used_for_every_terrain_kind(cases: dict[str, Problem]) -> None:
    assert all(problem.packed is not None for problem in cases.values())


@pytest.mark.parametrize("case", CASES)
def test_the_local_functions_equal_the_numpy_reference(cases: dict[str, Problem],
                                                       case: str) -> None:
    problem = cases[case]
    rng = np.random.default_rng(21)
    previous = random_points(problem, rng, (6, 40))
    candidates = random_points(problem, rng, (6, 40))
    previous[:, :5] = problem.start  # the start heading applies to these
    candidates[:, 5:8] = previous[:, 5:8]  # zero-length segments
    candidates[:, 8:10, :2] = previous[:, 8:10, :2]  # vertical ones
    last = np.array([False, True, False, True, True, False])
    ours = evaluate_waypoints(problem, previous, candidates, last=last, n_waypoints=12)
    reference = evaluate_waypoints_numpy(problem, previous, candidates, last=last,
                                         n_waypoints=12)
    assert_rows_equal(ours, reference)
    assert reference[..., 1].max() > 0 and reference[..., 6].max() > 0  # kill zones, terrain


@pytest.mark.parametrize("case", CASES)
def test_the_global_functions_equal_the_numpy_reference(cases: dict[str, Problem],
                                                        case: str) -> None:
    problem = cases[case]
    rng = np.random.default_rng(22)
    inner = random_points(problem, rng, (50, 7))
    paths = np.concatenate([np.broadcast_to(problem.start, (50, 1, 3)), inner,
                            np.broadcast_to(problem.goal, (50, 1, 3))], axis=1)
    paths[:10, 4] = paths[:10, 3]  # repeated points
    for exempt in ((), (3,), (2, 6)):
        p = replace(problem, terrain_exempt=exempt)
        assert_rows_equal(evaluate_paths(p, paths), evaluate_paths_numpy(p, paths))


def test_points_on_the_threat_cells_edges_score_as_in_numpy(cases: dict[str, Problem]) -> None:
    problem = cases["mixed zones, via anchor, Shekel"]
    rng = np.random.default_rng(6)
    size, origin = problem.threats.cell_size, problem.threats.origin
    edges = np.column_stack([origin[0] + size * rng.integers(0, 40, 120),
                             origin[1] + size * rng.integers(0, 40, 120),
                             rng.uniform(0.0, 0.6, 120)]).reshape(2, 60, 3)
    starts = np.roll(edges, 1, axis=1)
    last = np.array([False, True])
    assert_rows_equal(
        evaluate_waypoints(problem, starts, edges, last=last, n_waypoints=8),
        evaluate_waypoints_numpy(problem, starts, edges, last=last, n_waypoints=8))


def test_a_grid_terrain_is_bilinear_between_its_nodes_and_clamped_outside(
        cases: dict[str, Problem]) -> None:
    problem = cases["mixed zones, grid terrain, wide clearance"]
    terrain = problem.terrain
    packed = kernels.pack_terrain(terrain)
    assert packed is not None and packed[0] == kernels.GRID
    rng = np.random.default_rng(3)
    nodes = np.column_stack([rng.choice(terrain.xs, 50), rng.choice(terrain.ys, 50),  # type: ignore[attr-defined]
                             np.zeros(50)])
    inside = np.column_stack([rng.uniform(-0.2, 10.3, 200), rng.uniform(-0.3, 10.2, 200),
                              np.zeros(200)])
    outside = np.column_stack([rng.uniform(-3, 13, 200), rng.uniform(-3, 13, 200), np.zeros(200)])
    pts = np.vstack([nodes, inside, outside])
    out = np.empty(len(pts))
    kernels.point_heights(*packed, pts, out)
    np.testing.assert_allclose(out, problem.ground(pts), rtol=RTOL, atol=1e-12)


def step_both(problem: Problem, encoding: Any, n_w: int, generations: int) -> None:
    """The compiled generation against the numpy one (plain order), each started from the
    other's state, so that a comparison never follows a divergence."""
    kwargs: dict[str, Any] = {"n_waypoints": n_w, "population": 10, "generations": generations}
    ours = SeparateJADE(problem, encoding, rng=np.random.default_rng(4), engine="numba",
                        **kwargs)
    ref = SeparateJADE(problem, encoding, rng=np.random.default_rng(4), engine="numpy",
                       schedule="sequential", **kwargs)
    a, b = ours.initialize(), ref.initialize()
    assert_rows_equal(a.metrics, b.metrics)
    moved = 0
    for t in range(1, generations + 1):
        slot = (t - 1) % ref.ring
        ours.encoded[0], ours.points[0] = ref.encoded[slot], ref.points[slot]
        ours.fitness[0] = ref.fitness[slot]
        ours.mu_cr[:], ours.mu_f[:] = ref.mu_cr, ref.mu_f
        a, b = ours.step(), ref.step()
        np.testing.assert_allclose(a.paths, b.paths, rtol=RTOL, atol=1e-12)
        assert_rows_equal(a.metrics, b.metrics)
        np.testing.assert_allclose(ours.mu_cr, ref.mu_cr, rtol=RTOL)
        np.testing.assert_allclose(ours.mu_f, ref.mu_f, rtol=RTOL)
        np.testing.assert_array_equal(ours.won[0], ref.won[t % ref.ring])
        moved += int(ours.won[0].sum())
    assert moved > 0


@pytest.mark.parametrize("case", CASES)
def test_a_compiled_generation_of_table_1_equals_the_numpy_one(cases: dict[str, Problem],
                                                               case: str) -> None:
    problem = cases[case]
    step_both(problem, RotatedFrame(problem.start, problem.goal, problem.bounds, 9), 9, 12)


def test_a_compiled_generation_in_cartesian_coordinates_equals_the_numpy_one(
        cases: dict[str, Problem]) -> None:
    problem = cases["paper-120 (balls, Shekel, no clearance)"]
    step_both(problem, CartesianFrame(problem.bounds, 10), 10, 12)


def test_a_whole_seeded_run_is_the_same_with_either_engine() -> None:
    problem = Problem.from_scenario(scenario_file("paper-30"))
    frame = RotatedFrame(problem.start, problem.goal, problem.bounds, 12)
    runs = []
    for engine in ("numba", "numpy"):
        jade = SeparateJADE(problem, frame, n_waypoints=12, population=10, generations=40,
                            rng=np.random.default_rng(9), engine=engine)  # type: ignore[arg-type]
        jade.initialize()
        runs.append([jade.step() for _ in range(40)][-1])
    np.testing.assert_allclose(runs[0].paths, runs[1].paths, rtol=RTOL, atol=1e-12)


def test_the_kernels_can_be_turned_off(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(kernels, "ENABLED", False)
    problem = Problem.from_scenario(scenario_file("paper-7"))
    assert problem.packed is None
    jade = SeparateJADE(problem, RotatedFrame(problem.start, problem.goal, problem.bounds, 7),
                        n_waypoints=7, population=10, generations=2,
                        rng=np.random.default_rng(1))
    assert jade.engine == "numpy"
    with pytest.raises(ValueError, match="no compiled form"):
        SeparateJADE(problem, jade.encoding, n_waypoints=7, population=10, generations=2,
                     rng=np.random.default_rng(1), engine="numba")


def test_the_compiled_final_selection_picks_what_the_numpy_one_picks() -> None:
    rng = np.random.default_rng(12)
    prefs = Preferences()
    for _ in range(400):
        n = int(rng.integers(1, 14))
        f = np.column_stack([rng.choice([1.0, 1.2, 1.4, 1.6], n),
                             rng.choice([0.0, 0.5, 0.52, 2.0], n),
                             rng.choice([10.0, 29.0, 31.0], n), rng.choice([0.1, 0.4, 0.6], n)])
        g = rng.integers(0, 2, (n, 4)) * (rng.random((n, 4)) < 0.3)
        metrics = np.column_stack([f, g.astype(float)])
        for p in (None, prefs):
            assert select_final(metrics, p) == select_final_numpy(metrics, p)


def test_whether_one_path_meets_the_preferences_is_read_as_for_a_batch() -> None:
    rng = np.random.default_rng(13)
    rows = np.column_stack([rng.choice([1.0, 1.5, 1.6], 300), rng.choice([0.0, 0.1], 300),
                            rng.choice([29.0, 30.0], 300), rng.choice([0.4, 0.5], 300),
                            rng.integers(0, 2, (300, 4)) * (rng.random((300, 4)) < 0.2)])
    batch = meets(rows, Preferences())
    for k, row in enumerate(rows):
        assert tuple(bool(v) for v in meets(row, Preferences())) == tuple(
            bool(b[k]) for b in batch)


def test_the_compiled_dominance_counts_are_the_priority_dominance_of_every_pair() -> None:
    from gcs_planner.evaluation import waypoint_dominates
    from gcs_planner.kernels import dominance_counts

    rng = np.random.default_rng(14)
    for _ in range(40):
        n = int(rng.integers(2, 40))
        objectives = rng.integers(0, 3, (n, 4)).astype(float)
        violations = rng.integers(0, 3, (n, 4)) * (rng.random((n, 4)) < 0.4)
        metrics = np.column_stack([objectives, violations.astype(float)])
        expected = waypoint_dominates(metrics[:, None, :], metrics[None, :, :]).sum(axis=0)
        np.testing.assert_array_equal(dominance_counts(metrics), expected)


def test_a_new_process_plans_with_the_kernels_without_importing_scipy_linalg() -> None:
    """numba's BLAS probe imports scipy.linalg when its array library loads, 0.2 s of every
    process's first plan; the kernels need no BLAS, so loading them skips the probe."""
    code = ("import sys\nfrom gcs_planner import load_scenario, plan\n"
            "plan(load_scenario(sys.argv[1]).with_planner(generations=2))\n"
            "print(sorted(m for m in ('numba', 'scipy.linalg') if m in sys.modules))")
    env = {k: v for k, v in os.environ.items() if k != "GCS_PLANNER_KERNELS"}
    done = subprocess.run([sys.executable, "-c", code, str(ROOT / "scenarios" / "paper-7.json")],
                          env=env, capture_output=True, text=True, check=True)
    assert done.stdout.strip().splitlines()[-1] == "['numba']"
