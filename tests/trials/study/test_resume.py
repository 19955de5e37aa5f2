"""Resuming a study (assistlab.trials.study.runner): after Ctrl-C or SIGKILL, a re-run equals an uninterrupted run."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from small_study import rows, same_results

from assistlab.trials.cli.main import main


@pytest.mark.slow
def test_resume_after_a_crash_equals_uninterrupted(finished, tmp_path):
    """Kill a study with SIGINT part-way, then resume it: the results equal an uninterrupted run."""
    study = Path(finished).parent / "study.toml"
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "assistlab.trials.cli.main", "study", str(study), "--out", str(out),
                             "--no-record"], env=env, stderr=subprocess.PIPE, stdout=subprocess.PIPE)
    deadline = time.time() + 60
    while time.time() < deadline:
        if (out / "trials.csv").exists() and len(rows(out)) >= 6:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    done = len(rows(out))
    assert proc.returncode == 130 and "interrupted" in err.decode(), err.decode()
    assert 6 <= done < 14
    assert main(["study", str(study), "--out", str(out), "--no-record"]) == 0
    same_results(finished, out)


@pytest.mark.slow
def test_resume_after_sigkill_equals_uninterrupted(finished, tmp_path):
    """SIGKILL loses at most the trial in flight; resuming gives the uninterrupted results."""
    study = Path(finished).parent / "study.toml"
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "assistlab.trials.cli.main", "study", str(study), "--out", str(out),
                             "--no-record"], stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
    deadline = time.time() + 60
    while time.time() < deadline and not ((out / "trials.csv").exists() and len(rows(out)) >= 5):
        time.sleep(0.02)
    proc.kill()
    proc.wait(timeout=30)
    assert 5 <= len(rows(out)) < 14
    assert main(["study", str(study), "--out", str(out), "--no-record"]) == 0
    same_results(finished, out)


@pytest.mark.slow
def test_sigkill_between_the_two_acquisition_runs_resumes_to_the_uninterrupted_results(finished, tmp_path):
    """SIGKILL once S01's run 1 is in trials.csv and before its run 2 is: run 2 is assisted on
    model_1, which is fitted from run 1 after the row is written, so the kill lands while
    model_1 is fitted or run 2 runs.  The resumed study must equal the uninterrupted one
    (trial arrays, rows, and the final models' references)."""
    study = Path(finished).parent / "study.toml"
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "assistlab.trials.cli.main", "study", str(study), "--out", str(out),
                             "--no-record"], stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and proc.poll() is None:
            if (out / "trials.csv").exists() and len(rows(out)) >= 1:
                break
            time.sleep(0.005)
    finally:
        proc.kill()
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    assert [(r["participant"], r["condition"]) for r in rows(out)] == [("S01", "run1")]
    assert not (out / "participants" / "S01" / "reference.npz").exists()
    assert main(["study", str(study), "--out", str(out), "--no-record"]) == 0
    same_results(finished, out)
    for pid in ("S01", "S02"):
        for name in ("model_1/reference.npz", "reference.npz"):
            with np.load(finished / "participants" / pid / name) as a, np.load(out / "participants" / pid / name) as b:
                for key in a.files:
                    np.testing.assert_array_equal(a[key], b[key], err_msg=f"{pid} {name} {key}")
