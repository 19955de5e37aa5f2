"""The Reference: mean and covariance of the desired state and force over time.

This is the one object that passes from ``models`` (or any other predictor) to
``controllers``.  Shapes, with ``T`` control steps of ``dt`` seconds:

=============  ===========  ==================================================
``t``          (T,)         time since trial start, s, uniformly spaced by dt
``dt``         float        control period, s
``mean``       (T, 4)       predicted state mean  [x, y, vx, vy]  (m, m/s)
``cov``        (T, 4, 4)    predicted state covariance  (m^2, m^2/s, m^2/s^2)
``force_mean`` (T, 2)       predicted total force mean  [ux, uy]  (N)
``force_cov``  (T, 2, 2)    predicted total force covariance, Sigma_eps (N^2)
=============  ===========  ==================================================

Optional, for phase-aware assistance (docs/explanation/phase.md): ``t`` is then
the phase ``tau`` (nominal time), and

=================  ===========  ==============================================
``dpos``           (T, 2)       ``d mean_pos / d tau`` (m per s of phase); the
                                velocity reference at rate r is ``dpos * r``
``phase_model``    PhaseModel   the task model's HMM (:mod:`assistlab.models.phase`),
                                for ``phase = "hmm"``; in files ``phase_*`` keys
``by_phase``       Reference    the same moments conditioned on phase instead of
                                time (GMR on phase-aligned demonstrations,
                                :mod:`assistlab.models.task_model`): velocities
                                per s of phase (the rate-1 values), ``dpos`` its
                                velocity mean; in files ``by_phase_*`` keys
=================  ===========  ==============================================

:meth:`Reference.for_phase` is what phase-aware plugins plan on: ``by_phase``
when present (with this reference's ``phase_model``), else this reference
itself (a file written before ``by_phase``: the time-conditioned moments).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path

import numpy as np

from assistlab.models.basics.errors import InputError
from assistlab.models.basics.fileio import atomic_savez, load_npz
from assistlab.models.basics.numeric import real_array
from assistlab.models.phase import PhaseModel
from assistlab.models.plant import FORCE_BOUND, SPEED_MAX, position_range

_KEYS = ("t", "dt", "mean", "cov", "force_mean", "force_cov")
_BY_PHASE = ("mean", "cov", "force_mean", "force_cov")
_ARRAYS = ("t", "mean", "cov", "force_mean", "force_cov", "dpos")


@dataclass(frozen=True)
class Reference:
    """Predicted desired state and force distributions at every control step.

    Construct it directly or with :meth:`load`; it validates itself on
    construction, so a Reference that exists is well formed.  Its arrays are
    read-only (views of the ones given): to change one, build a new Reference
    (``dataclasses.replace(ref, mean=...)``).
    """

    t: np.ndarray
    dt: float
    mean: np.ndarray
    cov: np.ndarray
    force_mean: np.ndarray
    force_cov: np.ndarray
    source: str = "reference"
    dpos: np.ndarray | None = None
    phase_model: PhaseModel | None = None
    by_phase: Reference | None = None

    def __post_init__(self):
        for key in ("t", "mean", "cov", "force_mean", "force_cov"):
            object.__setattr__(self, key, _float_array(getattr(self, key), self.source, key))
        dt = _float_array(self.dt, self.source, "dt")
        if dt.size != 1:
            raise InputError(f"{self.source}: dt must be a scalar, got shape {dt.shape}")
        object.__setattr__(self, "dt", float(dt.reshape(())))
        if self.dpos is not None:
            object.__setattr__(self, "dpos", _float_array(self.dpos, self.source, "dpos"))
        self.validate()
        self._freeze()

    def _freeze(self) -> None:
        """Make the arrays read-only views: a Reference is not changed in place once built, which
        :meth:`~assistlab.controllers.base.Controller.planned_for` relies on (the same object is the
        same problem).  Views, so the caller's own arrays stay writeable (and are not copied)."""
        for key in _ARRAYS:
            arr = getattr(self, key)
            if arr is not None and arr.flags.writeable:
                arr = arr.view()
                arr.flags.writeable = False
                object.__setattr__(self, key, arr)

    def __setstate__(self, state: dict) -> None:
        # unpickled arrays (a study worker's copy) come back writeable: freeze them again
        self.__dict__.update(state)
        self._freeze()

    @property
    def T(self) -> int:
        """Number of control steps."""
        return self.t.shape[0]

    def validate(self, psd_tol: float = 1e-9) -> None:
        """Check shapes, finiteness, time spacing, and symmetric PSD covariances.

        Raises
        ------
        InputError
            One line naming the source and the first field that is wrong.
        """
        src = self.source
        T = self.t.shape[0] if self.t.ndim == 1 else -1
        if T < 2:
            raise InputError(f"{src}: t must be a 1-D array of at least 2 samples, got shape {self.t.shape}")
        expected = {"mean": (T, 4), "cov": (T, 4, 4), "force_mean": (T, 2), "force_cov": (T, 2, 2)}
        for key, shape in expected.items():
            if getattr(self, key).shape != shape:
                raise InputError(f"{src}: {key} has shape {getattr(self, key).shape}, expected {shape}")
        if self.dpos is not None and self.dpos.shape != (T, 2):
            raise InputError(f"{src}: dpos has shape {self.dpos.shape}, expected {(T, 2)}")
        if self.by_phase is not None:
            if not isinstance(self.by_phase, Reference) or self.by_phase.T != T or self.by_phase.dt != self.dt:
                raise InputError(f"{src}: by_phase must be a Reference on the same {T} steps of dt={self.dt:g} s")
        for key in ("t", "mean", "cov", "force_mean", "force_cov") + (("dpos",) if self.dpos is not None else ()):
            if not np.all(np.isfinite(getattr(self, key))):
                raise InputError(f"{src}: {key} contains NaN or inf")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise InputError(f"{src}: dt must be a positive number, got {self.dt}")
        if not np.allclose(np.diff(self.t), self.dt, rtol=1e-6, atol=1e-12):
            raise InputError(f"{src}: t is not uniformly spaced by dt={self.dt}")
        for key in ("cov", "force_cov"):
            c = getattr(self, key)
            scale = np.maximum(np.abs(c).max(axis=(1, 2)), 1e-300)
            asym = np.abs(c - np.swapaxes(c, 1, 2)).max(axis=(1, 2)) / scale
            if np.any(asym > 1e-8):
                k = int(np.argmax(asym))
                raise InputError(f"{src}: {key}[{k}] is not symmetric")
            lam_min = np.linalg.eigvalsh(c)[:, 0]
            if np.any(lam_min < -psd_tol * scale):
                k = int(np.argmin(lam_min / scale))
                raise InputError(f"{src}: {key}[{k}] is not positive semi-definite (eigenvalue {lam_min[k]:.3g})")

    def check_ranges(self) -> None:
        """Check that every moment is within what the plant can physically be (:mod:`assistlab.models.plant`).

        Positions in the workspace widened by ``POS_MARGIN``, velocities (and ``dpos``) within
        ``SPEED_MAX``, total forces within ``FORCE_BOUND``, and no standard deviation wider than
        its quantity's whole range.  :meth:`load` checks every file it reads (a file is what a
        user gives); a Reference built in memory (a synthetic one for the controllers' checks)
        is only checked by :meth:`validate`.

        Raises
        ------
        InputError
            One line naming the first number out of its range and the range.
        """
        src = self.source
        (x0, x1), (y0, y1) = position_range()
        lo = np.array([x0, y0, -SPEED_MAX, -SPEED_MAX])
        hi = np.array([x1, y1, SPEED_MAX, SPEED_MAX])
        units = ("m", "m", "m/s", "m/s")
        names = ("x", "y", "vx", "vy")
        bad = (self.mean < lo) | (self.mean > hi)
        if bad.any():
            k, i = (int(v) for v in np.argwhere(bad)[0])
            raise InputError(f"{src}: mean[{k}] {names[i]} = {self.mean[k, i]:.4g} {units[i]} is outside "
                             f"{lo[i]:g}..{hi[i]:g} {units[i]} (the workspace, the speeds a person reaches)")
        if self.dpos is not None and np.any(np.abs(self.dpos) > SPEED_MAX):
            k = int(np.argwhere(np.abs(self.dpos) > SPEED_MAX)[0][0])
            raise InputError(f"{src}: dpos[{k}] is beyond {SPEED_MAX:g} m/s")
        if np.any(np.abs(self.force_mean) > FORCE_BOUND):
            k = int(np.argwhere(np.abs(self.force_mean) > FORCE_BOUND)[0][0])
            raise InputError(f"{src}: force_mean[{k}] is beyond {FORCE_BOUND:g} N")
        span = np.array([x1 - x0, y1 - y0, 2 * SPEED_MAX, 2 * SPEED_MAX])
        var = np.diagonal(self.cov, axis1=1, axis2=2)
        wide = var > span**2
        if wide.any():
            k, i = (int(v) for v in np.argwhere(wide)[0])
            raise InputError(f"{src}: cov[{k}] variance of {names[i]} = {var[k, i]:.4g} {units[i]}^2: a standard "
                             f"deviation wider than its range ({span[i]:g} {units[i]})")
        fvar = np.diagonal(self.force_cov, axis1=1, axis2=2)
        if np.any(fvar > (2 * FORCE_BOUND) ** 2):
            k = int(np.argwhere(fvar > (2 * FORCE_BOUND) ** 2)[0][0])
            raise InputError(f"{src}: force_cov[{k}]: a standard deviation wider than {2 * FORCE_BOUND:g} N")

    def save(self, path) -> None:
        """Write ``reference.npz`` atomically (keys as in the class docstring)."""
        extra = {} if self.dpos is None else {"dpos": self.dpos}
        if self.phase_model is not None:
            extra.update(self.phase_model.arrays())
        if self.by_phase is not None:
            extra.update({"by_phase_" + k: getattr(self.by_phase, k) for k in _BY_PHASE})
        atomic_savez(path, t=self.t, dt=np.float64(self.dt), mean=self.mean, cov=self.cov,
                     force_mean=self.force_mean, force_cov=self.force_cov, **extra)

    @classmethod
    def load(cls, path) -> Reference:
        """Read and validate a ``reference.npz``, its numbers within their physical ranges (:meth:`check_ranges`);
        bad files raise :class:`InputError`."""
        data = load_npz(path, required=_KEYS)
        try:
            phase_model = PhaseModel.from_arrays(data)
        except InputError as exc:        # before ValueError, which InputError is
            raise InputError(f"{path}: {exc}") from None
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{path}: the phase_* fields are incomplete or malformed") from None
        by_phase = None
        present = [k for k in _BY_PHASE if "by_phase_" + k in data]
        if present:
            if len(present) < len(_BY_PHASE):
                missing = ", ".join("by_phase_" + k for k in _BY_PHASE if k not in present)
                raise InputError(f"{path}: {missing} missing (the by_phase_* fields come together)")
            mean = _float_array(data["by_phase_mean"], str(path), "by_phase_mean")
            if mean.ndim != 2 or mean.shape[1] != 4:
                raise InputError(f"{path}: by_phase_mean has shape {mean.shape}, expected (T, 4)")
            by_phase = cls(t=data["t"], dt=data["dt"], mean=mean, cov=data["by_phase_cov"],
                           force_mean=data["by_phase_force_mean"], force_cov=data["by_phase_force_cov"],
                           source=f"{Path(path)} (by_phase)", dpos=mean[:, 2:])
        ref = cls(t=data["t"], dt=data["dt"], mean=data["mean"], cov=data["cov"],
                  force_mean=data["force_mean"], force_cov=data["force_cov"], source=str(Path(path)),
                  dpos=data.get("dpos"), phase_model=phase_model, by_phase=by_phase)
        for checked in (ref, by_phase) if by_phase is not None else (ref,):
            checked.check_ranges()
        if phase_model is not None:
            try:
                phase_model.check_ranges()
            except InputError as exc:
                raise InputError(f"{path}: {exc}") from None
        return ref

    @cached_property
    def sha256(self) -> str:
        """A content hash (hex) of the time-indexed reference: ``dt``, the time grid, the means and the covariances
        (not the reference by phase or the phase model a plan by phase also reads); computed once, what a trial's
        ``info`` records as ``reference_sha256``."""
        h = hashlib.sha256(repr(float(self.dt)).encode())
        for a in (self.t, self.mean, self.cov, self.force_mean, self.force_cov):
            h.update(repr(a.shape).encode())
            h.update(np.ascontiguousarray(a, dtype=float).tobytes())
        return h.hexdigest()

    def for_phase(self) -> Reference:
        """The reference phase-aware plugins plan on (module docstring): ``by_phase`` with this
        reference's ``phase_model``, or this reference when it has no ``by_phase``."""
        if self.by_phase is None:
            return self
        view = self.__dict__.get("_for_phase")         # built once (validation costs ~ms on a 12 s reference)
        if view is None:
            view = replace(self.by_phase, phase_model=self.phase_model, source=self.source + " (by phase)")
            object.__setattr__(self, "_for_phase", view)
        return view

    def at(self, k: int) -> int:
        """Index used at control step ``k``: steps past the horizon hold the last sample."""
        return min(k, self.T - 1)


def _float_array(value, source: str, key: str) -> np.ndarray:
    """``value`` as a contiguous float array; InputError unless it holds real numbers."""
    arr = real_array(value)
    if arr is None:
        raise InputError(f"{source}: {key} is not numeric")
    return arr
