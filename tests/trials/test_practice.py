"""adaptive-risk calibrated on a simulated person's practice trials: the false-alarm rate on held-out trials."""

import numpy as np
import pytest

from assistlab import controllers
from assistlab.models import InputError
from assistlab.models.disagreement import calibrate
from assistlab.models.plant import DT, discrete_model
from assistlab.trials.loop import run_trial
from assistlab.trials.practice import PRACTICE_SEED, practice_calibration
from assistlab.trials.study.default_model import default_reference


@pytest.fixture(scope="module")
def reference():
    return default_reference()


def test_two_rounds_of_practice_bring_the_typical_person_s_false_alarms_from_most_of_the_trial_to_a_few_percent(
        reference):
    """The `typical` person as demonstrated, on the built-in model: above the model's alarm level most of the trial
    (96 % in the docs); calibrated on two rounds of two practice trials (other seeds), below 5 % on each of two
    held-out trials (8 s trials here, the docs' are 12 s).  The last round is the calibration of its own practice
    trials, replayed here."""
    A, B = discrete_model()
    short = {"duration": 8.0}
    cal = practice_calibration("typical", reference, trials=2, rounds=2, human_params=short)
    model = controllers.get("adaptive-risk").plan(A, B, DT, reference)
    calibrated = controllers.get("adaptive-risk", baseline=cal.baseline, alarm_level=cal.alarm_level).plan(
        A, B, DT, reference)
    for seed in (3, 4):
        as_model = run_trial(model, human="typical", reference=reference, seed=seed, human_params=short).log[
            "disagreement"]
        assert np.mean(as_model > model.alarm_level_) > 0.5
        held_out = run_trial(calibrated, human="typical", reference=reference, seed=seed,
                             human_params=short).log["disagreement"]
        assert np.mean(held_out > cal.alarm_level) < 0.05
    # the second round ran the plan calibrated by the first, on seeds PRACTICE_SEED + 100 + j
    first = practice_calibration("typical", reference, trials=2, rounds=1, human_params=short)
    second = controllers.get("adaptive-risk", baseline=first.baseline, alarm_level=first.alarm_level).plan(
        A, B, DT, reference)
    logs = [run_trial(second, human="typical", reference=reference, seed=PRACTICE_SEED + 100 + j,
                      human_params=short).log["disagreement"] for j in range(2)]
    assert calibrate(logs, dt=DT) == cal


@pytest.mark.parametrize("kwargs, match", [({"controller_params": {"baseline": 1.0}}, "sets baseline"),
                                           ({"rounds": 0}, "rounds"), ({"trials": 1.5}, "trials")])
def test_bad_practice_arguments_are_one_line(reference, kwargs, match):
    with pytest.raises(InputError, match=match):
        practice_calibration("typical", reference, **kwargs)
