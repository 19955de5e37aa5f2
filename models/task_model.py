"""The task model lambda of Sec. IV: demonstrations -> left-to-right HMM -> GMR -> Reference.

Features are ``[t, x, y, vx, vy, u_x, u_y]`` (time since the start of each
demonstration, the state ``xi`` and the total force ``u``), standardised with the
mean and standard deviation over all fitted frames so that one ``min_covar``
suits seconds, metres and newtons alike.  The HMM (:mod:`assistlab.models.hmm`) encodes
them; Gaussian mixture regression on time (:mod:`assistlab.models.gmr`) with the states'
occupancies as weights retrieves the mean and covariance of ``xi`` and of ``u``
at every control step.

Downsampling.  Demonstrations are resampled (linear interpolation) to
``fit_rate`` Hz before fitting, 50 Hz by default.  Rows 1 ms apart are nearly
identical: they add EM time (linear in the frames) but no information about a
trajectory whose features change over tens of milliseconds, and they let EM carve
states of one or two frames (at 1 kHz it did so on the benchmark data after about
35 iterations).  What downsampling does to the result: the state means and
covariances are weighted moments of the frames, which a 50 Hz subsample estimates
well within the spread between demonstrations (on the benchmark's two 15 s
demonstrations, 50 Hz against 100 Hz: half the time, GMR mean within 0.2 mm,
position standard deviation within -12%/+11% over 98% of the steps); the
log-likelihood scales with the number of frames (compare models by the per-frame
value); the covariance prior is scaled by the frames per state, so the
regularisation does not depend on the rate.  A demonstration that would keep
fewer than ``2 * states`` frames keeps ``min(N, 2 * states)`` instead;
``fit_rate=None`` fits every sample.

Outside the demonstrated time span, ``[0, longest duration]``, the regression
holds the value at the nearest end (time is clipped) instead of extrapolating
the last state's linear trend.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from assistlab.models.demonstrations import Demonstration
from assistlab.models.errors import InputError
from assistlab.models.fileio import atomic_savez, load_npz
from assistlab.models.gmr import condition_on_input
from assistlab.models.hmm import LeftRightHMM
from assistlab.models.phase import PhaseModel, phase_derivative
from assistlab.models.reference import Reference

#: feature order of the HMM emissions
FEATURES = ("t", "x", "y", "vx", "vy", "u_x", "u_y")
FORMAT = "assistlab.task_model"
VERSION = 1

_ARRAYS = ("means", "covars", "transmat", "startprob", "priors", "scaler_mean", "scaler_std",
           "lengths", "durations")
_SCALARS = ("states", "fit_rate", "min_covar", "log_likelihood", "n_iter", "converged", "seed",
            "fit_seconds")


@dataclass(frozen=True)
class FitSummary:
    """What ``assistlab model fit`` reports."""

    states: int
    demonstrations: int
    frames: int
    log_likelihood: float
    n_iter: int
    converged: bool
    last_gain: float
    implementation: str
    seconds: float

    def lines(self) -> list[str]:
        return [f"states            {self.states}",
                f"demonstrations    {self.demonstrations} ({self.frames} frames fitted)",
                f"log-likelihood    {self.log_likelihood:.6g} ({self.log_likelihood / self.frames:.4g} per frame, "
                "standardised features)",
                f"EM iterations     {self.n_iter} (last change {self.last_gain:+.2g} per frame)",
                f"converged         {'yes' if self.converged else 'no (iteration limit)'}",
                f"forward-backward  {self.implementation}",
                f"seconds           {self.seconds:.2f}"]


def _fit_frames(demo: Demonstration, fit_rate: float | None, states: int) -> np.ndarray:
    """Feature rows of one demonstration, resampled for fitting (module docstring)."""
    X = demo.features()
    if fit_rate is None:
        return X
    n = max(int(np.floor(demo.duration * fit_rate)) + 1, min(demo.n_samples, 2 * states))
    if n >= demo.n_samples:
        return X
    grid = np.linspace(0.0, demo.duration, n)
    return np.column_stack([grid] + [np.interp(grid, X[:, 0], X[:, j]) for j in range(1, X.shape[1])])


class TaskModel:
    """Left-to-right HMM over ``[t, xi, u]`` with GMR on time (the paper's lambda).

    Parameters
    ----------
    states : int
        HMM states K (the paper: 40).
    fit_rate : float or None
        Resampling rate for fitting, Hz (module docstring); None fits every sample.
    min_covar : float
        Diagonal regularisation of the state covariances, in standardised units:
        about ``min_covar * std**2`` of variance per feature for a state of average
        occupancy (:mod:`assistlab.models.hmm`); with the default 1e-4 and a 0.2 m letter
        (position std about 4 cm) that is a floor of about 0.4 mm standard deviation.
    n_iter, tol : int, float
        EM limits: at most ``n_iter`` iterations, stop when the log-likelihood
        gains less than ``tol`` per frame (see :class:`assistlab.models.hmm.LeftRightHMM`).
    seed : int
        Random seed for the HMM.

    Attributes
    ----------
    means_ : ndarray (K, 7)
        State means in standardised features.
    covars_ : ndarray (K, 7, 7)
        State covariances in standardised features.
    transmat_, startprob_ : ndarray (K, K), (K,)
        Left-to-right transitions and start distribution.
    priors_ : ndarray (K,)
        State occupancies, the GMR weights.
    scaler_mean_, scaler_std_ : ndarray (7,)
        Standardisation: ``z = (f - scaler_mean_) / scaler_std_`` (SI units).
    lengths_ : ndarray (n_demos,)
        Frames fitted per demonstration.
    durations_ : ndarray (n_demos,)
        Duration of each demonstration, s.
    log_likelihood_, n_iter_, converged_, last_gain_, fit_seconds_ :
        EM result (see :class:`assistlab.models.hmm.LeftRightHMM`) and the wall time of :meth:`fit`.
    sources_ : list of str
        Where the demonstrations came from.
    """

    def __init__(self, states: int = 40, *, fit_rate: float | None = 50.0, min_covar: float = 1e-4,
                 n_iter: int = 200, tol: float = 1e-4, seed: int = 0):
        self.states = states
        self.fit_rate = fit_rate
        self.min_covar = min_covar
        self.n_iter = n_iter
        self.tol = tol
        self.seed = seed

    # -- fitting ----------------------------------------------------------------------------
    def fit(self, demos) -> TaskModel:
        """Fit to a list of :class:`Demonstration`.

        Raises
        ------
        InputError
            No demonstrations, a demonstration with fewer samples than states, or a
            failed fit (too many states for the data).
        """
        start = time.perf_counter()
        demos = list(demos)
        if not demos:
            raise InputError("no demonstrations to fit")
        if not isinstance(self.states, (int, np.integer)) or self.states < 2:
            raise InputError(f"states must be an integer of at least 2, got {self.states!r}")
        if not isinstance(self.seed, (int, np.integer)) or not 0 <= self.seed < 2**32:
            raise InputError(f"seed must be an integer in [0, 2**32), got {self.seed!r}")
        if self.fit_rate is not None and not (np.isfinite(self.fit_rate) and self.fit_rate > 0):
            raise InputError(f"fit rate must be a positive number of Hz, got {self.fit_rate}")
        for demo in demos:
            if demo.n_samples < self.states:
                raise InputError(f"{demo.source}: {demo.n_samples} samples, fewer than the {self.states} states")
        frames = [_fit_frames(d, self.fit_rate, self.states) for d in demos]
        allf = np.concatenate(frames)
        mean = allf.mean(axis=0)
        std = allf.std(axis=0)
        std[std == 0] = 1.0  # a constant feature: leave it unscaled, min_covar keeps it regular
        hmm = LeftRightHMM(self.states, min_covar=self.min_covar, n_iter=self.n_iter, tol=self.tol,
                           seed=self.seed).fit([(f - mean) / std for f in frames])
        self.means_, self.covars_ = hmm.means_, hmm.covars_
        self.transmat_, self.startprob_, self.priors_ = hmm.transmat_, hmm.startprob_, hmm.priors_
        self.scaler_mean_, self.scaler_std_ = mean, std
        self.lengths_ = hmm.lengths_
        self.durations_ = np.array([d.duration for d in demos])
        self.log_likelihood_, self.n_iter_, self.converged_ = hmm.log_likelihood_, hmm.n_iter_, hmm.converged_
        self.last_gain_ = hmm.last_gain_
        self.implementation_ = hmm.implementation_
        self.sources_ = [d.source for d in demos]
        self.fit_seconds_ = time.perf_counter() - start
        return self

    def summary(self) -> FitSummary:
        return FitSummary(states=int(self.states), demonstrations=len(self.durations_),
                          frames=int(np.sum(self.lengths_)), log_likelihood=float(self.log_likelihood_),
                          n_iter=int(self.n_iter_), converged=bool(self.converged_),
                          last_gain=float(self.last_gain_), implementation=self.implementation_,
                          seconds=float(self.fit_seconds_))

    # -- regression -------------------------------------------------------------------------
    @property
    def duration(self) -> float:
        """Mean duration of the demonstrations, s: the default reference horizon."""
        return float(np.mean(self.durations_))

    def predict(self, t):
        """GMR on time: mean and covariance of ``[x, y, vx, vy, u_x, u_y]``.

        Parameters
        ----------
        t : array_like (T,)
            Time since the start, s; clipped to ``[0, longest demonstration]``.

        Returns
        -------
        mean : ndarray (T, 6)
            m, m/s, N.
        cov : ndarray (T, 6, 6)
            Symmetric positive semi-definite, SI units squared.
        """
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, float(np.max(self.durations_)))
        s = (t - self.scaler_mean_[0]) / self.scaler_std_[0]
        z_mean, z_cov = condition_on_input(self.priors_, self.means_, self.covars_, s)
        std, mu = self.scaler_std_[1:], self.scaler_mean_[1:]
        return z_mean * std + mu, z_cov * np.outer(std, std)

    def reference(self, T: int | None = None, dt: float = 1e-3) -> Reference:
        """The :class:`~assistlab.models.reference.Reference` at ``T`` control steps of ``dt`` s.

        ``T`` defaults to the mean demonstration duration (``round(duration / dt) + 1``).
        """
        if not (np.isfinite(dt) and dt > 0):
            raise InputError(f"dt must be a positive number of seconds, got {dt}")
        if T is None:
            T = int(round(self.duration / dt)) + 1
        if int(T) < 2:
            raise InputError(f"reference needs at least 2 steps, got T={T}")
        t = np.arange(int(T)) * dt
        mean, cov = self.predict(t)
        # for phase-aware plugins: the analytic phase derivative of the position mean, and the HMM
        return Reference(t=t, dt=dt, mean=mean[:, :4], cov=cov[:, :4, :4], force_mean=mean[:, 4:],
                         force_cov=cov[:, 4:, 4:], source="task model", dpos=phase_derivative(self, t, dt),
                         phase_model=PhaseModel.from_task_model(self))

    # -- files ------------------------------------------------------------------------------
    def save(self, path) -> None:
        """Write ``MODEL.npz`` atomically (keys: :data:`FORMAT` layout, see docs/reference/file-formats.md)."""
        atomic_savez(
            path, format=np.array(FORMAT), version=np.int64(VERSION), features=np.array(FEATURES),
            states=np.int64(self.states), means=self.means_, covars=self.covars_,
            transmat=self.transmat_, startprob=self.startprob_, priors=self.priors_,
            scaler_mean=self.scaler_mean_, scaler_std=self.scaler_std_,
            lengths=np.asarray(self.lengths_, dtype=np.int64), durations=self.durations_,
            fit_rate=np.float64(np.nan if self.fit_rate is None else self.fit_rate),
            min_covar=np.float64(self.min_covar), tol=np.float64(self.tol), n_iter_max=np.int64(self.n_iter),
            log_likelihood=np.float64(self.log_likelihood_), n_iter=np.int64(self.n_iter_),
            converged=np.bool_(self.converged_), last_gain=np.float64(self.last_gain_),
            implementation=np.array(self.implementation_), seed=np.int64(self.seed),
            fit_seconds=np.float64(self.fit_seconds_), sources=np.array(self.sources_, dtype=str))

    @classmethod
    def load(cls, path) -> TaskModel:
        """Read and check a ``MODEL.npz``; a bad file raises :class:`InputError`."""
        data = load_npz(path, required=("format",) + _ARRAYS + _SCALARS)
        if str(data["format"]) != FORMAT:
            raise InputError(f"{path}: format is {str(data['format'])!r}, expected {FORMAT!r}")
        try:
            K = int(data["states"])
            fit_rate = float(data["fit_rate"])
            model = cls(K, fit_rate=None if np.isnan(fit_rate) else fit_rate,
                        min_covar=float(data["min_covar"]), seed=int(data["seed"]))
            model.last_gain_ = float(data.get("last_gain", np.nan))
            model.implementation_ = str(data.get("implementation", "unknown"))
            for key in ("log_likelihood", "fit_seconds"):
                setattr(model, key + "_", float(data[key]))
            model.n_iter_, model.converged_ = int(data["n_iter"]), bool(data["converged"])
            arrays = {k: np.asarray(data[k], dtype=float) for k in _ARRAYS}
        except (TypeError, ValueError):
            raise InputError(f"{path}: a scalar or array field is malformed") from None
        D = len(FEATURES)
        expected = {"means": (K, D), "covars": (K, D, D), "transmat": (K, K), "startprob": (K,),
                    "priors": (K,), "scaler_mean": (D,), "scaler_std": (D,)}
        for key, shape in expected.items():
            if arrays[key].shape != shape:
                raise InputError(f"{path}: {key} has shape {arrays[key].shape}, expected {shape}")
            if not np.all(np.isfinite(arrays[key])):
                raise InputError(f"{path}: {key} contains NaN or inf")
        if arrays["durations"].ndim != 1 or arrays["durations"].size == 0 or np.any(arrays["durations"] <= 0):
            raise InputError(f"{path}: durations must be a non-empty array of positive seconds")
        if np.any(arrays["scaler_std"] <= 0):
            raise InputError(f"{path}: scaler_std must be positive")
        try:
            np.linalg.cholesky(arrays["covars"])
        except np.linalg.LinAlgError:
            raise InputError(f"{path}: covars are not all positive definite") from None
        model.means_, model.covars_ = arrays["means"], arrays["covars"]
        model.transmat_, model.startprob_, model.priors_ = arrays["transmat"], arrays["startprob"], arrays["priors"]
        model.scaler_mean_, model.scaler_std_ = arrays["scaler_mean"], arrays["scaler_std"]
        model.lengths_ = arrays["lengths"].astype(np.int64)
        model.durations_ = arrays["durations"]
        model.sources_ = [str(s) for s in np.atleast_1d(data.get("sources", np.array([], dtype=str)))]
        return model


def fit_task_model(demos, states: int = 40, seed: int = 0, **options) -> TaskModel:
    """Fit a :class:`TaskModel` (``options``: ``fit_rate``, ``min_covar``, ``n_iter``, ``tol``)."""
    return TaskModel(states, seed=seed, **options).fit(demos)


def load_task_model(path) -> TaskModel:
    """Read a ``MODEL.npz`` written by :meth:`TaskModel.save`."""
    return TaskModel.load(Path(path))
