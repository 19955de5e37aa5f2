"""How far the measured force is from what the task model predicts: a disagreement statistic.

The paper reads the task model's force covariance ``Sigma_u`` as the level of disagreement
the dyad may meet (its Sec. III-C, Fig. 5); this module measures the disagreement that
happens.  At each update ``j`` (every ``period`` s) a force ``u`` is compared with the
model's prediction at the current phase ``i``, ``N(mu_u[i], Sigma_u[i])``, by its normalised
innovation squared (Bar-Shalom, Li and Kirubarajan 2001, "Estimation with applications to
tracking and navigation", sec. 5.4).  adaptive-risk gives it the measured human force less
what the robot does at the reference (``u = u_h - f``, ``-f`` the plan's feed-forward): where
the dyad follows the plan the person pushes ``mu_u + f``, and a person held a distance ``e``
off the reference by gains ``K`` pushes ``K e`` more, which the force on the object (``u_h +
u_r``, the kinematics alone) would not show::

    e[j] = (u - mu_u[i])' Sigma_u[i]^-1 (u - mu_u[i])          chi-square with 2 dof under the model

and smoothed by an exponential window of time constant ``window``::

    s[j] = s[j-1] + a (e[j] - s[j-1]),        a = 1 - exp(-period / window),   s[0] = 2.

Where the person moves as the model predicts, ``s`` stays near its mean, 2; where they
depart, it grows.  The alarm level is the time-averaged NIS test's (Bar-Shalom, Li and
Kirubarajan sec. 5.4.2: the mean of ``N`` independent NIS is ``chi2(2 N) / N`` under the
model), with ``N`` the smoothing's effective window, the moving average's length of the same
variance for white input, ``N_eff = (2 - a) / a`` (``Var s = a / (2 - a) Var e``)::

    alarm level = chi2_quantile(alarm; 2 N_eff) / N_eff          (2.49 at window 0.5 s, period 10 ms, 0.99)

A moment match, not exact (an exponential window of chi-square is not chi-square): forces
drawn from the model exceed it on 1.0-1.3 % of the updates at ``alarm`` 0.99 (windows 2 s to
50 ms; tested).  :meth:`Disagreement.level` maps ``s`` onto [0, 1] between the mean, 2, and
the alarm level: 0 agreement, 1 a departure.

Calibrated on the person.  A person's forces are autocorrelated and noisier than the
demonstrations the model's covariance comes from, so on people the levels above alarm most of
every trial (docs/explanation/phase.md#risk-set-online).  :func:`calibrate` takes both numbers
from the person's own practice trials instead: the baseline is the mean of ``s`` there and the
alarm level its ``alarm`` quantile (an empirical quantile: no distribution assumed), so that
the person as practised exceeds it on ``1 - alarm`` of the time by construction; the rate on a
trial not used for the calibration is measured, not assumed.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np
from scipy.special import gammaincinv

from assistlab.models.basics.errors import InputError

#: the statistic's mean under the model (two force components)
DOF = 2


def chi2_quantile(p: float) -> float:
    """The ``p`` quantile of the chi-square distribution with 2 dof: ``-2 ln(1 - p)`` (closed form)."""
    return -2.0 * math.log1p(-p)


def effective_updates(period: float, window: float) -> float:
    """``N_eff = (2 - a) / a``, ``a = 1 - exp(-period / window)``: the moving average's length whose variance for
    white input equals the exponential window's (module docstring)."""
    a = 1.0 - math.exp(-period / window)
    return (2.0 - a) / a


def averaged_quantile(p: float, n: float) -> float:
    """The ``p`` quantile of the mean of ``n`` (real, > 0) independent chi-square(2) variables: ``chi2(2 n) / n``.

    ``chi2(k)`` is ``2 Gamma(k / 2, 1)``, so its quantile is ``2 P^-1(k / 2, p)`` with ``P^-1`` the inverse of
    the regularised lower incomplete gamma function (what scipy.stats' ``chi2.ppf`` computes, whose module
    import costs 0.8 s in every process).
    """
    return 2.0 * float(gammaincinv(DOF * n / 2.0, p)) / n


