"""Planning processes run BLAS on one thread unless the user chose a count (gcs_planner.threads)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from repo_paths import REPO_ROOT

from gcs_planner.threads import THREAD_VARIABLES, single_threaded_blas

PROBE = ("import os, sys, gcs_planner.cli; "
         "print(os.environ['OPENBLAS_NUM_THREADS'], 'numpy' in sys.modules)")


def _probe(**env: str) -> str:
    clean = {k: v for k, v in os.environ.items() if k not in THREAD_VARIABLES}
    done = subprocess.run([sys.executable, "-c", PROBE], env={**clean, **env}, cwd=REPO_ROOT,
                          capture_output=True, text=True, timeout=120, check=True)
    return done.stdout.strip()


def test_the_cli_chooses_one_blas_thread_before_numpy_is_loaded() -> None:
    assert _probe() == "1 False"


def test_a_thread_count_the_user_chose_is_kept() -> None:
    assert _probe(OPENBLAS_NUM_THREADS="4") == "4 False"


def test_single_threaded_blas_sets_every_variable_and_puts_back_what_was_there(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    with single_threaded_blas():
        assert [os.environ[k] for k in THREAD_VARIABLES] == ["1"] * len(THREAD_VARIABLES)
    assert os.environ["OMP_NUM_THREADS"] == "3"
    assert "MKL_NUM_THREADS" not in os.environ
