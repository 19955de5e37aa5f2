"""Practice trials that calibrate adaptive-risk's disagreement statistic on a simulated person.

A person's forces are noisier and more autocorrelated than the demonstrations the task
model's force covariance comes from, so adaptive-risk's statistic, tested against the model,
alarms most of every trial (docs/explanation/phase.md#calibrated-on-the-person).  The remedy is
the person's own baseline and alarm level, taken from practice trials
(:func:`assistlab.models.disagreement.calibrate`).  The statistic depends on the plan the person
meets (the force the robot's gains add), so a calibration is made in rounds: the first round's
practice runs the plan uncalibrated (theta mostly at the risk-seeking limit, where the model's
test alarms), each later round's runs the plan with the calibration of the round before, and the
last round's calibration is returned.  Two rounds are the default: the measured false-alarm
rates of one and two rounds are in the docs.

For a real participant the same recipe runs on the command line: practice trials with
``assistlab trial --controller adaptive-risk`` (or the operator window) and ``assistlab calibrate``
on their folders, which prints the ``baseline`` and ``alarm_level`` to give the plan.
"""

from __future__ import annotations

from assistlab.controllers import get as get_controller
from assistlab.models.basics.errors import InputError
from assistlab.models.disagreement import SETTLE_WINDOWS, Calibration, calibrate
from assistlab.models.plant import DT, discrete_model
from assistlab.models.reference import Reference
from assistlab.trials.loop import run_trial

#: the practice seeds of round ``r`` (0-based) are ``PRACTICE_SEED + 100 r + j``, j = 0 .. trials-1: apart from the
#: small seeds a study or a bench evaluates on
PRACTICE_SEED = 1000


def practice_calibration(person: str, reference: Reference, controller_params: dict | None = None, *,
                         human_params: dict | None = None, trials: int = 2, rounds: int = 2,
                         alarm: float = 0.99, seed: int = PRACTICE_SEED, time_limit: float | None = None) -> Calibration:
    """The calibration of adaptive-risk's statistic from ``rounds`` rounds of ``trials`` practice trials.

    Parameters
    ----------
    person : str
        A scripted profile (:data:`assistlab.trials.humans.PROFILES`).
    reference : Reference
        The task model's reference the plan tracks.
    controller_params : dict, optional
        adaptive-risk's parameters but ``baseline`` and ``alarm_level`` (which this sets).
    human_params : dict, optional
        The person's parameters in every practice trial.
    trials, rounds : int
        Practice trials per round and rounds (module docstring), each >= 1.
    alarm : float
        The quantile that becomes the alarm level.
    seed : int
        Round r's trial j runs with seed ``seed + 100 r + j``.
    time_limit : float, optional
        s per practice trial (default: the person's duration + 15 s, as :func:`~assistlab.trials.loop.run_trial`).

    Returns
    -------
    Calibration
        The last round's (:func:`assistlab.models.disagreement.calibrate` over its trials).
    """
    params = dict(controller_params or {})
    if {"baseline", "alarm_level"} & set(params):
        raise InputError("practice_calibration sets baseline and alarm_level itself; leave them out")
    for name, value in (("trials", trials), ("rounds", rounds)):
        if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 100:
            raise InputError(f"practice_calibration: {name} must be an integer from 1 to 100, got {value!r}")
    A, B = discrete_model()
    calibration = None
    for r in range(rounds):
        given = {} if calibration is None else {"baseline": calibration.baseline,
                                                "alarm_level": calibration.alarm_level}
        ctrl = get_controller("adaptive-risk", **params, **given).plan(A, B, DT, reference)
        logs = [run_trial(ctrl, human=person, reference=reference, seed=seed + 100 * r + j, human_params=human_params,
                          time_limit=time_limit).log["disagreement"] for j in range(trials)]
        # each trial's first three windows left out, as assistlab calibrate does
        calibration = calibrate(logs, alarm, dt=DT, settle=SETTLE_WINDOWS * ctrl.adaptive_.window)
    return calibration
