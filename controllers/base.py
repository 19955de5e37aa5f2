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
    """

    #: registry name, e.g. ``"risk-averse"``
    name = "base"
    #: whether the plugin needs a Reference to plan
    needs_reference = True

    def plan(self, A: np.ndarray, B: np.ndarray, dt: float, reference: Reference | None) -> "Controller":
        """Compute the gain schedule for plant ``(A (4,4), B (4,2))`` sampled at ``dt`` s."""
        raise NotImplementedError

    # -- used by the trial loop -------------------------------------------------
    def _set_schedule(self, K: np.ndarray, mean: np.ndarray, theta: float) -> None:
        """Store the plan, and flat Python lists of it for the 1 kHz loop.

        Python floats are several times faster to index than NumPy scalars,
        and the loop does eight multiply-adds per step.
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
        self._K_rows = K.reshape(K.shape[0], 8).tolist()
        self._mean_rows = mean.tolist()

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


class NoAssist(Controller):
    """``none``: the robot applies no force (unassisted runs, paper Sec. IV)."""

    name = "none"
    needs_reference = False

    def plan(self, A, B, dt, reference=None) -> "NoAssist":
        self.K_ = np.zeros((0, 2, 4))
        self.mean_ = np.zeros((0, 4))
        self.theta_ = 0.0
        return self

    def force(self, k, x, y, vx, vy):
        return (0.0, 0.0)