class Disagreement:
    """The windowed normalised innovation squared of the module docstring.

    Parameters
    ----------
    force_mean : ndarray (T, 2)
        ``mu_u`` by phase sample, N.
    force_cov : ndarray (T, 2, 2)
        ``Sigma_u`` by phase sample, N^2 (positive definite).
    period : float
        s between updates.
    window : float
        Time constant of the smoothing, s (>= period).
    alarm : float
        The quantile in (0.5, 1) at which :meth:`level` reaches 1.

    calibration : Calibration, optional
        The person's own baseline and alarm level (:func:`calibrate`), in place of the model's
        mean 2 and the time-averaged test's quantile.

    Attributes
    ----------
    effective_updates : float
        ``N_eff``, the smoothing's effective window in updates.
    baseline : float
        Where :meth:`level` is 0: the statistic's mean under the model, 2, or the calibration's.
    alarm_level : float
        Where :meth:`level` is 1: the time-averaged NIS test's ``alarm`` quantile, ``chi2(2 N_eff) / N_eff``,
        or the calibration's.
    statistic, nis : float
        The smoothed statistic ``s`` and the last update's ``e``.
    """

    def __init__(self, force_mean, force_cov, period: float, window: float = 0.5, alarm: float = 0.99,
                 calibration: Calibration | None = None):
        mean = np.asarray(force_mean, dtype=float)
        cov = np.asarray(force_cov, dtype=float)
        if mean.ndim != 2 or mean.shape[1] != 2 or cov.shape != (mean.shape[0], 2, 2):
            raise InputError(f"disagreement: force mean (T, 2) and covariance (T, 2, 2), got {mean.shape}, {cov.shape}")
        if not (math.isfinite(period) and period > 0 and math.isfinite(window) and window >= period):
            raise InputError(f"disagreement: window ({window!r} s) must be at least the update period ({period!r} s)")
        if not (isinstance(alarm, (int, float)) and 0.5 < alarm < 1):
            raise InputError(f"disagreement: alarm must be a quantile in (0.5, 1), got {alarm!r}")
        det = cov[:, 0, 0] * cov[:, 1, 1] - cov[:, 0, 1] * cov[:, 1, 0]
        if not (np.all(np.isfinite(cov)) and np.all(cov[:, 0, 0] > 0) and np.all(det > 0)):
            raise InputError("disagreement: the force covariance must be positive definite at every sample")
        # Sigma^-1 per sample as plain floats (an update reads one sample)
        self._mx, self._my = mean[:, 0].tolist(), mean[:, 1].tolist()
        self._ixx = (cov[:, 1, 1] / det).tolist()
        self._iyy = (cov[:, 0, 0] / det).tolist()
        self._ixy = (-0.5 * (cov[:, 0, 1] + cov[:, 1, 0]) / det).tolist()
        self._T = mean.shape[0]
        self.effective_updates = effective_updates(period, window)
        if calibration is None:
            self.baseline, self.alarm_level = float(DOF), averaged_quantile(alarm, self.effective_updates)
        else:
            self.baseline, self.alarm_level = calibration.baseline, calibration.alarm_level
        self._a = 1.0 - math.exp(-period / window)
        self.reset()

    def reset(self) -> None:
        """Before the first update: the statistic at its baseline (the mean under the model, or the person's)."""
        self.statistic = self.baseline
        self.nis = self.baseline

    def update(self, i: int, ux: float, uy: float) -> float:
        """One update with the force ``(ux, uy)`` (N) at phase sample ``i``; returns the smoothed statistic."""
        i = 0 if i < 0 else (self._T - 1 if i >= self._T else i)
        ex, ey = ux - self._mx[i], uy - self._my[i]
        self.nis = e = self._ixx[i] * ex * ex + 2.0 * self._ixy[i] * ex * ey + self._iyy[i] * ey * ey
        self.statistic += self._a * (e - self.statistic)
        return self.statistic

    def level(self) -> float:
        """The statistic on [0, 1]: 0 at or below :attr:`baseline`, 1 at or above :attr:`alarm_level`."""
        s = (self.statistic - self.baseline) / (self.alarm_level - self.baseline)
        return 0.0 if s < 0 else (1.0 if s > 1 else s)


