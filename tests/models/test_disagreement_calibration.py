"""The disagreement statistic calibrated on a person's practice: baseline and alarm level from their own series."""

import math

import numpy as np
import pytest

from assistlab.models import InputError
from assistlab.models.disagreement import Calibration, Disagreement, calibrate


def test_the_calibration_is_the_practice_s_mean_and_quantile_against_a_closed_form():
    """s = 1 + Exp(3): mean 4 and 0.99 quantile 1 + 3 ln 100 = 14.82 in closed form; 400 s of steps estimate both
    (the quantile's standard error ~0.5 % here), after the first second of each trial is left out."""
    rng = np.random.default_rng(11)
    trials = [np.concatenate([np.full(1000, 500.0), 1.0 + rng.exponential(3.0, 200_000)]) for _ in range(2)]
    cal = calibrate(trials, 0.99, dt=0.001, settle=1.0)
    assert cal.samples == 400_000
    assert cal.baseline == pytest.approx(4.0, rel=0.01)
    assert cal.alarm_level == pytest.approx(1.0 + 3.0 * math.log(100.0), rel=0.02)
    # the settling steps are left out: with them the mean would be 5.2
    assert calibrate(trials, 0.99, dt=0.001, settle=0.0).baseline > 5.0


def _person_forces(rng, n, scale, rho):
    """Forces of a person noisier (``scale`` times the model's standard deviation) and autocorrelated (AR(1),
    ``rho`` per update) than the model N(0, I), shape (n, 2)."""
    e = rng.normal(size=(n, 2)) * math.sqrt(1.0 - rho * rho)
    u = np.empty((n, 2))
    u[0] = rng.normal(size=2)
    for j in range(1, n):
        u[j] = rho * u[j - 1] + e[j]
    return scale * u


def _series(stat, forces):
    stat.reset()
    return np.array([stat.update(0, ux, uy) for ux, uy in forces])


def test_calibrated_on_practice_a_noisier_autocorrelated_person_alarms_about_as_often_as_asked():
    """The model's alarm level (the time-averaged test, right for white forces drawn from the model) is exceeded
    most of the time by a person 1.5x noisier with correlated forces; calibrated on 120 s of that person's
    practice, the same person's next 600 s exceed it on 0.3-3 % of the updates (1 % asked)."""
    rng = np.random.default_rng(12)
    model = Disagreement(np.zeros((1, 2)), np.eye(2)[None], period=0.01, window=0.5, alarm=0.99)
    held_out = _series(model, _person_forces(rng, 60_000, 1.5, 0.95))
    assert np.mean(held_out[300:] > model.alarm_level) > 0.3
    practice = [_series(model, _person_forces(rng, 6_000, 1.5, 0.95)) for _ in range(2)]
    cal = calibrate(practice, 0.99, dt=0.01, settle=1.5)
    calibrated = Disagreement(np.zeros((1, 2)), np.eye(2)[None], period=0.01, window=0.5, alarm=0.99, calibration=cal)
    assert calibrated.alarm_level == cal.alarm_level and calibrated.baseline == cal.baseline
    rate = np.mean(_series(calibrated, _person_forces(rng, 60_000, 1.5, 0.95))[300:] > cal.alarm_level)
    assert 0.003 < rate < 0.03, rate


def test_a_calibrated_level_runs_from_the_baseline_to_the_alarm_level_and_starts_at_the_baseline():
    stat = Disagreement(np.zeros((1, 2)), np.eye(2)[None], period=0.01, window=0.01,
                        calibration=Calibration(4.0, 10.0))
    assert stat.statistic == 4.0 and stat.level() == 0.0
    for target, level in ((4.0, 0.0), (7.0, 0.5), (10.0, 1.0), (3.0, 0.0), (20.0, 1.0)):
        stat.statistic = target
        assert stat.level() == pytest.approx(level, abs=1e-12)


@pytest.mark.parametrize("trials, kwargs, match", [
    ([], {}, "at least one"),
    ([np.r_[np.ones(2000), np.nan]], {}, "not finite"),
    ([np.ones(3000)], {}, "is not above its mean"),
    ([np.arange(2000.0)], {}, "at least 1 s"),
    ([np.arange(5000.0)], {"alarm": 1.0}, "quantile"),
    ([np.arange(5000.0)], {"settle": float("inf")}, "settle a non-negative"),
    ([np.arange(5000.0)], {"settle": -1.0}, "settle a non-negative"),
])
def test_bad_practice_is_one_line(trials, kwargs, match):
    with pytest.raises(InputError, match=match):
        calibrate(trials, dt=0.001, **kwargs)
    with pytest.raises(InputError, match="dt must be a positive"):
        calibrate([np.arange(5000.0)], dt=0.0)


@pytest.mark.parametrize("baseline, level", [(5.0, 5.0), (0.0, 3.0), (float("nan"), 3.0), (2.0, float("inf"))])
def test_a_calibration_needs_a_positive_baseline_below_its_alarm_level(baseline, level):
    with pytest.raises(InputError, match="0 < baseline < alarm_level"):
        Calibration(baseline, level)
