"""The four assistive controllers of paper Sec. V.A, (a)-(d).

==============  =====  ===========  ============================  ===========
name            alias  distance     Q (per axis: pos, vel)        theta
==============  =====  ===========  ============================  ===========
lqr             a      Euclidean    diag(1e5, 1e4), eq. (5)       0
risk-neutral    b      Mahalanobis  diag(1e-2, 1e-3), eq. (6)     0
risk-averse     c      Mahalanobis  diag(1e-2, 1e-3)              -risk |bound|
risk-seeking    d      Mahalanobis  diag(1e-2, 1e-3)              +risk |bound|
==============  =====  ===========  ============================  ===========

All use ``R = I`` and plan through the public core :mod:`assistlab.controllers.riccati`:
a plugin's parameters (:mod:`assistlab.controllers.params`) give a
:class:`~assistlab.controllers.problem.RiccatiProblem` (:meth:`RiccatiController.problem`),
which ``riccati.solve`` solves at the plugin's theta.

Choice of theta: risk as a fraction of breakdown
------------------------------------------------
In SI units the risk term enters through ``W = B (R^-1 + theta Sigma_eps) B'``
(with ``Sigma_u = B Sigma_eps B'``): what matters is the dimensionless
``theta * Sigma_eps * R`` (R in N^-2).  The paper's ``beta = 2e-7`` in SI
units would give ``theta sigma_F^2 R = 2e-5`` at a 10 N force spread: a
0.001 % change, invisible; it must be in the paper's own (unstated) scaling.

The force variance of a learned model depends on the people and on how many
demonstrations disagree, so no fixed SI theta suits two models.  (c) and (d)
therefore take ``risk`` (dimensionless, in [0, 1]) and use

    theta = -risk |theta*|  for (c),    theta = +risk |theta*|  for (d),      DEFAULT_RISK = 0.5,

where ``theta*`` is the bisected admissible bound of the plan actually used
(:func:`assistlab.controllers.riccati.admissible_theta`: this reference, horizon,
weights and terminal cost): ``risk = 1`` is the edge of the "neurotic breakdown"
(eq. (12)-(13): ``Pi[k+1]^-1 + W[k]`` stops being positive definite), so
"risk-averse" means the same distance to breakdown for every participant.

Measured on the demo's task model (``assistlab demo``, seed 1; bound
theta* = -0.735 N^-2, about 3.3 times the closed-form ``-1 / max sigma_F^2``
= -0.221 of :func:`assistlab.controllers.bound.guaranteed_theta`), the
position-gain ratios at each axis's force-variance peak are

    ========  ==============  ==============  ==============  ==============
    risk      (c)/(b) y-peak  (c)/(b) x-peak  (d)/(b) y-peak  (d)/(b) x-peak
    ========  ==============  ==============  ==============  ==============
    0.3       1.28            1.10            0.83            0.92
    0.5       1.58            1.18            0.74            0.87
    0.8       2.53            1.32            0.65            0.81
    ========  ==============  ==============  ==============  ==============

(the y peak, 4.53 N^2 at t = 3.26 s, is the model's largest force variance;
the x peak is 1.95 N^2 at 6.62 s); tests/trials/study/test_demo_risk.py holds
the default to (c)/(b) >= 1.3 at the largest peak.  Close to ``risk = 1`` the
gains grow without bound near the step that breaks down.

An explicit ``theta`` overrides ``risk``; ``beta`` (a positive number, N^-2,
or ``"auto"``: half the closed-form bound, the previous default) gives
``theta = -+beta`` instead.
"""

from __future__ import annotations

import numpy as np

from assistlab.controllers import phase_plan, phase_tables, riccati
from assistlab.controllers.base import Controller
from assistlab.controllers.bound import guaranteed_theta
from assistlab.controllers.cache import ContentCache
from assistlab.controllers.params import DEFAULT_RISK, RiccatiParams, resolve
from assistlab.controllers.problem import RiccatiProblem, SolverUnavailable
from assistlab.controllers.registry import get as _registry_get
from assistlab.controllers.registry import register
from assistlab.models.basics.errors import InputError
from assistlab.models.intent_observer import IntentObserver, ObserverParams
from assistlab.models.phase import RobotDisplacement
from assistlab.models.reference import Reference

