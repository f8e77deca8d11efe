"""``gcs-planner serve`` is the service's command, added through an entry point: the library's
CLI finds it without importing the service itself."""

from __future__ import annotations

import ast
from importlib.metadata import entry_points
from pathlib import Path

import pytest
from api_helpers import ROOT

from gcs_planner.cli import COMMAND_GROUP, build_parser


def test_the_service_registers_serve_as_a_gcs_planner_command() -> None:
    points = {p.name: p.value for p in entry_points(group=COMMAND_GROUP)}
    assert points.get("serve") == "api.cli:register", (
        "the installed metadata lacks the serve entry point: reinstall with "
        "pip install --no-deps -e ."
    )


def test_gcs_planner_serve_help_names_the_service_flags(capsys: pytest.CaptureFixture[str],
                                                         ) -> None:
    with pytest.raises(SystemExit) as stop:
        build_parser().parse_args(["serve", "--help"])
    assert stop.value.code == 0
    out = capsys.readouterr().out
    assert "--with-mock-autopilot" in out and "--allow-upload" in out


def test_no_module_of_the_library_imports_the_service() -> None:
    offenders = []
    for path in sorted((ROOT / "gcs_planner").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) and
                     node.level == 0 else [])
            offenders += [f"{path.relative_to(ROOT)}: {n}" for n in names
                          if n == "api" or n.startswith("api.")]
    assert offenders == []


def test_python_dash_m_api_runs_the_serve_command(capsys: pytest.CaptureFixture[str]) -> None:
    from api.cli import main

    with pytest.raises(SystemExit):
        main(["--help"])
    assert "usage: gcs-planner serve" in capsys.readouterr().out
    assert Path(ROOT / "api" / "__main__.py").is_file()
