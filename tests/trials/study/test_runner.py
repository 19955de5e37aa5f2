"""Running a study (assistlab.trials.study.runner): output layout, re-runs, a changed study file."""

import json
from pathlib import Path

import numpy as np
import pytest
from small_study import STUDY, rows, write

from assistlab.trials.cli.main import main
from assistlab.trials.study.results import COLUMNS
from assistlab.trials.study.runner import run_study
from assistlab.trials.study.spec import load_study


@pytest.mark.slow
def test_output_layout_and_rows(finished):
    r = rows(finished)
    assert list(r[0].keys()) == list(COLUMNS)
    stages = [x["stage"] for x in r]
    assert stages.count("acquisition") == 4 and stages.count("practice") == 2 and stages.count("evaluation") == 8
    manifest = json.loads((finished / "manifest.json").read_text())
    assert manifest["seed"] == 3 and len(manifest["study_sha256"]) == 64 and manifest["versions"]["numpy"]
    for x in r:
        folder = finished / x["path"]
        assert (folder / "trial.npz").is_file() and (folder / "metrics.json").is_file()
    for pid in ("S01", "S02"):
        assert (finished / "participants" / pid / "model.npz").is_file()
        assert (finished / "participants" / pid / "reference.npz").is_file()
    # run 2 is assisted by the risk-neutral controller on model_1, with disagreement
    run2 = [x for x in r if x["condition"] == "run2"]
    assert {x["controller"] for x in run2} == {"risk-neutral"}
    with np.load(finished / run2[0]["path"] / "trial.npz") as f:
        assert "gains" in f.files
        info = json.loads(str(f["info"]))
    assert info["human_params"]["segments"], "run 2 must carry disagreement segments"
    # conditions are counterbalanced: the two participants start with different conditions
    firsts = [next(x["condition"] for x in r if x["participant"] == p and x["stage"] == "evaluation")
              for p in ("S01", "S02")]
    assert firsts[0] != firsts[1]


@pytest.mark.slow
def test_rerun_skips_everything(finished, capsys):
    before = (finished / "trials.csv").read_bytes()
    study = load_study(Path(finished).parent / "study.toml")
    summary = run_study(study, finished, record=False, progress=False)
    assert summary["ran"] == 0 and summary["skipped"] == summary["total"] == 14
    assert (finished / "trials.csv").read_bytes() == before


@pytest.mark.slow
def test_changed_study_is_refused_without_restart(finished, tmp_path, capsys):
    changed = write(tmp_path, STUDY.replace("repetitions = 2", "repetitions = 3"))
    assert main(["study", str(changed), "--out", str(finished), "--no-record"]) == 2
    assert "different study file" in capsys.readouterr().err


@pytest.mark.slow
def test_theta_past_breakdown_is_named_and_fixing_it_keeps_the_acquisition(tmp_path, capsys):
    bad = write(tmp_path, STUDY.replace("theta = -0.001", "theta = -1e9"))
    out = tmp_path / "out"
    assert main(["study", str(bad), "--out", str(out), "--no-record"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "study.toml: conditions[1] (c) on participant S01's model: theta=-1e+09 breaks down" in err
    acquired = rows(out)
    assert {r["stage"] for r in acquired} == {"acquisition"} and len(acquired) == 4
    run1 = (out / acquired[0]["path"] / "trial.npz").read_bytes()
    # the fixed file is accepted without --restart: only a condition changed, no evaluation ran yet
    assert main(["study", str(write(tmp_path, STUDY)), "--out", str(out), "--no-record"]) == 0
    assert "keeping the acquisition" in capsys.readouterr().err
    after = rows(out)
    assert after[:4] == acquired and len(after) == 14
    assert (out / acquired[0]["path"] / "trial.npz").read_bytes() == run1




@pytest.mark.slow
def test_a_phase_aware_condition_past_breakdown_is_refused_before_any_evaluation(tmp_path, capsys):
    """The check plans a condition by phase as its time-indexed plan (its tables are built where the trial
    runs): a theta past breakdown is still named before the first evaluation trial."""
    bad = write(tmp_path, STUDY.replace("theta = -0.001", 'theta = -1e9\nparams = { phase = "hmm", feedforward = true }'))
    out = tmp_path / "out"
    assert main(["study", str(bad), "--out", str(out), "--no-record"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "study.toml: conditions[1] (c) on participant S01's model: theta=-1e+09 breaks down" in err
    assert {r["stage"] for r in rows(out)} == {"acquisition"}
