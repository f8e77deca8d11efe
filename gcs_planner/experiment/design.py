"""What the paper's §IV runs: the planner labels, the three studies and one task per
(planner, scenario, run) with its own derived seed."""

from __future__ import annotations

import hashlib
import json
import zlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gcs_planner.errors import ScenarioError
from gcs_planner.planners.compared import parameter
from gcs_planner.scenario import Scenario, load_scenario


@dataclass(frozen=True)
class PlannerSpec:
    """A paper label mapped to a registered algorithm and the planner settings it overrides."""

    label: str
    algorithm: str
    population: int
    dividing_points: int
    coordinates: str
    description: str

    def configure(self, scenario: Scenario, *, seed: int, generations: int) -> Scenario:
        return scenario.with_planner(
            algorithm=self.algorithm, population=self.population,
            dividing_points=self.dividing_points, coordinates=self.coordinates, seed=seed,
            generations=generations,
        )


def _spec(label: str, algorithm: str, population: int, coordinates: str, description: str,
          dividing_points: int = 6) -> PlannerSpec:
    return PlannerSpec(label, algorithm, population, dividing_points, coordinates, description)


#: The SPEC this comparison follows (shared/SPEC.md of 2026-12-18, sha256 918c62c341ff): the
#: clearance model of §1 (0 on the paper's files), §2.11 (the returned path: successes first;
#: G_c, G_s, G_t by the paper's per-generation selection), §8 (paper-*: 75 deg, no clearance).
SPEC_REVISION = ("2026-12-18 (sha256 918c62c341ff): §1 limits.clearance, §2.11 successes first, "
                 "§8 paper-* at 75 deg without clearance")

#: The paper's eight planners of Tables IV-VIII, in the paper's order (Table II).
MAIN_PLANNERS: tuple[PlannerSpec, ...] = (
    _spec("New_6", "separate-jade", 10, "rotated", "the paper's planner, N_d = 6"),
    _spec("New_12", "separate-jade", 10, "rotated", "the paper's planner, N_d = 12", 12),
    _spec("New_18", "separate-jade", 10, "rotated", "the paper's planner, N_d = 18", 18),
    _spec("A", "ga-besada", 30, "cartesian", "GA of Besada-Portas et al. 2010"),
    _spec("B", "umda-rotated", 200, "rotated", "UMDA_c, rotated frame"),
    _spec("C", "de-rand-1-bin", int(parameter("C", "N_p")), "cartesian",
          "DE/rand/1/bin, Cartesian"),
    _spec("D", "jade-whole", 10, "rotated", "JADE on whole paths, rotated frame"),
    _spec("E", "separate-jade", 10, "cartesian", "separate evolution, Cartesian"),
)

#: Table IX: A, D and E beside D and E with A's population (on the 30-missile scenario).
TABLE_IX_EXTRA: tuple[PlannerSpec, ...] = (
    _spec("D_30", "jade-whole", 30, "rotated", "Planner D with N_p = 30"),
    _spec("E_30", "separate-jade", 30, "cartesian", "Planner E with N_p = 30"),
)
TABLE_IX_LABELS = ("A", "D", "D_30", "E", "E_30")
TABLE_IX_MISSILES = 30

#: Fig. 10: New_6 with these populations (10 is New_6 itself).
FIG10_POPULATIONS = (6, 8, 10, 12, 14)


def fig10_label(population: int) -> str:
    return "New_6" if population == 10 else f"New_6 N_p={population}"


FIG10_EXTRA: tuple[PlannerSpec, ...] = tuple(
    _spec(fig10_label(n), "separate-jade", n, "rotated", f"the paper's planner, N_p = {n}")
    for n in FIG10_POPULATIONS if n != 10
)

SPECS: dict[str, PlannerSpec] = {s.label: s for s in (*MAIN_PLANNERS, *TABLE_IX_EXTRA,
                                                       *FIG10_EXTRA)}
MAIN_LABELS = tuple(s.label for s in MAIN_PLANNERS)
STUDIES = ("main", "table9", "fig10")


def derive_seed(base: int, label: str, scenario: str, run: int) -> int:
    """A run's own seed, from the base seed, the planner label, the scenario name and the run."""
    entropy = [base, zlib.crc32(label.encode()), zlib.crc32(scenario.encode()), run]
    return int(np.random.SeedSequence(entropy).generate_state(1, dtype=np.uint32)[0])


#: Planner settings a :class:`PlannerSpec` or the run sets itself: not part of the digest.
_OVERRIDDEN = ("algorithm", "population", "dividing_points", "coordinates", "seed",
               "generations")


