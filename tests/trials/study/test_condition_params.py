"""A participant's own condition parameters (``condition_params``): adaptive-risk calibrated per participant."""

import json
import re

import numpy as np
import pytest
from small_study import STUDY, rows, write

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
    text = STUDY.replace('params = { stiffness = 450.0, duration = 4.0 }',
                         'params = { stiffness = 450.0, duration = 4.0 }' + participants_extra)
    text = text.replace("[evaluation]", conditions + group + "\n[evaluation]")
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