__all__ = ["DEFAULT_RISK", "DEFAULT_BETA", "AUTO_FRACTION", "RiccatiController", "LQR", "RiskNeutral", "RiskAverse",
           "RiskSeeking", "PAPER_SET", "admissible_theta", "plan_paper_set"]

#: no fixed |theta| by default: (c), (d) take ``risk`` of the bound
DEFAULT_BETA = None
#: with ``beta="auto"``: beta = AUTO_FRACTION / max_k lambda_max(R Sigma_eps[k])
AUTO_FRACTION = 0.5


class RiccatiController(Controller):
    """A finite-horizon (risk-sensitive) LQ tracking controller, eq. (7)-(13).

    Parameters
    ----------
    wp, wv : float
        Position and velocity weights of Q (per axis).
    R : float or ndarray (2, 2)
        Input weight, N^-2; a number means ``R * I``.
    theta : float, optional
        Risk sensitivity of eq. (10)-(13), N^-2 (negative: risk-averse).  The
        plugin's default when omitted: 0 for (a), (b); ``-+risk |theta*|`` for (c), (d).
    risk : float, optional
        (c), (d) only: |theta| as a fraction in [0, 1] of the admissible bound
        ``theta*`` of the plan (module docstring); default ``DEFAULT_RISK``.
        theta = 0 where the reference has no force variance (theta has no effect).
    beta : None, "auto" or float
        A fixed |theta| for (c), (d) instead of ``risk``, N^-2; "auto" takes
        AUTO_FRACTION of the closed-form bound.  Default None (use ``risk``).
    full_covariance : bool
        Use the full 4x4 state covariance (symmetric inverse square root) and
        the full force covariance instead of their diagonals (Mahalanobis only).
    feedforward : bool
        Beyond the paper: also plan the affine term of the time-varying
        reference (linear-quadratic tracking of the error dynamics
        ``z[k+1] = A z + B u + (A mean[k] - mean[k+1])``), returned as a
        feed-forward force.  Off by default (the paper's eq. (7)).
    solver : {"auto", "axes", "direct"}
        "axes" decouples x and y (needs block-diagonal A, B, R and diagonal
        covariances), "direct" is the 4x4 NumPy recursion; "auto" picks "axes"
        when it applies.
    terminal : {"dare", "paper"}
        Terminal cost ``Pi[T-1]``: "dare" (default) the stationary solution of
        the (risk-sensitive) recursion at ``Q[T-1]``, so that the gains do not
        fade towards the end of the horizon; "paper" ``Pi[T-1] = Q[T-1]``, one
        step's weight, as in eq. (9).  Either way, past the horizon the loop
        holds the stationary gain ``K_hold_`` towards the last mean.
    phase : {"time", "hmm", "path"}
        How the plan is indexed in the loop: "time" (default, the paper's) by
        the clock; "hmm" by the phase that the task model's HMM estimates
        online (the reference must hold it: a task model's does), "path" by
        the nearest point of the mean path; see
        :mod:`assistlab.controllers.phase_plan`.
    arm_stiffness, arm_damping : float, optional
        With ``phase`` "hmm" or "path": the impedance ``K_h`` (N/m), ``B_h``
        (Ns/m) between the person's intent and the object, through which the
        phase estimator takes off the object's displacement by the robot's own
        force (:class:`~assistlab.models.phase.RobotDisplacement`).  Default
        :data:`~assistlab.models.phase.ARM_STIFFNESS`,
        :data:`~assistlab.models.phase.ARM_DAMPING` (an assumed arm); an
        operator's mouse acts through the virtual coupling, whose impedance is
        known (:func:`assistlab.trials.operator.run.arm_params`).  Unused with
        "time".
    intent : {"arm", "observer"}
        With ``phase`` "hmm" or "path": how the estimator learns what the robot's own force did.
        "arm" (default): through the assumed arm above, for a device without a force sensor;
        "observer": the estimator reads the person's intent, estimated from the measured human
        force by :class:`~assistlab.models.intent_observer.IntentObserver` (the plugin then
        :attr:`reads_human`; docs/explanation/phase.md#the-intent-observer).
    person_delay, person_feedforward : float, optional
        With ``intent = "observer"``: the person's feedback delay, s (default 0.15), and the
        share of the object's inverse dynamics they feed forward (default 0.8).

    Notes
    -----
    Every argument is stored unchanged (``None`` for a default); :meth:`plan`
    validates and resolves them (:meth:`check_params`), as scikit-learn's ``fit``.

    Attributes (after :meth:`plan`)
    -------------------------------
    K_, mean_, theta_, ff_, plant_, reference_ : see :class:`assistlab.controllers.base.Controller`
    params_ : RiccatiParams
        The parameters as resolved and validated (defaults filled in, ``R`` a 2x2 matrix).
    problem_ : RiccatiProblem
        The problem planned (plant, weights, noise, terminal cost).
    Pi_ : ndarray, shape (T, 4, 4)
        Cost-to-go matrices.
    weights_ : ndarray, shape (T, 4) or (T, 4, 4)
        The state weights Q[k] (diagonal, or full with ``full_covariance``).
    sigma_eps_ : ndarray, shape (T, 2, 2)
        The force covariance used, N^2.
    solver_ : str
        "axes" or "direct".
    risk_bound_ : float
        The admissible bound ``theta*`` that ``risk`` scaled (NaN when theta
        did not come from ``risk``).
    K_hold_ : ndarray, shape (2, 4)
        The stationary gain at the last weights, held past the horizon.
    terminal_cost_ : ndarray, shape (4, 4)
        The stationary cost-to-go at ``Q[T-1]`` (``Pi[T-1]`` with "dare").
    """

    name = "riccati"
    #: "euclidean" (eq. 5) or "mahalanobis" (eq. 6)
    distance = "mahalanobis"
    #: sign of the default theta: -1 risk-averse, +1 risk-seeking, 0 neutral
    risk_sign = 0
    default_wp = 1e-2
    default_wv = 1e-3
    #: bisected bounds by problem content, shared by the Riccati plugins and their phase tables: a
    #: bisection solves ~40 problems (~1 s at T = 12,000), and a study plans the same participant's
    #: model for (c), (d) and every repetition.  Replace it (``ContentCache(0)`` keeps nothing) to change that.
    bound_cache = ContentCache(maxsize=64)

    def __init__(self, wp: float | None = None, wv: float | None = None, R=1.0, theta: float | None = None,
                 beta=DEFAULT_BETA, full_covariance: bool = False, feedforward: bool = False,
                 solver: str = "auto", *, terminal: str = "dare", risk: float | None = None, phase: str = "time",
                 arm_stiffness: float | None = None, arm_damping: float | None = None, intent: str = "arm",
                 person_delay: float | None = None, person_feedforward: float | None = None):
        self.wp = wp
        self.wv = wv
        self.R = R
        self.theta = theta
        self.beta = beta
        self.full_covariance = full_covariance
        self.feedforward = feedforward
        self.solver = solver
        self.terminal = terminal
        self.risk = risk
        self.phase = phase
        self.arm_stiffness = arm_stiffness
        self.arm_damping = arm_damping
        self.intent = intent
        self.person_delay = person_delay
        self.person_feedforward = person_feedforward

    @property
    def reads_human(self) -> bool:
        """Whether the loop force takes the measured human force (``intent = "observer"``)."""
        return self.intent == "observer"

    def check_params(self) -> RiccatiParams:
        """The parameters, validated and resolved (:func:`assistlab.controllers.params.resolve`).

        Raises
        ------
        InputError
            One line naming the plugin and the parameter.
        """
        return resolve(self)

    def problem(self, A, B, reference, params: RiccatiParams | None = None) -> RiccatiProblem:
        """The plugin's :class:`~assistlab.controllers.problem.RiccatiProblem` on ``reference``.

        Its weights follow the plugin's distance (eq. (5) or (6)), its noise the
        reference's force covariance; ``params`` default to :meth:`check_params`.
        """
        p = self.check_params() if params is None else params
        try:
            return RiccatiProblem.from_reference(A, B, reference, wp=p.wp, wv=p.wv, R=p.R, distance=self.distance,
                                                 full_covariance=p.full_covariance, feedforward=p.feedforward,
                                                 terminal=p.terminal, solver=p.solver)
        except SolverUnavailable as exc:
            raise InputError(f"{self.name}: {exc}") from None

    def _theta(self, p: RiccatiParams, problem: RiccatiProblem) -> tuple[float, float]:
        """``(theta, bound)``: the explicit theta or the plugin default, and the bound ``risk`` scaled (else NaN)."""
        if p.theta is not None:
            return p.theta, float("nan")
        if self.risk_sign == 0:
            return 0.0, float("nan")
        if isinstance(p.beta, str):
            bound = guaranteed_theta(p.R, problem.sigma_eps)
            beta = AUTO_FRACTION * abs(bound) if np.isfinite(bound) else 0.0
            return (self.risk_sign * beta if beta else 0.0), float("nan")
        if p.beta is not None:
            return self.risk_sign * p.beta, float("nan")
        bound = riccati.admissible_theta(problem, cache=self.bound_cache)
        beta = p.risk * abs(bound) if np.isfinite(bound) else 0.0
        return (self.risk_sign * beta if beta else 0.0), bound

    @staticmethod
    def _check_plant(A, B, dt, reference):
        if reference is None:
            raise InputError("this controller needs a reference to plan")
        if not isinstance(reference, Reference):
            raise TypeError(f"reference must be a Reference, got {type(reference).__name__}")
        A = np.asarray(A, dtype=float)
        B = np.asarray(B, dtype=float)
        if A.shape != (4, 4) or B.shape != (4, 2) or not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
            raise ValueError(f"plant must be finite A (4, 4), B (4, 2); got {A.shape}, {B.shape}")
        if not np.isclose(float(dt), reference.dt, rtol=1e-9, atol=0.0):
            raise InputError(f"{reference.source}: dt={reference.dt:g} s does not match the plant's dt={float(dt):g} s")
        return A, B

    # -- the plugin interface -------------------------------------------------
    def _learned(self, params, problem, bound: float, sol) -> None:
        """The learned state of a plan on ``problem``: its parameters, weights, noise, bound and solution."""
        self._solution = sol
        self.params_ = params
        self.problem_ = problem
        self.risk_bound_ = bound
        self.weights_ = problem.Q
        self.sigma_eps_ = problem.sigma_eps
        self.solver_ = "axes" if problem.use_axes else "direct"
        self.terminal_cost_ = sol.terminal_cost

    def plan(self, A, B, dt, reference) -> RiccatiController:
        """Plan the gain schedule over the reference's horizon (T steps).

        Raises
        ------
        RiccatiBreakdown
            theta < 0 past breakdown; the message names the step and the
            admissible bound.
        InputError
            A bad parameter, a dt mismatch, or a covariance that the Mahalanobis distance cannot use.
        """
        p = self.check_params()
        A, B = self._check_plant(A, B, dt, reference)
        problem = self.problem(A, B, reference, p)
        theta, bound = self._theta(p, problem)
        try:
            sol = riccati.solve(problem, theta)
        except riccati.RiccatiBreakdown as exc:
            raise exc.with_bound(riccati.admissible_theta(problem, cache=self.bound_cache)) from None
        self._learned(p, problem, bound, sol)
        self._set_schedule(sol.K, reference.mean, theta, sol.f if p.feedforward else None, hold=sol.K_hold)
        self.phase_force_ = None
        if p.phase != "time":
            # the plan by phase and rate (cached per model) and the estimator, on the reference conditioned
            # on phase when it has one (Reference.for_phase); a run restarts it at step 0
            pref = reference.for_phase()
            tables = phase_tables.PhaseTables(self, A, B, pref, theta=theta if pref is reference else None)
            # the tables do not depend on the arm (not in their cache key): only the estimator's correction does
            estimator = phase_plan.make_estimator(p.phase, pref)
            if p.intent == "observer":
                observer = IntentObserver(A, B, ObserverParams(delay=p.person_delay, feedforward=p.person_feedforward),
                                          period=phase_plan.UPDATE_EVERY * dt)
                self.phase_force_ = phase_plan.PhaseForce(tables, estimator, pref, A, B, arm=None, observer=observer)
                self._fast_force = self.phase_force_.force_reading
            else:
                arm = RobotDisplacement(A, B, p.arm_stiffness, p.arm_damping)
                self.phase_force_ = phase_plan.PhaseForce(tables, estimator, pref, A, B, arm=arm)
                self._fast_force = self.phase_force_.force
            self._phase_ref = (pref.mean[:, :2], phase_plan.reference_dpos(pref))
        # a reused phase-aware plan restarts its PhaseForce (estimator, displacement) at each run's step 0; it is
        # one run at a time (mutable state), which is why the study's plan cache does not share phase-aware plans
        self._planned_on(A, B, dt, reference)
        return self

    def applied(self, n: int) -> dict:
        """As :meth:`Controller.applied`; by phase, also ``phase (n,)`` and ``phase_rate (n,)``."""
        if self.phase_force_ is None:
            return super().applied(n)
        return self.phase_force_.applied(n, *self._phase_ref)

    def rows_carry_law(self) -> bool:
        """As :meth:`Controller.rows_carry_law`; a law by phase is carried too (its rows follow the estimate)."""
        return self.phase != "time" or super().rows_carry_law()

    def segment(self, k0: int, n: int):
        """As :meth:`Controller.segment`; by phase, :meth:`PhaseForce.segment <assistlab.controllers.phase_plan.PhaseForce.segment>`
        (from the estimator's last update)."""
        if self.phase_force_ is None:
            return super().segment(k0, n)
        return self.phase_force_.segment(k0, n)

    @property
    def Pi_(self) -> np.ndarray:
        """Cost-to-go matrices, shape (T, 4, 4) (assembled on first access)."""
        try:
            return self._solution.Pi
        except AttributeError:
            raise AttributeError("Pi_ is set by plan()") from None

    def admissible_theta(self, A, B, dt, reference: Reference, horizon: int | None = None) -> float:
        """The most risk-averse theta that plans without breakdown (relative accuracy 1e-6).

        :func:`assistlab.controllers.riccati.admissible_theta` of :meth:`problem`.

        Parameters
        ----------
        A, B, dt : the plant
        reference : Reference
        horizon : int, optional
            Plan over the first ``horizon`` steps only (default: all T).

        Returns
        -------
        float
            ``theta*`` <= 0: every theta above it plans; ``-inf`` when the
            force variance is zero everywhere.
        """
        p = self.check_params()
        if horizon is not None:
            horizon = int(horizon)
            if not 2 <= horizon <= reference.T:
                raise InputError(f"horizon must be between 2 and {reference.T} steps, got {horizon}")
            reference = _truncate(reference, horizon)
        A, B = self._check_plant(A, B, dt, reference)
        return riccati.admissible_theta(self.problem(A, B, reference, p), cache=self.bound_cache)


