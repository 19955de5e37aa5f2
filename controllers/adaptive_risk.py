"""Plugin ``adaptive-risk``: theta set online from the measured disagreement.

The paper's robot takes a more or less active role by its confidence in the prediction, but
its theta is fixed per condition.  Here theta follows the measured disagreement
(:class:`assistlab.models.disagreement.Disagreement`: the measured human force against the
force the model predicts of the person at the current time, ``N(mu_u + f, Sigma_u)``, the task
model's force less the robot's at the reference, ``-f`` its feed-forward): risk-averse
(theta < 0, stiffer where the model is uncertain, eq. (12)-(13)) while the person moves as
predicted, risk-seeking (theta > 0, softer: the person decides the way, the paper's Sec. V)
while they depart.  At the first tick at or after every 10 ms boundary (every 10th tick where the loop
steps every tick; a caller stepping every 3 or 15 ms is served too, theta's slew counted per boundary passed)::

    theta* = theta_averse + level (theta_seeking - theta_averse),     level in [0, 1]
    theta  <- theta + clip(theta* - theta, -r T, r T),                r = (theta_seeking - theta_averse) / switch_time

with ``theta_averse = -averse |theta_b|`` and ``theta_seeking = seeking |theta_b|``, fractions of
the plan's admissible bound ``theta_b`` (:func:`assistlab.controllers.riccati.admissible_theta`).

Existence.  The plan is solved at ``levels`` thetas between the two limits (:func:`level_thetas`) when
the plugin plans (each solve succeeds only where the recursion's test ``Pi[k+1]^-1 + W[k] > 0``
holds at every step, :func:`assistlab.controllers.riccati.solve`: that is the certificate), and
the loop interpolates the gains and feed-forward linearly in theta between the two nearest.
The admissible thetas are the interval ``[theta_b, inf)`` (the recursion's test is monotone in
theta; Jacobson 1973, IEEE TAC 18; Whittle 1981, Adv. Appl. Prob. 13), so every theta the loop
reaches, held inside the two certified limits, has a plan.

Bumpless.  The change of theta at an update is spread evenly over the ticks to the next 10 ms boundary
(ten where the loop runs every tick, fewer for an update off the grid), so where the loop runs every tick
theta moves by at most ``(theta_seeking - theta_averse) dt / switch_time`` a tick and the gain by that times the
steepest segment's slope ``max_j |K[j+1] - K[j]| / (theta[j+1] - theta[j])``; the force's rate at a switch
against the same law with theta held is measured in docs/explanation/phase.md#risk-set-online (not
strictly no larger: up to 1.11x at the default switch_time on a test trial).

The plan is indexed by time (``phase = "time"``); theta, the statistic and the gains applied are
logged per step (``theta``, ``disagreement``, ``gains``).
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from assistlab.controllers import riccati
from assistlab.controllers.cache import ContentCache
from assistlab.controllers.params import positive, resolve, show
from assistlab.controllers.phase_plan import UPDATE_EVERY
from assistlab.controllers.plugins import RiccatiController
from assistlab.controllers.registry import register
from assistlab.models.basics.errors import InputError
from assistlab.models.disagreement import Calibration, Disagreement

#: the risk-averse limit's largest fraction of the admissible bound: a level on the bound has no plan (its gains
#: grow without limit); at 0.95 the first level's largest gain is 4.5x the risk-neutral plan's (149 against 33,
#: a track reference)
MAX_AVERSE = 0.95

#: the default quantile of the time-averaged test at which theta reaches the risk-seeking limit (model's level)
ALARM = 0.99
#: the levels' solutions by problem and thetas: a calibration's practice rounds and the calibrated plan solve the
#: same levels (only the statistic's baseline and alarm level differ); ~16 MB an entry at T = 12,000, arrays read-only
LEVELS = ContentCache(maxsize=4)

#: the Riccati plugins' parameters this one does not take: theta is set online, the plan indexed by time
_NOT_TAKEN = {"theta": None, "beta": None, "risk": None, "phase": "time", "arm_stiffness": None, "arm_damping": None,
              "intent": "arm", "person_delay": None, "person_feedforward": None}


@dataclass(frozen=True)
class AdaptiveParams:
    """The plugin's own parameters, resolved (see :class:`AdaptiveRisk`)."""

    averse: float
    seeking: float
    levels: int
    window: float
    alarm: float
    switch_time: float
    calibration: Calibration | None


