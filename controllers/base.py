"""The controller plugin interface, and the ``none`` controller.

A plugin is configured in ``__init__`` with its own parameters, plans a gain
schedule with :meth:`Controller.plan` (which sets the learned attributes ``K_``
and ``mean_`` and returns ``self``), and inside the 1 kHz trial loop returns the
robot force of paper eq. (7),

    u_r[k] = -K[k] (xi[k] - mean[k]),

with ``xi = [x, y, vx, vy]``.  The paper writes K with a leading minus in eq.
(8) that, combined with the minus of eq. (7), would be positive feedback; we
drop it (docs/explanation/riccati.md#the-recursion-and-our-conventions).  Past the end of the reference the plugin's
``K_hold_`` (the stationary gain at the last weights, for the Riccati plugins;
otherwise the last gain) and the last mean are held, without feed-forward.

A plan depends only on the plugin's parameters, the plant and the reference, so
one planned instance can serve many trials: :meth:`Controller.planned_for` says
whether it was planned on a given plant and reference with its current
parameters, and ``run_trial`` plans an instance only when it was not.
"""

from __future__ import annotations

import copy
import dataclasses
import inspect

import numpy as np

from assistlab.models.basics.errors import InputError
from assistlab.models.reference import Reference


@dataclasses.dataclass(frozen=True)
class TimeLaw:
    """A plan's law ``u_r[k] = -K[k] (xi[k] - mean[k]) - ff[k]`` as tables (:meth:`Controller.time_law`).

    Attributes
    ----------
    kind : str
        The loop's path: ``"diag"`` (axis-diagonal gains, no feed-forward), ``"rows"`` (any gains),
        ``"ff"`` (any gains, feed-forward up to tick ``len(K) - 2``), ``"zero"`` (no force: ``none``).
    K : ndarray, shape (nK, 8)
        ``K[k]`` row by row (N/m, Ns/m), the hold gain last: tick k reads row ``min(k, nK - 1)``.
    mean : ndarray, shape (nM, 4)
        m, m/s; tick k reads row ``min(k, nM - 1)``.
    ff : ndarray, shape (nF, 2)
        N; subtracted at ticks ``k < nK - 1`` (kind ``"ff"``).
    """

    kind: str
    K: np.ndarray
    mean: np.ndarray
    ff: np.ndarray

    def segment(self, k0: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The law's terms at ticks ``k0 .. k0 + n - 1``, read as the attributes say.

        Returns
        -------
        K : ndarray (n, 2, 4)
            Feedback gains, N/m and N s/m.
        mean : ndarray (n, 4)
            Reference, m and m/s.
        f : ndarray (n, 2)
            Feed-forward, N (zero where the law subtracts none).
        """
        k = np.arange(k0, k0 + n)
        nK = len(self.K)
        K = self.K[np.minimum(k, nK - 1)].reshape(n, 2, 4)
        mean = self.mean[np.minimum(k, len(self.mean) - 1)]
        f = np.zeros((n, 2))
        if self.kind == "ff":
            inside = k < min(nK - 1, len(self.ff))
            f[inside] = self.ff[k[inside]]
        return K, mean, f


class Controller:
    """Base class of every assistive controller plugin.

    Attributes set by :meth:`plan`
    ------------------------------
    K_ : ndarray, shape (T-1, 2, 4)
        Feedback gains, N/m and Ns/m.
    mean_ : ndarray, shape (T, 4)
        The state reference tracked, m and m/s.
    theta_ : float
        The risk-sensitivity parameter used (0 for risk-neutral plugins).
    ff_ : ndarray, shape (T-1, 2)
        Feed-forward force subtracted from eq. (7), N (zeros unless a plugin
        plans one, e.g. ``feedforward=True``).
    K_hold_ : ndarray, shape (2, 4)
        Gain held past the horizon (steps ``k >= T-1``), towards ``mean_[-1]``.
    plant_ : tuple (ndarray (4, 4), ndarray (4, 2), float)
        ``(A, B, dt)`` the plan was computed for (copies; dt in s), or None
        before a plan and for plugins that do not record it.
    reference_ : Reference or None
        The reference the plan was computed for.

    Notes
    -----
    The contract of a plugin (scikit-learn's): every ``__init__`` argument is stored,
    unchanged, as the public attribute of the same name (:meth:`get_params` reads them
    and raises AttributeError for one that is not), and is validated by :meth:`check_params`
    (called by :meth:`plan` and by the registry), not in ``__init__``; learned state ends in ``_``; and
    :meth:`plan` stores its schedule with :meth:`_set_schedule`, ends with
    ``self._planned_on(A, B, dt, reference)`` and returns ``self``.  A plan that does
    not end with :meth:`_planned_on` is never reused (:meth:`planned_for` is False).
    A loop law that keeps state (an estimator, a statistic) starts its run again when it is
    called at tick 0 after other ticks: a trial starts at tick 0, and the device bridge calls
    tick 0 again when a device's trial starts after it answered the device's waiting states.
    """

    #: registry name, e.g. ``"risk-averse"``
    name = "base"
    #: whether the plugin needs a Reference to plan
    needs_reference = True
    #: whether the loop's law reads the measured human force: ``(k, x, y, vx, vy, hx, hy)``
    reads_human = False

    #: the plan's phase-aware law (:class:`~assistlab.controllers.phase_plan.PhaseForce`); None for a law by time
    phase_force_ = None
    #: what the plan was computed for; set by :meth:`_planned_on` at the end of a plugin's plan
    plant_ = None
    reference_ = None
    #: the parameters (:meth:`get_params`) at that plan
    _planned_params = None

    def plan(self, A: np.ndarray, B: np.ndarray, dt: float, reference: Reference | None) -> Controller:
        """Compute the gain schedule for plant ``(A (4,4), B (4,2))`` sampled at ``dt`` s.

        A plugin's ``plan`` ends with :meth:`_planned_on` so that
        :meth:`planned_for` can tell the plan may be reused; one that does not is
        planned again for every trial.
        """
        raise NotImplementedError

    def check_params(self):
        """Validate the parameters; raise a one-line InputError for a bad one.

        Plugins store their ``__init__`` arguments unchanged and validate them
        where they are used, in :meth:`plan` (as scikit-learn validates in
        ``fit``); :func:`assistlab.controllers.registry.get` calls this too, so
        that a bad value in a command line or a study file fails before anything
        runs.  The base class accepts everything; the Riccati plugins return their
        resolved parameters.
        """
        return None

    def get_params(self) -> dict:
        """The plugin's parameters: the ``__init__`` arguments, read from the attributes of the same name.

        Raises
        ------
        AttributeError
            An ``__init__`` argument is not stored under its own name (as scikit-learn's
            ``get_params``): :meth:`planned_for` could not see it change.
        """
        names = [p.name for p in inspect.signature(type(self).__init__).parameters.values()
                 if p.name != "self" and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
        params = {}
        for name in names:
            try:
                params[name] = getattr(self, name)
            except AttributeError:
                raise AttributeError(f"controller plugin '{self.name}' ({type(self).__name__}): the __init__ argument "
                                     f"'{name}' is not stored as the attribute self.{name}") from None
        return params

    def json_params(self) -> dict:
        """:meth:`get_params` as JSON-ready values (what a trial's ``info`` records): arrays as lists,
        NumPy scalars as Python numbers, anything else not JSON-native as its ``repr``."""
        def ready(v):
            if isinstance(v, np.ndarray):
                return v.tolist()
            if isinstance(v, np.generic):
                return v.item()
            if v is None or isinstance(v, (bool, int, float, str)):
                return v
            if isinstance(v, (list, tuple)):
                return [ready(x) for x in v]
            if isinstance(v, dict):
                return {str(k): ready(x) for k, x in v.items()}
            return repr(v)
        return {k: ready(v) for k, v in self.get_params().items()}

    def planned_for(self, A: np.ndarray, B: np.ndarray, dt: float, reference: Reference | None) -> bool:
        """Whether the current plan was computed for this plant and reference with the current parameters.

        True when ``A`` (4, 4), ``B`` (4, 2) and ``dt`` (s) equal the ones of the
        last :meth:`plan` exactly, ``reference`` is the same object (a Reference
        is not changed in place once built) or holds equal arrays, and no
        parameter (:meth:`get_params`) changed since; then
        planning again would give the same schedule, bit for bit.  False before
        any plan and for a plugin whose ``plan`` does not record the plant.
        """
        if self.plant_ is None:
            return False
        A0, B0, dt0 = self.plant_
        return (float(dt) == dt0 and _same(np.asarray(A, dtype=float), A0) and _same(np.asarray(B, dtype=float), B0)
                and _same(reference, self.reference_) and _same(self.get_params(), self._planned_params))

    def _planned_on(self, A, B, dt, reference) -> None:
        """Record what the plan just stored was computed for (the end of a plugin's :meth:`plan`)."""
        self.plant_ = (np.array(A, dtype=float), np.array(B, dtype=float), float(dt))
        self.reference_ = reference
        self._planned_params = copy.deepcopy(self.get_params())

    # -- used by the trial loop -------------------------------------------------
    def _set_schedule(self, K: np.ndarray, mean: np.ndarray, theta: float,
                      feedforward: np.ndarray | None = None, hold: np.ndarray | None = None) -> None:
        """Store the plan; the 1 kHz loop's flat lists are built at the first :meth:`force`.

        ``feedforward`` (shape (T-1, 2), N), when given, is subtracted from the
        eq. (7) force: ``u_r[k] = -K[k] (xi[k] - mean[k]) - feedforward[k]``
        (zero past the horizon).  ``ff_`` holds the feed-forward (zeros when
        there is none).  ``hold`` (shape (2, 4)) is the gain past the horizon
        (default: the last gain).

        Nothing is converted here: :meth:`plan` also serves ``gains``, the
        figures and the report, which never call :meth:`force`, and turning a
        20 000-step plan into Python lists costs about 2-3 ms (some 15 % of a
        plan).  :meth:`loop_force` (called by the first :meth:`force`) does it.
        """
        K = np.ascontiguousarray(K, dtype=float)
        mean = np.ascontiguousarray(mean, dtype=float)
        if K.ndim != 3 or K.shape[1:] != (2, 4) or mean.ndim != 2 or mean.shape[1] != 4:
            raise ValueError(f"bad schedule shapes K {K.shape}, mean {mean.shape}")
        if not (np.all(np.isfinite(K)) and np.all(np.isfinite(mean))):
            raise InputError(f"{self.name}: the gain schedule contains NaN or inf")
        if feedforward is None:
            ff = np.zeros((K.shape[0], 2))
        else:
            ff = np.ascontiguousarray(feedforward, dtype=float)
            if ff.shape != (K.shape[0], 2) or not np.all(np.isfinite(ff)):
                raise ValueError(f"bad feed-forward shape {ff.shape} or values")
        if hold is None:
            hold = K[-1] if K.shape[0] else np.zeros((2, 4))
        hold = np.asarray(hold, dtype=float)
        if hold.shape != (2, 4) or not np.all(np.isfinite(hold)):
            raise ValueError(f"bad hold gain shape {hold.shape} or values")
        # a new schedule is planned for nothing until the plugin's plan records it (_planned_on):
        # a plan that fails after this point must not pass for the previous one
        self.plant_ = self.reference_ = self._planned_params = None
        self.K_ = K
        self.K_hold_ = hold
        self.mean_ = mean
        self.theta_ = float(theta)
        self.ff_ = ff
        self._has_ff = feedforward is not None
        # never serve the previous plan's lists: drop the rebinding and every list (a
        # fast path held from before fails loudly until loop_force builds the new ones)
        self.__dict__.pop("force", None)
        self._fast_force = None
        self._K_cols = self._mean_cols = self._ff_cols = None
        self._kx = self._ky = self._kvx = self._kvy = None
        self._mx = self._my = self._mvx = self._mvy = None

    #: the fast force path of the current plan, once :meth:`loop_force` has built it
    _fast_force = None
    #: whether the stored schedule has a feed-forward; None until :meth:`_set_schedule`
    _has_ff = None

    def loop_force(self):
        """The force callable for the 1 kHz loop: builds its flat lists now if not yet built.

        Python floats are several times faster to index than NumPy scalars,
        and the loop does eight multiply-adds per step.  Three paths, which
        return the same force:

        * axis-diagonal gains (x error drives only the x force, as with
          diagonal covariances) and no feed-forward: :meth:`_force_diag`, four
          flat lists, half the multiply-adds;
        * otherwise :meth:`_force_rows`, the eight entries of K[k] from eight flat lists, or
          :meth:`_force_ff` with the feed-forward.

        Unless a subclass overrides :meth:`force`, the instance's ``force`` is
        rebound to the path, so that the loop calls it directly.  A loop that
        fetched ``ctrl.force`` before its first call keeps the lazy
        :meth:`force`, which costs one extra call per step: fetch
        ``ctrl.loop_force()`` instead.

        Returns
        -------
        callable
            ``(k, x, y, vx, vy) -> (fx, fy)``, N.
        """
        fast = self._fast_force
        if fast is not None:
            return fast
        if self._has_ff is None:            # no schedule stored by _set_schedule
            if type(self).force is not Controller.force:
                return self.force           # a plugin with its own force law (e.g. NoAssist)
            raise RuntimeError(f"{self.name}: force() needs the gain schedule set by plan()")
        # the hold gain is the last row of the lists: index T-1 and beyond
        K, mean, ff = np.concatenate([self.K_, self.K_hold_[None]]), self.mean_, self.ff_
        path = _path(K, self._has_ff)
        if path == "diag":
            self._kx, self._ky, self._kvx, self._kvy = (K[:, 0, 0].tolist(), K[:, 1, 1].tolist(),
                                                        K[:, 0, 2].tolist(), K[:, 1, 3].tolist())
            self._mx, self._my, self._mvx, self._mvy = mean.T.tolist()
            self._nK = K.shape[0]
            self._nM = mean.shape[0]
            fast = self._force_diag
        else:
            # flat lists per entry, not lists of rows: one list object per step would be
            # tracked by the cyclic garbage collector and trigger collections in the loop
            self._K_cols = tuple(K.reshape(K.shape[0], 8).T.tolist())
            self._mean_cols = tuple(mean.T.tolist())
            self._nK = K.shape[0]
            self._nM = mean.shape[0]
            if path == "ff":
                self._ff_cols = tuple(ff.T.tolist())
                fast = self._force_ff
            else:
                fast = self._force_rows
        self._fast_force = fast
        if type(self).force is Controller.force:
            self.force = fast
        return fast

    def law_is_stateless(self) -> bool:
        """Whether :meth:`loop_force` is a function of ``(k, state)`` only (it has a :meth:`time_law`).

        True for the time-indexed eq. (7) paths of a stored schedule and for no
        force: a caller may answer several trials with one plan.  False for a law
        with state between steps (a phase estimate, a third-party plugin's own).
        """
        return self.time_law() is not None

    def rows_carry_law(self) -> bool:
        """Whether :meth:`segment`'s rows (gains, reference, feed-forward) carry the loop's law; planned or not.

        The device bridge's table mode sends them.  True for state feedback (by default,
        a law that does not read the human force); a plugin whose plan moves with the
        measured force says so and gives its rows in :meth:`segment` (adaptive-risk, a phase
        read from the intent observer).  A force proportional to the human force (the power
        assist) is not carried.
        """
        return not self.reads_human

    def segment(self, k0: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The plan the 1 kHz law applies at ticks ``k0 .. k0 + n - 1``: ``K (n, 2, 4)``, ``mean (n, 4)``, ``f (n, 2)``.

        A law by the tick alone gives its :meth:`time_law`'s rows (``K_hold_`` past the
        horizon, the reference held at its last row, no feed-forward past its end); a plan
        that moves while the trial runs (a phase estimate, adaptive-risk) gives its own.
        """
        law = self.time_law()
        if law is None:
            raise NotImplementedError(f"{self.name}: its law has state or reads the human force, and it gives no "
                                      "rows of its own (rows_carry_law() is False)")
        return law.segment(k0, n)

    def time_law(self) -> TimeLaw | None:
        """The plan's 1 kHz law as tables indexed by the tick alone, for a batch of trials; None for a law with state.

        A law of this plan is a function of ``(k, xi[k])`` only (the time-indexed plans, ``none``):
        :class:`assistlab.controllers.batch.TimeLaws` evaluates it for many trials at once, with the
        arithmetic of :meth:`loop_force`'s path, so each trial's force is the one its own call returns.
        A phase-aware plan (its estimator's state), a law that reads the human force or a plugin with
        its own :meth:`force` has none.
        """
        if self.reads_human:
            return None
        if type(self).force is NoAssist.force:
            return TimeLaw("zero", np.zeros((1, 8)), np.zeros((1, 4)), np.zeros((1, 2)))
        fast = self._fast_force
        own = fast is not None and fast not in (self._force_diag, self._force_rows, self._force_ff)
        if own or self._has_ff is None or type(self).force is not Controller.force:
            return None      # a law of its own (a phase-aware plan's PhaseForce), or no schedule
        K = np.concatenate([self.K_, self.K_hold_[None]])
        kind = _path(K, self._has_ff)      # the path loop_force takes, without its lists
        K = K.reshape(-1, 8)
        mean = self.mean_ if self.mean_.shape[0] else np.zeros((1, 4))
        ff = self.ff_ if self.ff_.shape[0] else np.zeros((1, 2))
        return TimeLaw(kind, K, mean, ff)

    def gain_at(self, k: int) -> np.ndarray:
        """Gain applied at step ``k``, shape (2, 4) (``K_hold_`` past the horizon)."""
        return self.K_[k] if k < self.K_.shape[0] else self.K_hold_

    def applied(self, n: int) -> dict:
        """What the loop applied over steps ``0..n-1``, for the trial log.

        Returns
        -------
        dict
            ``ref_mean (n, 4)`` and ``gains (n, 2, 4)``; empty for a plugin
            without a schedule (``none``).  Phase-aware plugins add
            ``phase (n,)`` and ``phase_rate (n,)``.
        """
        if not self.K_.shape[0]:
            return {}
        steps = np.arange(n)
        hold = getattr(self, "K_hold_", None)    # a plugin that sets K_ itself may have none
        K = np.concatenate([self.K_, (self.K_[-1] if hold is None else hold)[None]])
        return {"ref_mean": self.mean_[np.minimum(steps, self.mean_.shape[0] - 1)],
                "gains": K[np.minimum(steps, K.shape[0] - 1)]}

    def mean_at(self, k: int) -> np.ndarray:
        """Reference state at step ``k``, shape (4,)."""
        return self.mean_[min(k, self.mean_.shape[0] - 1)]

    def force(self, k: int, x: float, y: float, vx: float, vy: float) -> tuple[float, float]:
        """Robot force ``u_r[k] = -K[k] (xi[k] - mean[k])`` in N (eq. 7), minus ``ff_[k]`` if planned.

        ``xi = (x, y, vx, vy)`` in m and m/s.  The first call after :meth:`plan`
        builds the loop's lists (:meth:`loop_force`) and rebinds ``force`` on
        the instance to the fast path; every call returns the same values.
        """
        return (self._fast_force or self.loop_force())(k, x, y, vx, vy)

    def _force_rows(self, k: int, x: float, y: float, vx: float, vy: float) -> tuple[float, float]:
        """:meth:`force` for any gains, from the eight entries of K[k]."""
        kk = k if k < self._nK else self._nK - 1
        km = k if k < self._nM else self._nM - 1
        g0, g1, g2, g3, g4, g5, g6, g7 = self._K_cols
        mx, my, mvx, mvy = self._mean_cols
        ex = x - mx[km]
        ey = y - my[km]
        evx = vx - mvx[km]
        evy = vy - mvy[km]
        return (-(g0[kk] * ex + g1[kk] * ey + g2[kk] * evx + g3[kk] * evy),
                -(g4[kk] * ex + g5[kk] * ey + g6[kk] * evx + g7[kk] * evy))

    def _force_diag(self, k: int, x: float, y: float, vx: float, vy: float) -> tuple[float, float]:
        """:meth:`force` for axis-diagonal gains (same result, fewer operations)."""
        kk = k if k < self._nK else self._nK - 1
        km = k if k < self._nM else self._nM - 1
        return (-(self._kx[kk] * (x - self._mx[km]) + self._kvx[kk] * (vx - self._mvx[km])),
                -(self._ky[kk] * (y - self._my[km]) + self._kvy[kk] * (vy - self._mvy[km])))

    def _force_ff(self, k: int, x: float, y: float, vx: float, vy: float) -> tuple[float, float]:
        """Robot force with feed-forward, ``-K[k] (xi[k] - mean[k]) - ff[k]`` in N (none past the plan)."""
        fx, fy = self._force_rows(k, x, y, vx, vy)
        if k < self._nK - 1:
            return fx - self._ff_cols[0][k], fy - self._ff_cols[1][k]
        return fx, fy


def _path(K: np.ndarray, has_ff: bool) -> str:
    """The loop's force path for gains ``K (nK, 2, 4)`` (hold included): ``diag``, ``rows`` or ``ff``."""
    if has_ff:
        return "ff"
    diagonal = not (np.any(K[:, 0, 1]) or np.any(K[:, 0, 3]) or np.any(K[:, 1, 0]) or np.any(K[:, 1, 2]))
    return "diag" if diagonal and K.shape[0] > 0 else "rows"


class NoAssist(Controller):
    """``none``: the robot applies no force (unassisted runs, paper Sec. IV)."""

    name = "none"
    needs_reference = False

    def plan(self, A, B, dt, reference=None) -> NoAssist:
        self.K_ = np.zeros((0, 2, 4))
        self.mean_ = np.zeros((0, 4))
        self.ff_ = np.zeros((0, 2))
        self.K_hold_ = np.zeros((2, 4))
        self.theta_ = 0.0
        self._planned_on(A, B, dt, reference)
        return self

    def force(self, k, x, y, vx, vy):
        return (0.0, 0.0)



def _same(a, b) -> bool:
    """Equal values: arrays element by element (and shape), dataclasses (a Reference, its phase model) field by
    field, dicts key by key, anything else by ``==``; the same object is always equal."""
    if a is b:
        return True
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.shape == b.shape
                and np.array_equal(a, b))
    if type(a) is not type(b):
        return False
    if dataclasses.is_dataclass(a):
        return all(_same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return bool(a == b)