def scenario_digest(scenario: Scenario) -> str:
    """A short fingerprint of a scenario's content (a changed file is not a finished run): the
    fields the scenario sets (for a loaded file, what the file says), less the planner settings
    each run overrides, so that neither a field added to the model later nor a changed default
    makes every finished run look new."""
    data = scenario.model_dump(mode="json", exclude_unset=True)
    planner = data.get("planner")
    if isinstance(planner, dict):
        data["planner"] = {k: v for k, v in planner.items() if k not in _OVERRIDDEN}
    text = json.dumps(data, sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:10]


@dataclass(frozen=True)
class Task:
    """One run: planner ``spec`` on ``scenario``, run index ``run``, with its derived seed."""

    spec: PlannerSpec
    scenario: Scenario
    run: int
    seed: int
    generations: int
    studies: tuple[str, ...] = field(default=())
    digest: str = ""  # scenario_digest(scenario), computed once per scenario

    def __post_init__(self) -> None:
        if not self.digest:
            object.__setattr__(self, "digest", scenario_digest(self.scenario))

    @property
    def key(self) -> str:
        """Identifies a finished run in runs.jsonl: everything that changes its outcome."""
        s = self.spec
        return (f"{s.label}|{self.scenario.name}|{self.digest}|run{self.run}|"
                f"seed{self.seed}|{s.algorithm}|np{s.population}|nd{s.dividing_points}|"
                f"{s.coordinates}|g{self.generations}")

    @property
    def cost(self) -> float:
        """A rough relative cost, to start the longest runs first."""
        s, p = self.spec, self.scenario
        return (s.population * p.planner.waypoints * s.dividing_points
                * (1.0 + len(p.missiles) / 40.0) * self.generations)


@dataclass(frozen=True)
class Design:
    scenarios: tuple[Scenario, ...]
    labels: tuple[str, ...]
    studies: tuple[str, ...]
    runs: int
    generations: int | None  # None: each scenario's own
    base_seed: int = 0

    def tasks(self) -> list[Task]:
        """Every (planner, scenario, run) of the chosen studies, each once."""
        wanted: dict[str, Task] = {}

        digests = {s.name: scenario_digest(s) for s in self.scenarios}

        def add(label: str, scenario: Scenario, study: str) -> None:
            spec = SPECS[label]
            generations = self.generations or scenario.planner.generations
            for run in range(self.runs):
                seed = derive_seed(self.base_seed, label, scenario.name, run)
                task = Task(spec, scenario, run, seed, generations, (study,),
                            digests[scenario.name])
                old = wanted.get(task.key)
                if old is not None:
                    task = Task(spec, scenario, run, seed, generations, (*old.studies, study),
                                task.digest)
                wanted[task.key] = task

        for scenario in self.scenarios:
            if "main" in self.studies:
                for label in self.labels:
                    add(label, scenario, "main")
            if "table9" in self.studies and len(scenario.missiles) == TABLE_IX_MISSILES:
                for label in TABLE_IX_LABELS:
                    add(label, scenario, "table9")
            if "fig10" in self.studies:
                for n in FIG10_POPULATIONS:
                    add(fig10_label(n), scenario, "fig10")
        return list(wanted.values())


def load_scenarios(paths: Iterable[str | Path]) -> tuple[Scenario, ...]:
    """Scenarios in order of their missile count (then name); names must be unique."""
    scenarios = [load_scenario(p) for p in paths]
    names = [s.name for s in scenarios]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise ScenarioError("name", f"scenario names must be unique, repeated: {sorted(dup)}")
    return tuple(sorted(scenarios, key=lambda s: (len(s.missiles), s.name)))


def parse_planners(text: str) -> tuple[str, ...]:
    """``all`` or a comma-separated list of labels (A..E, New_6, New_12, New_18, D_30, ...)."""
    if text.strip() == "all":
        return MAIN_LABELS
    labels = tuple(t.strip() for t in text.split(",") if t.strip())
    unknown = [t for t in labels if t not in SPECS]
    if unknown or not labels:
        known = ", ".join(SPECS)
        raise ScenarioError("planners", f"unknown planner label(s) {unknown}; known: {known}")
    return labels


def parse_studies(text: str, labels: Sequence[str]) -> tuple[str, ...]:
    """``all`` (main, Table IX and Fig. 10 when the planners are all eight) or a comma list."""
    if text.strip() == "all":
        return STUDIES if tuple(labels) == MAIN_LABELS else ("main",)
    studies = tuple(t.strip() for t in text.split(",") if t.strip())
    unknown = [t for t in studies if t not in STUDIES]
    if unknown or not studies:
        raise ScenarioError("studies", f"unknown studies {unknown}; known: {', '.join(STUDIES)}")
    return studies