class AdaptiveRisk(RiccatiController):
    """Risk-sensitive tracking with the Mahalanobis distance (eq. (6)) whose theta follows the disagreement.

    Parameters
    ----------
    wp, wv, R, full_covariance, feedforward, solver, terminal :
        As :class:`~assistlab.controllers.plugins.RiccatiController`.
    averse, seeking : float
        The risk-averse and risk-seeking limits as fractions of the admissible bound, averse in [0, 0.95]
        (:data:`MAX_AVERSE`: a level on the bound has no plan), seeking in [0, 1]
        (default 0 and 0.75: on the built-in model a plan stiffer than risk-neutral does not lower
        the effort of a person who agrees, docs/explanation/phase.md#the-intent-observer-and-adaptive-risk-measured).
    levels : int
        Thetas the plan is solved at between the limits (2-65, default 9).
    window : float
        The statistic's time constant, s (default 0.5).
    alarm : float
        The quantile of the time-averaged NIS test (:mod:`assistlab.models.disagreement`) at which theta reaches
        the risk-seeking limit (default 0.99).
    switch_time : float
        s for theta to cross from one limit to the other (default 1; 0 jumps, not bumpless).
    baseline, alarm_level : float, optional
        The person's own calibration of the statistic (both or neither): where theta is at the
        risk-averse and at the risk-seeking limit, in place of the model's mean 2 and the
        ``alarm`` quantile of the time-averaged test (``assistlab calibrate`` reads them off
        practice trials, :func:`assistlab.models.disagreement.calibrate`;
        docs/explanation/phase.md#calibrated-on-the-person).

    Attributes (after :meth:`plan`)
    -------------------------------
    thetas_ : ndarray (levels,)
        The certified thetas, N^-2, risk-averse first.
    K_levels_ : ndarray (levels, T, 2, 4)
        The gains at each, the stationary hold gain last.
    ff_levels_ : ndarray (levels, T, 2)
        Their feed-forward, N (zeros without; zero past the horizon).
    adaptive_ : AdaptiveParams
    alarm_level_ : float
        The smoothed statistic's alarm level (2.49 at the defaults; ``alarm_level`` when calibrated).
    baseline_ : float
        Its level of agreement (2, or ``baseline``).
    theta_now_ : float
        The theta of the last update, N^-2 (the operator window's HUD reads it as the trial runs).
    """

    name = "adaptive-risk"
    distance = "mahalanobis"
    risk_sign = 0
    reads_human = True

    def __init__(self, wp: float | None = None, wv: float | None = None, R=1.0, full_covariance: bool = False,
                 feedforward: bool = False, solver: str = "auto", *, terminal: str = "dare", averse: float = 0.0,
                 seeking: float = 0.75, levels: int = 9, window: float = 0.5, alarm: float = ALARM,
                 switch_time: float = 1.0, baseline: float | None = None, alarm_level: float | None = None):
        # not the base's __init__: theta, risk, phase and the arm are not this plugin's parameters
        self.wp = wp
        self.wv = wv
        self.R = R
        self.full_covariance = full_covariance
        self.feedforward = feedforward
        self.solver = solver
        self.terminal = terminal
        self.averse = averse
        self.seeking = seeking
        self.levels = levels
        self.window = window
        self.alarm = alarm
        self.switch_time = switch_time
        self.baseline = baseline
        self.alarm_level = alarm_level

    def check_params(self):
        """The Riccati parameters (:func:`~assistlab.controllers.params.resolve`), this plugin's checked too."""
        self._adaptive()
        return resolve(self, fixed=_NOT_TAKEN)

    def _adaptive(self) -> AdaptiveParams:
        try:
            return _resolve(self)
        except InputError as exc:
            raise InputError(f"{self.name}: {exc}") from None

    def plan(self, A, B, dt, reference) -> AdaptiveRisk:
        """Solve the plan at every theta of :attr:`thetas_` (each solve certifies its existence).

        Raises
        ------
        InputError
            A bad parameter, or a reference without force variance (theta has no effect and no bound).
        """
        p = self.check_params()
        ap = self._adaptive()
        A, B = self._check_plant(A, B, dt, reference)
        problem = self.problem(A, B, reference, p)
        bound = riccati.admissible_theta(problem, cache=self.bound_cache)
        if not (np.isfinite(bound) and bound < 0):
            raise InputError(f"{self.name}: {reference.source} has no finite admissible theta (no force variance?): "
                             "theta would have nothing to follow")
        thetas = level_thetas(bound, ap.averse, ap.seeking, ap.levels)
        sols = LEVELS.get(problem.digest() + thetas.tobytes(), lambda: _solve_levels(problem, thetas))
        T1 = sols[0].K.shape[0]
        self.K_levels_ = np.stack([np.concatenate([s.K, s.K_hold[None]]) for s in sols])
        ff = [s.f if p.feedforward else np.zeros((T1, 2)) for s in sols]
        self.ff_levels_ = np.stack([np.concatenate([f, np.zeros((1, 2))]) for f in ff])
        self.thetas_ = thetas
        self.adaptive_ = ap
        self._learned(p, problem, bound, sols[0])
        self.phase_force_ = None
        # the schedule a plain reader sees (gains, figures, the recording's begin): the risk-averse start
        self._set_schedule(sols[0].K, reference.mean, thetas[0], sols[0].f if p.feedforward else None,
                           hold=sols[0].K_hold)
        # the full force covariance, whatever the plan uses (full_covariance): the statistic is a test of the model
        self._stat = Disagreement(reference.force_mean, reference.force_cov, UPDATE_EVERY * dt, ap.window, ap.alarm,
                                  calibration=ap.calibration)
        self.alarm_level_ = self._stat.alarm_level
        self.baseline_ = self._stat.baseline
        span = thetas[-1] - thetas[0]
        self._max_step = span if ap.switch_time == 0 else span * UPDATE_EVERY * dt / ap.switch_time
        self._index = np.arange(ap.levels, dtype=float)
        self._mean = np.asarray(reference.mean, dtype=float)
        # the loop's tables: per level and tick the row [K (8, row-major), ff (2)]; the feed-forward as floats too
        # (the statistic reads one sample an update)
        L, T = self.K_levels_.shape[:2]
        self._rows = np.concatenate([self.K_levels_.reshape(L, T, 8), self.ff_levels_], axis=2)
        self._ffx, self._ffy = self.ff_levels_[:, :, 0].tolist(), self.ff_levels_[:, :, 1].tolist()
        self._ticks = np.arange(UPDATE_EVERY)
        self._ramp = np.arange(1, UPDATE_EVERY + 1) / UPDATE_EVERY
        self._fast_force = self._law
        self._reset_run()
        self._planned_on(A, B, dt, reference)
        return self

    # -- the 1 kHz law ---------------------------------------------------------
    def _reset_run(self) -> None:
        self._stat.reset()
        self.theta_now_ = float(self.thetas_[0])
        self._k0 = 0
        self._next = 0            # the first tick of the next 10 ms boundary: the next update at or after it
        self._blk = None
        self._log = []            # (k, theta (10,), statistic, K (10, 2, 4), mean (10, 4)) per update
        self._steps = 0

    def _law(self, k: int, x: float, y: float, vx: float, vy: float, hx: float, hy: float):
        if k == 0 and self._steps:
            self._reset_run()
        if self._blk is None or k >= self._next:
            # the first tick at or after each 10 ms boundary (a caller may step every tick or every few)
            self._update(k, hx, hy)
        t = k - self._k0
        if t < 0:
            raise InputError(f"{self.name}: the loop went back from tick {self._k0} to {k} (only 0 starts a trial)")
        rows, mean = self._blk
        r, mr = rows[t], mean[t]
        ex, ey, evx, evy = x - mr[0], y - mr[1], vx - mr[2], vy - mr[3]
        ux = -(r[0] * ex + r[1] * ey + r[2] * evx + r[3] * evy) - r[8]
        uy = -(r[4] * ex + r[5] * ey + r[6] * evx + r[7] * evy) - r[9]
        self._steps = k + 1
        return ux, uy

    def _update(self, k: int, hx: float, hy: float) -> None:
        """Every 10 ms: the statistic, theta's step towards its target, the next ten ticks' gains."""
        th = self.thetas_
        i = min(k, self._mean.shape[0] - 1)
        # the person's force the model predicts where the dyad follows the plan: the model's force less the robot's
        # at the reference (-ff, at the theta applied now), so that a person held off the reference reads K e
        n_levels = len(th)
        g = float(np.interp(self.theta_now_, th, self._index))     # the fractional level: linear in theta
        j = min(int(g), n_levels - 2)
        w = g - j
        fx = (1.0 - w) * self._ffx[j][i] + w * self._ffx[j + 1][i]
        fy = (1.0 - w) * self._ffy[j][i] + w * self._ffy[j + 1][i]
        stat = self._stat.update(i, hx - fx, hy - fy)
        target = th[0] + self._stat.level() * (th[-1] - th[0])
        start = self.theta_now_
        # the slew per 10 ms boundary passed since the last update (one where the loop steps every tick)
        crossed = 1 if self._blk is None else k // UPDATE_EVERY - self._k0 // UPDATE_EVERY
        step = self._max_step * crossed
        new = start + min(max(target - start, -step), step)
        # the change spread over the ticks to the next boundary (bumpless: ten where the loop steps every tick,
        # fewer where an update falls off the 10 ms grid); the gains interpolated between certified levels
        nxt = (k // UPDATE_EVERY + 1) * UPDATE_EVERY
        span = nxt - k
        ramp = start + (new - start) * (self._ramp if span == UPDATE_EVERY else np.minimum(self._ticks + 1, span) / span)
        g = np.interp(ramp, th, self._index)
        j = np.minimum(g.astype(int), n_levels - 2)
        kk = np.minimum(self._ticks + k, self._rows.shape[1] - 1)
        lo = self._rows[j, kk]
        blk = lo + (g - j)[:, None] * (self._rows[j + 1, kk] - lo)
        mean = self._mean[np.minimum(kk, self._mean.shape[0] - 1)]
        self._blk = (blk.tolist(), mean.tolist())
        self._k0 = k
        self._next = nxt
        self.theta_now_ = float(new)
        self._log.append((k, ramp, stat, blk, mean))

    def rows_carry_law(self) -> bool:
        """True: :meth:`segment` gives the rows at the theta the measured force set."""
        return True

    def segment(self, k0: int, n: int):
        """The plan the 1 kHz law applies at ticks ``k0 .. k0 + n - 1`` if theta stays where it is.

        Ticks of the current 10 ms block get the block's rows (the ramp towards
        :attr:`theta_now_`, exactly what :meth:`force` applies at them); later ticks the rows at
        :attr:`theta_now_`, held, interpolated between the certified levels as the law
        interpolates them.  The device bridge's table mode sends them
        (:class:`assistlab.app.bridge.client.TablePlanner`): between two tables the device
        holds the theta of the last update, at most one slew step (``switch_time``) from what
        the law's next update applies.  Returns ``K (n, 2, 4)``, ``mean (n, 4)`` and ``f (n, 2)``
        as :meth:`TimeLaw.segment <assistlab.controllers.base.TimeLaw.segment>` (the force is
        ``-K (xi - mean) - f``).
        """
        k = np.arange(k0, k0 + n)
        th = self.thetas_
        g = float(np.interp(self.theta_now_, th, self._index))
        j = min(int(g), len(th) - 2)
        kk = np.minimum(k, self._rows.shape[1] - 1)
        lo = self._rows[j, kk]
        rows = lo + (g - j) * (self._rows[j + 1, kk] - lo)
        if self._blk is not None:
            inside = (k >= self._k0) & (k < self._next)        # the block lasts until the law's next update
            rows[inside] = np.asarray(self._blk[0])[k[inside] - self._k0]
        mean = self._mean[np.minimum(k, self._mean.shape[0] - 1)]
        return rows[:, :8].reshape(n, 2, 4), mean, rows[:, 8:10]

    def applied(self, n: int) -> dict:
        """``ref_mean (n, 4)``, ``gains (n, 2, 4)``, ``theta (n,)`` (N^-2) and ``disagreement (n,)`` as applied."""
        if not self._log:
            return super().applied(n)
        # tick m was given the block of the last update at or before it, its row m - start (the last row past ten)
        starts = np.array([r[0] for r in self._log])
        m = np.arange(n)
        u = np.maximum(np.searchsorted(starts, m, side="right") - 1, 0)
        t = np.clip(m - starts[u], 0, UPDATE_EVERY - 1)
        theta = np.stack([r[1] for r in self._log])[u, t]
        stat = np.array([r[2] for r in self._log])[u]
        gains = np.stack([r[3] for r in self._log])[u, t, :8].reshape(-1, 2, 4)
        mean = np.stack([r[4] for r in self._log])[u, t]
        return {"ref_mean": mean, "gains": gains, "theta": theta, "disagreement": stat}


def _solve_levels(problem, thetas) -> list:
    """``riccati.solve`` at each theta, its arrays made read-only (the solutions are shared through :data:`LEVELS`)."""
    sols = [riccati.solve(problem, th) for th in thetas]
    for sol in sols:
        for a in (sol.K, sol.f, sol.K_hold, sol.terminal_cost):
            if isinstance(a, np.ndarray):
                a.flags.writeable = False
    return sols


def level_thetas(bound: float, averse: float, seeking: float, levels: int) -> np.ndarray:
    """The thetas the plan is solved at, shape (levels,), N^-2: from ``-averse |bound|`` to ``seeking |bound|``,
    evenly spaced in ``log(theta - bound)``, the distance to the admissible bound.

    Near the bound the gains grow like ``1 / (theta - bound)`` (the recursion's ``Pi^-1 + theta Sigma`` nears
    singular), so linear interpolation between evenly spaced levels is worst in the segment next to it (27 %
    of the gain at ``averse`` 0.95 with 9 levels on a track reference); geometric spacing of the distance puts
    the levels where the gain bends (docs/explanation/phase.md#risk-set-online measures the interpolation error).
    """
    b = abs(bound)
    near, far = (1.0 - averse) * b, (1.0 + seeking) * b
    return bound + np.geomspace(near, far, levels)


def _resolve(ctrl) -> AdaptiveParams:
    fractions = []
    for key, top in (("averse", MAX_AVERSE), ("seeking", 1.0)):
        v = getattr(ctrl, key)
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not 0.0 <= v <= top:
            raise InputError(f"{key} must be a fraction in [0, {top:g}] of the admissible bound, got {show(v)}")
        fractions.append(float(v))
    if fractions[0] + fractions[1] == 0:
        raise InputError("averse and seeking are both 0: theta would have nowhere to go (use risk-neutral)")
    levels = ctrl.levels
    if isinstance(levels, bool) or not isinstance(levels, numbers.Integral) or not 2 <= levels <= 65:
        raise InputError(f"levels must be an integer from 2 to 65, got {show(levels)}")
    window = positive("window", ctrl.window)
    alarm = ctrl.alarm
    if isinstance(alarm, bool) or not isinstance(alarm, numbers.Real) or not 0.5 < alarm < 1.0:
        raise InputError(f"alarm must be a quantile in (0.5, 1), got {show(alarm)}")
    switch = positive("switch_time", ctrl.switch_time, zero=True)
    if window > 60 or switch > 60:
        raise InputError(f"window and switch_time are at most 60 s, got {window:g}, {switch:g}")
    return AdaptiveParams(fractions[0], fractions[1], int(levels), window, float(alarm), switch, _calibration(ctrl))


def _calibration(ctrl) -> Calibration | None:
    """``baseline`` and ``alarm_level`` as a calibration (both or neither)."""
    given = [v is not None for v in (ctrl.baseline, ctrl.alarm_level)]
    if not any(given):
        return None
    if not all(given):
        raise InputError("baseline and alarm_level come together (assistlab calibrate prints both), got "
                         f"baseline={show(ctrl.baseline)}, alarm_level={show(ctrl.alarm_level)}")
    if isinstance(ctrl.baseline, bool) or isinstance(ctrl.alarm_level, bool):
        raise InputError(f"baseline and alarm_level are numbers, got {show(ctrl.baseline)}, {show(ctrl.alarm_level)}")
    if ctrl.alarm != ALARM:
        raise InputError(f"alarm={show(ctrl.alarm)} has no effect with a calibration (alarm_level is the practice's "
                         "quantile: assistlab calibrate --alarm sets which)")
    return Calibration(ctrl.baseline, ctrl.alarm_level)


register(AdaptiveRisk)
