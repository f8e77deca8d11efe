"""Where the repository's files are, for tests that read them: no test depends on the current
directory (``from repo_paths import SCENARIOS``; tests/ is on sys.path through pytest's
``pythonpath`` setting in pyproject.toml)."""

from __future__ import annotations

from pathlib import Path

#: the repository's root directory (the one holding pyproject.toml)
REPO_ROOT = Path(__file__).resolve().parents[1]
#: scenarios/ of the repository: the paper's benchmarks, flank-*, crowded-*, example.json
SCENARIOS = REPO_ROOT / "scenarios"


def scenario_file(name: str) -> Path:
    """``scenarios/NAME.json`` of the repository."""
    return SCENARIOS / f"{name}.json"
