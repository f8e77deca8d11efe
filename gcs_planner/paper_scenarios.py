"""The paper's five benchmark scenarios (§IV.A, SPEC §8) and their cylinder variants, rebuilt from
a fixed seed so that ``scenarios/*.json`` can be regenerated and checked."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

#: missiles -> N_w (§IV.B)
PAPER_WAYPOINTS = {7: 7, 15: 10, 30: 12, 60: 15, 120: 20}
#: The seed of each scenario's draw is ``DRAW_SEED_BASE + missiles``.
DRAW_SEED_BASE = 2016


def threat_sites(n_missiles: int, draw_seed: int | None = None) -> list[list[float]]:
    """``n_missiles`` points drawn uniformly in [1, 9]^2, rounded to 1e-4 units, from
    ``draw_seed`` (default: the committed scenarios' ``DRAW_SEED_BASE + n_missiles``)."""
    seed = DRAW_SEED_BASE + n_missiles if draw_seed is None else draw_seed
    rng = np.random.default_rng(seed)
    sites = np.round(rng.uniform(1.0, 9.0, size=(n_missiles, 2)), 4)
    return [[float(x), float(y)] for x, y in sites]


#: SPEC §8: the paper states no turning limit; 75 deg is where separate-jade's G_c and G_s come
#: closest to its Tables IV-VIII (bench/draw_sensitivity.py, docs/planner.md), and the paper's
#: model has no clearance margin.
PAPER_LIMITS: dict[str, Any] = {"max_turn_deg": 75, "clearance": {"terrain": 0, "zones": 0}}


def paper_scenario(n_missiles: int, *, shape: str = "ball",
                   draw_seed: int | None = None) -> dict[str, Any]:
    """The scenario document with ``n_missiles`` missiles, each with a radar at the same place on
    the terrain, N_w from §IV.B, N_d = 6, N_p = 10, 100 generations; ``draw_seed`` as in
    :func:`threat_sites` (another seed gives another draw of the same kind).

    Balls (``paper-*``) are the paper's scenarios: its planner and its limits
    (:data:`PAPER_LIMITS`). Cylinders (``flank-*``) measure the product as a user gets it: the
    default limits and no algorithm named (SPEC §8)."""
    sites = threat_sites(n_missiles, draw_seed)
    paper = shape == "ball"
    planner: dict[str, Any] = {"algorithm": "separate-jade"} if paper else {}
    planner.update({"coordinates": "rotated", "waypoints": PAPER_WAYPOINTS[n_missiles],
                    "dividing_points": 6, "population": 10, "generations": 100, "seed": 1})
    doc: dict[str, Any] = {
        "version": 1,
        "name": f"{'paper' if paper else 'flank'}-{n_missiles}",
        "bounds": {"x": [0, 10], "y": [0, 10], "z": [0, 1.5]},
        "terrain": {"kind": "shekel"},
        "start": [0.5, 0.5],
        "goal": [9.6, 9.6],
        "missiles": [{"at": s, "radius": 0.25, "shape": shape} for s in sites],
        "radars": [{"at": s, "radius": 0.75, "intensity": 0.25, "shape": shape} for s in sites],
    }
    if paper:
        doc["limits"] = json.loads(json.dumps(PAPER_LIMITS))  # a copy
    doc["planner"] = planner
    return doc


def write_all(directory: str | Path) -> list[Path]:
    """Write paper-{7,15,30,60,120}.json and flank-{30,60,120}.json into ``directory``."""
    out = Path(directory)
    written = []
    for n in PAPER_WAYPOINTS:
        written.append(_write(out / f"paper-{n}.json", paper_scenario(n)))
    for n in (30, 60, 120):
        written.append(_write(out / f"flank-{n}.json", paper_scenario(n, shape="cylinder")))
    return written


def format_document(doc: Any, indent: int = 0) -> str:
    """JSON with one line per threat: objects and lists whose members are all scalars, or
    lists of scalars, are written inline."""
    pad = "  " * (indent + 1)

    def flat(value: Any) -> bool:
        if isinstance(value, dict):
            return all(not isinstance(v, dict | list) or (isinstance(v, list) and all(
                not isinstance(x, dict | list) for x in v)) for v in value.values())
        return isinstance(value, list) and all(not isinstance(v, dict | list) for v in value)

    if isinstance(doc, dict) and not (flat(doc) and indent > 0):
        items = [f"{pad}{json.dumps(k)}: {format_document(v, indent + 1)}" for k, v in doc.items()]
        return "{\n" + ",\n".join(items) + "\n" + "  " * indent + "}"
    if isinstance(doc, list) and not flat(doc):
        items = [pad + format_document(v, indent + 1) for v in doc]
        return "[\n" + ",\n".join(items) + "\n" + "  " * indent + "]"
    return json.dumps(doc, separators=(", ", ": "))


def _write(path: Path, doc: dict[str, Any]) -> Path:
    path.write_text(format_document(doc) + "\n", encoding="utf-8")
    return path


if __name__ == "__main__":  # python -m gcs_planner.paper_scenarios scenarios/
    import sys

    for p in write_all(sys.argv[1] if len(sys.argv) > 1 else "scenarios"):
        print(p)
