"""A participant's own condition parameters (``condition_params``): adaptive-risk calibrated per participant."""

import json
import re

import numpy as np
import pytest
from small_study import STUDY, rows, same_results, write

from assistlab.models import InputError
from assistlab.trials.cli.main import main
from assistlab.trials.study.runner import controller_params, plan_evaluation
from assistlab.trials.study.spec import load_study

ADAPTIVE = """
[[conditions]]
name = "ar"
controller = "adaptive-risk"
"""


def _study(tmp_path, participants_extra="", conditions=ADAPTIVE, group=""):
    """The small study with ``conditions`` added, one repetition and no practice (what these tests run is the
    parameters' way into the trials, not the repetitions)."""
    text = STUDY.replace('params = { stiffness = 450.0, duration = 4.0 }',
                         'params = { stiffness = 450.0, duration = 4.0 }' + participants_extra)
    text = text.replace("[evaluation]", conditions + group + "\n[evaluation]")
    text = text.replace("repetitions = 2", "repetitions = 1").replace("practice = 1", "practice = 0")
    return write(tmp_path, text)


def test_a_participant_s_calibration_reaches_its_trials_of_that_condition_only(tmp_path):
    path = _study(tmp_path, '\ncondition_params = { ar = { baseline = 4.0, alarm_level = 9.0 } }')
    study = load_study(path)
    s01, s02 = study.participants
    assert s01.condition_params == {} and s02.condition_params == {"ar": {"baseline": 4.0, "alarm_level": 9.0}}
    for index, expected in ((0, {}), (1, {"baseline": 4.0, "alarm_level": 9.0})):
        specs = [s for s in plan_evaluation(study, index) if s.stage == "evaluation"]
        by_condition = {s.condition: controller_params(study, s) for s in specs}
        assert by_condition["ar"] == expected
        assert by_condition["c"] == {"theta": -0.001}        # the other conditions keep their own


def test_the_study_runs_each_participant_s_plan_with_its_own_parameters(tmp_path):
    path = _study(tmp_path, '\ncondition_params = { ar = { baseline = 40.0, alarm_level = 90.0 } }')
    out = tmp_path / "out"
    assert main(["study", str(path), "--out", str(out), "--record", "none"]) == 0
    for row in rows(out):
        if row["condition"] != "ar" or row["stage"] != "evaluation":
            continue
        info = json.loads(str(np.load(out / row["path"] / "trial.npz")["info"]))
        params = info["controller_params"]
        if row["participant"] == "S02":
            assert (params["baseline"], params["alarm_level"]) == (40.0, 90.0)
            # far above what the statistic reaches: theta held at the risk-averse limit (0, risk-neutral)
            assert float(row["theta"]) == 0.0
        else:
            assert params["baseline"] is None and params["alarm_level"] is None


def test_a_group_s_condition_params_apply_to_every_member(tmp_path):
    group = """
[[participants]]
group = "G"
n = 2
human = "typical"
params = { duration = 4.0, stiffness = { uniform = [250, 350] } }
condition_params = { ar = { seeking = 0.5 } }
"""
    text = STUDY.replace("[acquisition]", group + "\n[acquisition]").replace("[evaluation]", ADAPTIVE + "\n[evaluation]")
    study = load_study(write(tmp_path, text))
    assert [p.condition_params for p in study.participants] == [{}, {}, {"ar": {"seeking": 0.5}}, {"ar": {"seeking": 0.5}}]


