"""The controller plugin interface, and the ``none`` controller.

A plugin is configured in ``__init__`` with its own parameters, plans a gain
schedule with :meth:`Controller.plan` (which sets the learned attributes ``K_``
and ``mean_`` and returns ``self``), and inside the 1 kHz trial loop returns the
robot force of paper eq. (7),

    u_r[k] = -K[k] (xi[k] - mean[k]),

with ``xi = [x, y, vx, vy]``.  The paper writes K with a leading minus in eq.
(8) that, combined with the minus of eq. (7), would be positive feedback; we
drop it (DESIGN.md sec. 2).  Past the end of the reference the last gain and the
last mean are held.
"""

from __future__ import annotations

import numpy as np

from models.errors import InputError
from models.reference import Reference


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
    """

    #: registry name, e.g. ``"risk-averse"``
    name = "base"
    #: whether the plugin needs a Reference to plan
    needs_reference = True

    def plan(self, A: np.ndarray, B: np.ndarray, dt: float, reference: Reference | None) -> "Controller":
        """Compute the gain schedule for plant ``(A (4,4), B (4,2))`` sampled at ``dt`` s."""
        raise NotImplementedError

    # -- used by the trial loop -------------------------------------------------
    def _set_schedule(self, K: np.ndarray, mean: np.ndarray, theta: float,
                      feedforward: np.ndarray | None = None) -> None:
        """Store the plan, and flat Python lists of it for the 1 kHz loop.

        Python floats are several times faster to index than NumPy scalars,
        and the loop does eight multiply-adds per step.

        ``feedforward`` (shape (T-1, 2), N), when given, is subtracted from the
        eq. (7) force: ``u_r[k] = -K[k] (xi[k] - mean[k]) - feedforward[k]``
        (zero past the horizon).  The instance's ``force`` is then rebound to
        :meth:`_force_ff`, so that the default eq. (7) path pays nothing for it.
        ``ff_`` holds the feed-forward (zeros when there is none).

        When every K[k] is axis-diagonal (x error drives only the x force, as
        with diagonal covariances) and there is no feed-forward, ``force`` is
        rebound to :meth:`_force_diag`, which reads four flat lists: half the
        multiply-adds per step, and storing a 20 000-step plan costs ~2 ms
        instead of the ~10 ms of 20 000 row lists.  All three paths return the
        same force.
        """
        K = np.ascontiguousarray(K, dtype=float)
        mean = np.ascontiguousarray(mean, dtype=float)
        if K.ndim != 3 or K.shape[1:] != (2, 4) or mean.ndim != 2 or mean.shape[1] != 4:
            raise ValueError(f"bad schedule shapes K {K.shape}, mean {mean.shape}")
        if not (np.all(np.isfinite(K)) and np.all(np.isfinite(mean))):
            raise InputError(f"{self.name}: the gain schedule contains NaN or inf")
        self.K_ = K
        self.mean_ = mean
        self.theta_ = float(theta)
        self.__dict__.pop("force", None)
        diagonal = not np.any(K[:, 0, 1]) and not np.any(K[:, 0, 3]) and not np.any(K[:, 1, 0]) \
            and not np.any(K[:, 1, 2])
        if feedforward is None and diagonal and K.shape[0] > 0:
            self._kx, self._ky, self._kvx, self._kvy = (K[:, 0, 0].tolist(), K[:, 1, 1].tolist(),
                                                        K[:, 0, 2].tolist(), K[:, 1, 3].tolist())
            self._mx, self._my, self._mvx, self._mvy = mean.T.tolist()
            self._nK = K.shape[0]
            self._nM = mean.shape[0]
            self.force = self._force_diag
            self._K_rows = self._mean_rows = None  # a stale bound Controller.force fails loudly
        else:
            self._K_rows = K.reshape(K.shape[0], 8).tolist()
            self._mean_rows = mean.tolist()
            self._kx = self._ky = self._kvx = self._kvy = None
        if feedforward is None:
            self.ff_ = np.zeros((K.shape[0], 2))
        else:
            ff = np.ascontiguousarray(feedforward, dtype=float)
            if ff.shape != (K.shape[0], 2) or not np.all(np.isfinite(ff)):
                raise ValueError(f"bad feed-forward shape {ff.shape} or values")
            self.ff_ = ff
            self._ff_rows = ff.tolist()
            self.force = self._force_ff

    def gain_at(self, k: int) -> np.ndarray:
        """Gain applied at step ``k``, shape (2, 4)."""
        return self.K_[min(k, self.K_.shape[0] - 1)]

    def mean_at(self, k: int) -> np.ndarray:
        """Reference state at step ``k``, shape (4,)."""
        return self.mean_[min(k, self.mean_.shape[0] - 1)]

    def force(self, k: int, x: float, y: float, vx: float, vy: float) -> tuple[float, float]:
        """Robot force ``u_r[k] = -K[k] (xi[k] - mean[k])`` in N (eq. 7)."""
        rows = self._K_rows
        g = rows[k] if k < len(rows) else rows[-1]
        means = self._mean_rows
        m = means[k] if k < len(means) else means[-1]
        ex = x - m[0]
        ey = y - m[1]
        evx = vx - m[2]
        evy = vy - m[3]
        return (-(g[0] * ex + g[1] * ey + g[2] * evx + g[3] * evy),
                -(g[4] * ex + g[5] * ey + g[6] * evx + g[7] * evy))


    def _force_diag(self, k: int, x: float, y: float, vx: float, vy: float) -> tuple[float, float]:
        """:meth:`force` for axis-diagonal gains (same result, fewer operations)."""
        kk = k if k < self._nK else self._nK - 1
        km = k if k < self._nM else self._nM - 1
        return (-(self._kx[kk] * (x - self._mx[km]) + self._kvx[kk] * (vx - self._mvx[km])),
                -(self._ky[kk] * (y - self._my[km]) + self._kvy[kk] * (vy - self._mvy[km])))

    def _force_ff(self, k: int, x: float, y: float, vx: float, vy: float) -> tuple[float, float]:
        """Robot force with feed-forward, ``-K[k] (xi[k] - mean[k]) - ff[k]`` in N."""
        rows = self._K_rows
        if k < len(rows):
            g = rows[k]
            fx, fy = self._ff_rows[k]
        else:
            g = rows[-1]
            fx = fy = 0.0
        means = self._mean_rows
        m = means[k] if k < len(means) else means[-1]
        ex = x - m[0]
        ey = y - m[1]
        evx = vx - m[2]
        evy = vy - m[3]
        return (-(g[0] * ex + g[1] * ey + g[2] * evx + g[3] * evy) - fx,
                -(g[4] * ex + g[5] * ey + g[6] * evx + g[7] * evy) - fy)


class NoAssist(Controller):
    """``none``: the robot applies no force (unassisted runs, paper Sec. IV)."""

    name = "none"
    needs_reference = False

    def plan(self, A, B, dt, reference=None) -> "NoAssist":
        self.K_ = np.zeros((0, 2, 4))
        self.mean_ = np.zeros((0, 4))
        self.ff_ = np.zeros((0, 2))
        self.theta_ = 0.0
        return self

    def force(self, k, x, y, vx, vy):
        return (0.0, 0.0)
