"""Fixtures of the study tests."""

import pytest
from small_study import STUDY, write

from assistlab.trials.cli.main import main


@pytest.fixture(scope="session")
def finished(tmp_path_factory):
    """One uninterrupted run of STUDY, the ground truth for resume, workers and report (run once per session)."""
    tmp = tmp_path_factory.mktemp("study")
    out = tmp / "out"
    assert main(["study", str(write(tmp, STUDY)), "--out", str(out), "--no-record"]) == 0
    return out