@dataclass(frozen=True)
class Calibration:
    """A person's baseline and alarm level of the smoothed statistic (:func:`calibrate`).

    Attributes
    ----------
    baseline : float
        The mean of ``s`` over the practice, dimensionless (2 under the model).
    alarm_level : float
        Its ``alarm`` quantile there (> baseline).
    alarm : float or None
        That quantile's probability (None: given, not computed here).
    samples : int
        Steps the two were taken from (0: given).
    """

    baseline: float
    alarm_level: float
    alarm: float | None = None
    samples: int = 0

    def __post_init__(self):
        b, a = self.baseline, self.alarm_level
        if not (isinstance(b, numbers.Real) and isinstance(a, numbers.Real) and math.isfinite(b)
                and math.isfinite(a) and 0.0 < b < a):
            raise InputError(f"disagreement: a calibration needs 0 < baseline < alarm_level, got {b!r} and {a!r}")
        object.__setattr__(self, "baseline", float(b))
        object.__setattr__(self, "alarm_level", float(a))


#: windows (time constants) of a practice trial's start left out of a calibration: the smoothing starts at its
#: baseline and takes about three time constants to forget it (e^-3 = 5 % left)
SETTLE_WINDOWS = 3.0
#: s left out at the default window, 0.5 s
SETTLE = SETTLE_WINDOWS * 0.5


def calibrate(statistics, alarm: float = 0.99, *, dt: float = 0.001, settle: float = SETTLE) -> Calibration:
    """The baseline and alarm level of the smoothed statistic on a person's practice trials.

    Parameters
    ----------
    statistics : sequence of ndarray (n_i,)
        The statistic ``s`` per step of each practice trial (``disagreement`` in a trial's log,
        docs/reference/file-formats.md), trials of the person with the plan it is to serve.
    alarm : float
        The quantile in (0.5, 1) that becomes the alarm level.
    dt : float
        s per step of the series.
    settle : float
        s at each trial's start left out (the smoothing's start value, not the person).

    Returns
    -------
    Calibration
        ``baseline = mean(s)``, ``alarm_level = quantile(s, alarm)`` (NumPy's default, linear),
        over the steps kept of all trials together.

    Raises
    ------
    InputError
        No trial, a value that is not finite, fewer than one second of steps kept, or a series
        without spread (no alarm level above its mean).
    """
    if isinstance(alarm, bool) or not isinstance(alarm, numbers.Real) or not 0.5 < alarm < 1:
        raise InputError(f"disagreement: alarm must be a quantile in (0.5, 1), got {alarm!r}")
    if not (math.isfinite(dt) and dt > 0 and math.isfinite(settle) and settle >= 0):
        raise InputError(f"disagreement: dt must be a positive and settle a non-negative number of seconds, got "
                         f"{dt!r} and {settle!r}")
    skip = int(round(settle / dt))
    kept = [np.asarray(s, dtype=float).ravel()[skip:] for s in statistics]
    if not kept:
        raise InputError("disagreement: a calibration needs at least one practice trial")
    s = np.concatenate(kept)
    if not np.all(np.isfinite(s)):
        raise InputError("disagreement: the practice statistic has values that are not finite")
    if s.size * dt < 1.0:
        raise InputError(f"disagreement: {s.size * dt:.2f} s of practice after the first {settle:g} s of each "
                         "trial; a calibration needs at least 1 s")
    baseline, level = float(np.mean(s)), float(np.quantile(s, alarm))
    if not (0.0 < baseline < level):
        raise InputError(f"disagreement: the practice statistic's {alarm:g} quantile ({level:.4g}) is not above its "
                         f"mean ({baseline:.4g}): no alarm level to calibrate (a constant series, or a quantile "
                         "too low for its skew)")
    return Calibration(baseline, level, float(alarm), int(s.size))