def _truncate(reference: Reference, T: int) -> Reference:
    return Reference(t=reference.t[:T], dt=reference.dt, mean=reference.mean[:T], cov=reference.cov[:T],
                     force_mean=reference.force_mean[:T], force_cov=reference.force_cov[:T],
                     source=reference.source)


class LQR(RiccatiController):
    """(a) LQR with the Euclidean distance, eq. (5): ``Q = diag(1e5, 1e4)`` per axis, theta = 0."""

    name = "lqr"
    distance = "euclidean"
    risk_sign = 0
    default_wp = 1e5
    default_wv = 1e4


class RiskNeutral(RiccatiController):
    """(b) Risk-neutral with the Mahalanobis distance, eq. (6): theta = 0."""

    name = "risk-neutral"
    risk_sign = 0


class RiskAverse(RiccatiController):
    """(c) Risk-averse with the Mahalanobis distance: theta = -risk |theta*| (stiffer where disagreement is expected)."""

    name = "risk-averse"
    risk_sign = -1


class RiskSeeking(RiccatiController):
    """(d) Risk-seeking with the Mahalanobis distance: theta = +risk |theta*| (softer where disagreement is expected)."""

    name = "risk-seeking"
    risk_sign = +1


register(LQR, "a")
register(RiskNeutral, "b")
register(RiskAverse, "c")
register(RiskSeeking, "d")


def admissible_theta(A, B, dt, reference: Reference, horizon: int | None = None, **params) -> float:
    """The admissible theta bound of the risk-averse controller (c) for ``reference``.

    ``params`` configure the controller (wp, wv, R, full_covariance, ...); the
    bound of any :class:`~assistlab.controllers.problem.RiccatiProblem` is
    :func:`assistlab.controllers.riccati.admissible_theta`.
    """
    return RiskAverse(**params).admissible_theta(A, B, dt, reference, horizon)


#: the paper's four controllers, in Fig. 7 order
PAPER_SET = ("lqr", "risk-neutral", "risk-averse", "risk-seeking")


def plan_paper_set(A, B, dt, reference: Reference, params: dict[str, dict] | None = None) -> dict[str, RiccatiController]:
    """Plan (a)-(d) on one reference; ``params`` maps a name to its parameters (defaults otherwise)."""
    params = params or {}
    return {name: _registry_get(name, **params.get(name, {})).plan(A, B, dt, reference) for name in PAPER_SET}