@pytest.mark.parametrize("extra, message", [
    ('\ncondition_params = { arr = { baseline = 4.0, alarm_level = 9.0 } }',
     "participants[1].condition_params.arr: no condition named 'arr' (did you mean 'ar'?)"),
    ('\ncondition_params = { c = { theta = -0.002 } }', "participants[1].condition_params.c.theta: theta is given twice"),
    ('\ncondition_params = { ar = { baseline = 4.0 } }', "participants[1].condition_params.ar: adaptive-risk: baseline and "
     "alarm_level come together"),
    ('\ncondition_params = { ar = { baselin = 4.0 } }', "participants[1].condition_params.ar: "),
    ('\ncondition_params = { ar = 3 }', "participants[1].condition_params.ar: must be a table"),
])
def test_bad_condition_params_are_one_line_before_anything_runs(tmp_path, capsys, extra, message):
    path = _study(tmp_path, extra)
    with pytest.raises(InputError, match=re.escape(message)):
        load_study(path)
    out = tmp_path / "out"
    assert main(["study", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not out.exists()


def test_a_participant_s_theta_past_breakdown_is_named_with_its_condition_params(tmp_path, capsys):
    """The condition is fine for S01; S02's own theta breaks down on its model: the line says whose it is."""
    conditions = '''
[[conditions]]
name = "cc"
controller = "risk-averse"
'''
    path = _study(tmp_path, '\ncondition_params = { cc = { theta = -1e6 } }', conditions=conditions)
    out = tmp_path / "out"
    assert main(["study", str(path), "--out", str(out), "--record", "none"]) == 2
    # the progress bar of the acquisition, then the one line of the refusal
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert "conditions[2] (cc) on participant S02's model with its condition_params" in line and "breaks down" in line


def _drop_trials_of(out, pid):
    """trials.csv without ``pid``'s practice and evaluation rows: the study as if stopped before their session."""
    import csv

    path = out / "trials.csv"
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        header, kept = reader.fieldnames, [r for r in reader if r["participant"] != pid or r["stage"] == "acquisition"]
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=header, lineterminator="\n")
        writer.writeheader()
        writer.writerows(kept)


def test_a_calibration_is_added_to_a_running_study_for_a_participant_whose_trials_have_not_run(tmp_path, capsys):
    """S01's session has run; S02's calibration is pasted into the file before S02's: the study resumes and S02's
    trials run with it.  Changing S01's, whose trials ran, is refused (one line), as is any other change."""
    path = _study(tmp_path)
    out = tmp_path / "out"
    assert main(["study", str(path), "--out", str(out), "--record", "none"]) == 0
    _drop_trials_of(out, "S02")
    s02 = '\ncondition_params = { ar = { baseline = 40.0, alarm_level = 90.0 } }'
    path = _study(tmp_path, s02)
    capsys.readouterr()
    assert main(["study", str(path), "--out", str(out), "--record", "none"]) == 0
    assert "changed in the condition_params of S02 only" in capsys.readouterr().err
    evaluated = [r for r in rows(out) if r["participant"] == "S02" and r["condition"] == "ar" and r["stage"] == "evaluation"]
    assert evaluated
    for row in evaluated:
        params = json.loads(str(np.load(out / row["path"] / "trial.npz")["info"]))["controller_params"]
        assert (params["baseline"], params["alarm_level"]) == (40.0, 90.0)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["amended"] and [p["condition_params"] for p in manifest["participants"]][1] == {
        "ar": {"baseline": 40.0, "alarm_level": 90.0}}
    # S01's trials have run: its calibration may not change under them
    text = path.read_text().replace('params = { duration = 4.0 }',
                                    'params = { duration = 4.0 }\ncondition_params = { ar = { seeking = 0.5 } }', 1)
    path.write_text(text)
    assert main(["study", str(path), "--out", str(out), "--record", "none"]) == 2
    assert "changes the condition_params of S01, whose practice or evaluation trials have run" in \
        capsys.readouterr().err.strip().splitlines()[-1]
    # and a change elsewhere in the file is the study file changing, as before
    path.write_text(_study(tmp_path, s02).read_text().replace("repetitions = 1", "repetitions = 3"))
    assert main(["study", str(path), "--out", str(out), "--record", "none"]) == 2
    assert "made from a different study file" in capsys.readouterr().err


CALIBRATED = """
[[conditions]]
name = "ar"
controller = "adaptive-risk"
calibrate = true

[[conditions]]
name = "ar-away"
controller = "adaptive-risk"
calibrate = true
intent = "alternative"
"""


def test_a_calibrated_condition_runs_each_participant_s_practice_once_and_its_trials_with_the_result(tmp_path, capsys):
    """calibrate = true: each scripted participant's baseline and alarm level are practice_calibration's on its own
    model with its seeds (computed here again, independently of the study), made right after its acquisition
    (before any of its evaluation trials), in one file per plan that the two conditions differing in intent share,
    and every evaluation trial of the two runs with them; two workers give the same files and trials."""
    from assistlab.models.reference import Reference
    from assistlab.trials.practice import practice_calibration
    from assistlab.trials.study.schedule import trial_seed

    path = _study(tmp_path, conditions=CALIBRATED)
    out = tmp_path / "out"
    assert main(["study", str(path), "--out", str(out), "--record", "none"]) == 0
    study = load_study(path)
    for index, p in enumerate(study.participants):
        files = sorted((out / "participants" / p.id / "calibration").glob("*.json"))
        assert len(files) == 1                       # ar and ar-away plan alike: one calibration
        made = json.loads(files[0].read_text())
        assert made["conditions"] == ["ar", "ar-away"]
        reference = Reference.load(out / "participants" / p.id / "reference.npz")
        again = practice_calibration(p.human, reference, {}, human_params=dict(p.params),
                                     seed=trial_seed(study.seed, index, "calibration", 0))
        assert (made["baseline"], made["alarm_level"]) == (again.baseline, again.alarm_level)
        assert made["reference_sha256"] == reference.sha256
        trials = [r for r in rows(out) if r["participant"] == p.id and r["stage"] == "evaluation"]
        assert files[0].stat().st_mtime <= min((out / r["path"] / "trial.npz").stat().st_mtime for r in trials)
        calibrated = [r for r in trials if r["condition"] in ("ar", "ar-away")]
        assert len(calibrated) == 2
        for row in calibrated:
            params = json.loads(str(np.load(out / row["path"] / "trial.npz")["info"]))["controller_params"]
            assert (params["baseline"], params["alarm_level"]) == (again.baseline, again.alarm_level)
    parallel = tmp_path / "parallel"
    assert main(["study", str(path), "--out", str(parallel), "--record", "none", "--workers", "2"]) == 0
    same_results(out, parallel)
    files = {p.id: next((out / "participants" / p.id / "calibration").glob("*.json")) for p in study.participants}
    for f in files.values():
        assert (parallel / f.relative_to(out)).read_bytes() == f.read_bytes()
    # resumed after both participants' evaluation was lost: S01's valid file is read, untouched; S02's, removed
    # as by a run stopped between its fit and its practice, is made again, the same
    kept, remade = files["S01"], files["S02"]
    before, content = kept.stat().st_mtime_ns, remade.read_bytes()
    remade.unlink()
    for pid in files:
        _drop_trials_of(out, pid)
    assert main(["study", str(path), "--out", str(out), "--record", "none"]) == 0
    assert kept.stat().st_mtime_ns == before and remade.read_bytes() == content
    # a file made for another plan or seed is refused, one line
    a = kept
    _drop_trials_of(out, "S01")
    a.write_text(a.read_text().replace('"seed": ', '"seed": 1'))
    capsys.readouterr()
    assert main(["study", str(path), "--out", str(out), "--record", "none"]) == 2
    assert "not this participant's calibration (made for another plan, model or seed)" in \
        capsys.readouterr().err.strip().splitlines()[-1]


def test_calibrate_is_checked(tmp_path):
    bad = CALIBRATED.replace("calibrate = true\n", 'calibrate = "yes"\n', 1)
    with pytest.raises(InputError, match=re.escape("conditions[2].calibrate: must be true or false")):
        load_study(_study(tmp_path, conditions=bad))
    with pytest.raises(InputError, match=re.escape("conditions[2].calibrate: calibrates adaptive-risk's")):
        load_study(_study(tmp_path, conditions=CALIBRATED.replace('"adaptive-risk"', '"b"', 1)))
    with pytest.raises(InputError, match=re.escape("condition calibrates baseline and alarm_level itself")):
        load_study(_study(tmp_path, '\ncondition_params = { ar = { baseline = 4.0, alarm_level = 9.0 } }',
                          conditions=CALIBRATED))
    with pytest.raises(InputError, match=re.escape("condition calibrates baseline and alarm_level itself")):
        load_study(_study(tmp_path, '\ncondition_params = { ar = { alarm = 0.95 } }', conditions=CALIBRATED))
    for given in ("alarm = 0.95", "baseline = 3.0, alarm_level = 6.0"):
        with pytest.raises(InputError, match=re.escape("conditions[2].calibrate: calibrates baseline and alarm_level")):
            load_study(_study(tmp_path, conditions=CALIBRATED.replace('calibrate = true\n',
                                                                      f'calibrate = true\nparams = {{ {given} }}\n', 1)))


def test_calibrate_refuses_a_study_with_operators(tmp_path):
    text = STUDY.replace("[acquisition]", '[[participants]]\nhuman = "operator"\n\n[acquisition]').replace(
        "[evaluation]", CALIBRATED + "\n[evaluation]")
    with pytest.raises(InputError, match=re.escape("an operator's calibration goes into their condition_params")):
        load_study(write(tmp_path, text))
