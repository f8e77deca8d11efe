import pytest

from gcs_planner.cli import main


def test_warmup_compiles_the_kernels_into_the_cache(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["warmup"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("kernels ready in ") and "(cache: " in out
