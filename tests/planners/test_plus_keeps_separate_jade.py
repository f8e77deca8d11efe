"""separate-jade-plus must not change the paper's planner: a seeded separate-jade run gives the
very path, metrics, convergence and history recorded before issue 7's changes."""

import hashlib
import json

import pytest

from gcs_planner import load_scenario, plan

#: sha256 of the JSON (sorted keys, floats by repr) of path, metrics, convergence and history,
#: recorded on the tree before separate-jade-plus existed (commit 6dcdc02)
RECORDED = {
    ("paper-60", 3): "08c202fb0885eba7e9d65427a126b0bda5fca7597c241dc9e7b1d027888931c8",
    ("flank-30", 1): "7f19c4d15b6974dd8d073b1237a6e6160f4bee8316c7af8bc0e5c2f5a6a4658a",
}


def fingerprint(name: str, seed: int) -> str:
    scenario = load_scenario(f"scenarios/{name}.json").with_planner(
        algorithm="separate-jade", seed=seed)
    doc = plan(scenario).to_dict()
    blob = json.dumps({k: doc[k] for k in ("path", "metrics", "convergence", "history")},
                      sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


@pytest.mark.parametrize(("name", "seed"), sorted(RECORDED))
def test_a_seeded_separate_jade_run_is_byte_identical_to_the_one_recorded_before_plus(
        name: str, seed: int) -> None:
    assert fingerprint(name, seed) == RECORDED[(name, seed)]
