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
fewer than ``2 * n_states`` frames keeps ``min(N, 2 * n_states)`` instead;
``fit_rate=None`` fits every sample.

Outside the demonstrated time span, ``[0, longest duration]``, the regression
holds the value at the nearest end (time is clipped) instead of extrapolating
the last state's linear trend.

Phase.  GMR on time puts the demonstrations' timing differences into spatial
variance (where one is ahead of the other the two positions are averaged at
the same time).  For phase-aware plugins the model also conditions on phase:
each demonstration is time-normalised by :func:`align_to_path` (its frames'
nearest points of the mean path, searched around their own time rescaled to
the mean duration, running maximum, centred moving average: a smooth monotone
warp ``tau_d(t)``, as the run-time estimators find the phase,
:mod:`assistlab.models.phase`), velocities become ``d pos / d tau = v /
tau_d'(t)`` (slope clipped to ``[1/4, 4]``), and each state's Gaussian over
``[tau, x, y, dx/dtau, dy/dtau, u_x, u_y]`` is the posterior-weighted moment
of the warped frames (the HMM's own state posteriors, its covariance prior:
one M-step with ``tau`` in place of ``t``).  The alignment is repeated against
the phase-conditioned mean path (:data:`ALIGN_ITERATIONS`).  :meth:`TaskModel.predict_phase`
is GMR on ``tau`` with these Gaussians; :meth:`TaskModel.reference` puts it in
``Reference.by_phase``.  Its velocity mean is the analytic ``d mean_pos / d tau``, so that the
position and velocity references agree (a velocity reference other than the position's derivative
is one no motion can follow); the GMR mean ``m_v`` of the warped velocities is not that (15 % RMS
apart on the demo model), so the velocity covariance is the second moment about the reference used,
``C_vv + (m_v - dp)(m_v - dp)'`` (:func:`moments_about`: the mean squared deviation from a point is
the variance plus the squared bias).
GMR on phase is evaluated within two standard deviations of the first and the last state's
phase means and held outside (:meth:`TaskModel.phase_span`): further out the Gaussian tails decide
the responsibilities, and a broad late state's tail outweighs a narrow first state's (seen on a
person who demonstrated the track in 3-4 s: at ``tau = 0``, 7 standard deviations below the first
state, the mean was a point of the bowl 0.3 m from the start, moving at 2-6 m/s).  Within two
standard deviations the nearest state's density still dominates (its ``1 / sigma`` outweighs a
broad state's), and models whose first state reaches ``tau = 0`` are not changed.
The time-conditioned moments (``phase = "time"``, the paper's) do not change.

State durations.  Each state's duration mean and variance over its runs on the
demonstrations' Viterbi paths (:func:`state_durations`, in s) are kept with the model
(``state_duration_*``) and handed to the phase estimator's explicit durations through the
reference's ``phase_model`` (:func:`assistlab.models.phase.stage_chain`).
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits  # installed with scikit-learn, hmmlearn's dependency

from assistlab.models.basics.errors import InputError
from assistlab.models.basics.fileio import atomic_savez, load_npz
from assistlab.models.demonstrations import Demonstration
from assistlab.models.gmr import condition_on_input, conditional_mean
from assistlab.models.hmm import LeftRightHMM, covariance_prior, duration_moments, segment_lengths
from assistlab.models.phase import PhaseModel, gmr_input_derivative, time_mean_dpos
from assistlab.models.reference import Reference

#: feature order of the HMM emissions
FEATURES = ("t", "x", "y", "vx", "vy", "u_x", "u_y")
FORMAT = "assistlab.task_model"
VERSION = 1

_ARRAYS = ("means", "covars", "transmat", "startprob", "priors", "scaler_mean", "scaler_std",
           "lengths", "durations")
_SCALARS = ("states", "fit_rate", "min_covar", "log_likelihood", "n_iter", "converged", "seed",
            "fit_seconds")
#: optional (files written before the phase alignment lack them: such a model regresses on time only)
_PHASE_ARRAYS = ("phase_means", "phase_covars")
#: optional (files written before them lack them: the phase estimator then uses the HMM's geometric durations)
_DURATION_ARRAYS = ("state_duration_mean", "state_duration_var", "state_duration_count")
#: the slope of a demonstration's time warp d tau / d t is clipped to [1 / MAX_WARP, MAX_WARP]
MAX_WARP = 4.0
#: phase alignment: grid of the mean path, s; search half-width around the frame's own nominal time, s;
#: smoothing (centred moving average) of the warp, s; alignments (each against the last phase-GMR mean path)
ALIGN_DT, ALIGN_WINDOW, ALIGN_SMOOTH, ALIGN_ITERATIONS = 1e-3, 1.5, 0.25, 3


@functools.cache
def _blas_limiter():
    # made at the first call: threadpoolctl looks the BLAS libraries up then (80-110 ms, too long for an import)
    return threadpool_limits.wrap(limits=1, user_api="blas")


def _one_blas_thread(method):
    """``method`` with BLAS on one thread.  Fit, GMR and reference work on small arrays ((K, N, 7), (T, K, 6)
    in chunks), where BLAS threads only add overhead and, in a study, contend with the other workers
    (docs/explanation/task-model.md#fit-time); and a product's last bit then does not depend on the caller's threads."""
    @functools.wraps(method)
    def wrapper(*args, **kwargs):
        with _blas_limiter():
            return method(*args, **kwargs)
    return wrapper


@dataclass(frozen=True)
class FitSummary:
    """What ``assistlab model fit`` reports."""

    n_states: int
    demonstrations: int
    frames: int
    log_likelihood: float
    n_iter: int
    converged: bool
    last_gain: float
    implementation: str
    seconds: float

    def lines(self) -> list[str]:
        return [f"states            {self.n_states}",
                f"demonstrations    {self.demonstrations} ({self.frames} frames fitted)",
                f"log-likelihood    {self.log_likelihood:.6g} ({self.log_likelihood / self.frames:.4g} per frame, "
                "standardised features)",
                f"EM iterations     {self.n_iter} (last change {self.last_gain:+.2g} per frame)",
                f"converged         {'yes' if self.converged else 'no (iteration limit)'}",
                f"forward-backward  {self.implementation}",
                f"seconds           {self.seconds:.2f}"]


def fit_frames(demo: Demonstration, fit_rate: float | None, n_states: int) -> np.ndarray:
    """Feature rows of one demonstration, resampled for fitting (module docstring)."""
    X = demo.features()
    if fit_rate is None:
        return X
    n = max(int(np.floor(demo.duration * fit_rate)) + 1, min(demo.n_samples, 2 * n_states))
    if n >= demo.n_samples:
        return X
    grid = np.linspace(0.0, demo.duration, n)
    return np.column_stack([grid] + [np.interp(grid, X[:, 0], X[:, j]) for j in range(1, X.shape[1])])


#: GMR on phase is evaluated within this many standard deviations of the outermost states' phase means
#: (:meth:`TaskModel.phase_span`)
PHASE_SPAN_SD = 2.0


class TaskModel:
    """Left-to-right HMM over ``[t, xi, u]`` with GMR on time (the paper's lambda).

    Parameters
    ----------
    n_states : int
        HMM states K (the paper: 40; ``--states`` and the study file's ``states``).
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
    state_duration_mean_, state_duration_var_ : ndarray (K,)
        Each state's duration over its Viterbi runs in the demonstrations (s, s^2;
        :func:`state_durations`), for the phase estimator's explicit durations.
    state_duration_count_ : ndarray (K,)
        How many runs each state's moments come from (0: none, the moments are then those of
        the state's geometric duration).
    log_likelihood_, n_iter_, converged_, last_gain_, fit_seconds_ :
        EM result (see :class:`assistlab.models.hmm.LeftRightHMM`) and the wall time of :meth:`fit`.
    sources_ : list of str
        Where the demonstrations came from.
    """

    def __init__(self, n_states: int = 40, *, fit_rate: float | None = 50.0, min_covar: float = 1e-4,
                 n_iter: int = 200, tol: float = 1e-4, seed: int = 0):
        self.n_states = n_states
        self.fit_rate = fit_rate
        self.min_covar = min_covar
        self.n_iter = n_iter
        self.tol = tol
        self.seed = seed

    # -- fitting ----------------------------------------------------------------------------
    @_one_blas_thread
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
        if not isinstance(self.n_states, (int, np.integer)) or self.n_states < 2:
            raise InputError(f"states must be an integer of at least 2, got {self.n_states!r}")
        if not isinstance(self.seed, (int, np.integer)) or not 0 <= self.seed < 2**32:
            raise InputError(f"seed must be an integer in [0, 2**32), got {self.seed!r}")
        if self.fit_rate is not None and not (np.isfinite(self.fit_rate) and self.fit_rate > 0):
            raise InputError(f"fit rate must be a positive number of Hz, got {self.fit_rate}")
        for demo in demos:
            if demo.n_samples < self.n_states:
                raise InputError(f"{demo.source}: {demo.n_samples} samples, fewer than the {self.n_states} states")
        frames = [fit_frames(d, self.fit_rate, self.n_states) for d in demos]
        allf = np.concatenate(frames)
        mean = allf.mean(axis=0)
        std = allf.std(axis=0)
        std[std == 0] = 1.0  # a constant feature: leave it unscaled, min_covar keeps it regular
        hmm = LeftRightHMM(self.n_states, min_covar=self.min_covar, n_iter=self.n_iter, tol=self.tol,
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
        self.state_duration_mean_, self.state_duration_var_, self.state_duration_count_ = state_durations(
            hmm.viterbi_, [(X[-1, 0] - X[0, 0]) / (len(X) - 1) for X in frames], hmm.transmat_,
            float(np.max(self.durations_)))
        self._fit_phase(frames, hmm)
        self.fit_seconds_ = time.perf_counter() - start
        return self

    def _fit_phase(self, frames, hmm) -> None:
        """The states' Gaussians over ``[tau, x, y, dx/dtau, dy/dtau, u_x, u_y]`` (module docstring, "Phase")."""
        K = self.n_states
        std, mu = self.scaler_std_, self.scaler_mean_
        G = np.concatenate(hmm.posteriors_)                   # (N, K) posteriors under the fitted HMM
        n = G.sum(axis=0)
        D = len(FEATURES)
        prior = covariance_prior(self.min_covar, D, G.shape[0], K)
        grid = np.arange(int(round(self.duration / ALIGN_DT)) + 1) * ALIGN_DT
        template = self._mean_path(self.means_, self.covars_, grid)
        for _ in range(ALIGN_ITERATIONS):
            rows = []
            for X in frames:
                tau = align_to_path(X[:, 0], X[:, 1:3], template, ALIGN_DT, self.duration)
                slope = np.clip(np.gradient(tau, X[:, 0]), 1.0 / MAX_WARP, MAX_WARP)
                rows.append(np.column_stack([tau, X[:, 1:3], X[:, 3:5] / slope[:, None], X[:, 5:]]))
            Z = (np.concatenate(rows) - mu) / std
            # the HMM's own posteriors as weights: each state keeps its place in the left-to-right chain (a free
            # mixture EM here moved states across the task and emptied some, which the phase estimator's chain
            # then could not pass: phase errors of 2-3 s)
            means = (G.T @ Z) / n[:, None]
            dev = Z[None, :, :] - means[:, None, :]            # (K, N, D)
            scatter = np.swapaxes(G.T[:, :, None] * dev, 1, 2) @ dev   # sum_n G_nk dev dev', (K, D, D)
            covars = (prior + scatter) / n[:, None, None]
            self.phase_means_, self.phase_covars_ = means, 0.5 * (covars + np.swapaxes(covars, 1, 2))
            template = self._mean_path(self.phase_means_, self.phase_covars_, grid)  # align again, sharper path

    def _mean_path(self, means, covars, t) -> np.ndarray:
        """The GMR mean position (T, 2), m, at inputs ``t (T,)`` (s, inside the fitted span) of the
        standardised Gaussians ``means, covars`` over ``[input, x, y, ...]``; the alignment needs no covariance."""
        s = (t - self.scaler_mean_[0]) / self.scaler_std_[0]
        return conditional_mean(self.priors_, means, covars, s)[:, :2] * self.scaler_std_[1:3] + self.scaler_mean_[1:3]

    def summary(self) -> FitSummary:
        return FitSummary(n_states=int(self.n_states), demonstrations=len(self.durations_),
                          frames=int(np.sum(self.lengths_)), log_likelihood=float(self.log_likelihood_),
                          n_iter=int(self.n_iter_), converged=bool(self.converged_),
                          last_gain=float(self.last_gain_), implementation=self.implementation_,
                          seconds=float(self.fit_seconds_))

    # -- regression -------------------------------------------------------------------------
    @property
    def duration(self) -> float:
        """Mean duration of the demonstrations, s: the default reference horizon."""
        return float(np.mean(self.durations_))

    @_one_blas_thread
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

    @property
    def has_state_durations(self) -> bool:
        """Whether the states' Viterbi durations were fitted (files from before them lack them)."""
        return getattr(self, "state_duration_mean_", None) is not None

    @property
    def has_phase(self) -> bool:
        """Whether the phase-aligned Gaussians were fitted (files from before them lack them)."""
        return getattr(self, "phase_means_", None) is not None

    @_one_blas_thread
    def predict_phase(self, tau):
        """GMR on phase: mean and covariance of ``[x, y, dx/dtau, dy/dtau, u_x, u_y]`` at phases ``tau``.

        Parameters
        ----------
        tau : array_like (T,)
            Phase (s of nominal time, module docstring "Phase"); clipped to :meth:`phase_span`.

        Returns
        -------
        mean : ndarray (T, 6)
            m, m per s of phase, N.
        cov : ndarray (T, 6, 6)
            Symmetric positive semi-definite, SI units squared.
        """
        if not self.has_phase:
            raise InputError("this task model has no phase-aligned Gaussians (fitted before them): refit it")
        tau = np.clip(np.atleast_1d(np.asarray(tau, dtype=float)), *self.phase_span())
        s = (tau - self.scaler_mean_[0]) / self.scaler_std_[0]
        z_mean, z_cov = condition_on_input(self.priors_, self.phase_means_, self.phase_covars_, s)
        std, mu = self.scaler_std_[1:], self.scaler_mean_[1:]
        return z_mean * std + mu, z_cov * np.outer(std, std)

    def phase_span(self) -> tuple[float, float]:
        """The phases where GMR on phase is evaluated, s: within :data:`PHASE_SPAN_SD` standard deviations of
        the first and the last state's phase means, and within ``[0, duration]``.

        Outside it :meth:`predict_phase` holds the value at the nearer end (module docstring, "Phase").
        """
        taus = self.phase_means_[:, 0] * self.scaler_std_[0] + self.scaler_mean_[0]
        sds = np.sqrt(self.phase_covars_[:, 0, 0]) * self.scaler_std_[0]
        first, last = int(np.argmin(taus)), int(np.argmax(taus))
        lo = max(0.0, float(taus[first] - PHASE_SPAN_SD * sds[first]))
        hi = min(self.duration, float(taus[last] + PHASE_SPAN_SD * sds[last]))
        return (lo, hi) if lo < hi else (0.0, self.duration)

    @_one_blas_thread
    def phase_derivative(self, tau) -> np.ndarray:
        """``d mean_pos / d tau`` of :meth:`predict_phase` (analytic), shape (T, 2); zero where tau is clipped."""
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        s = (tau - self.scaler_mean_[0]) / self.scaler_std_[0]
        dz = gmr_input_derivative(self.priors_, self.phase_means_, self.phase_covars_, s)
        d = dz[:, :2] * self.scaler_std_[1:3] / self.scaler_std_[0]
        lo, hi = self.phase_span()
        return d * ((tau >= lo) & (tau <= hi))[:, None]

    @_one_blas_thread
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
        by_phase = None
        if self.has_phase:
            # for phase-aware plugins: GMR on phase, velocity mean = the analytic d pos / d tau (rate 1)
            pm, pc = self.predict_phase(t)
            dp = self.phase_derivative(t)
            by_phase = Reference(t=t, dt=dt, mean=np.column_stack([pm[:, :2], dp]),
                                 cov=moments_about(pm[:, :4], pc[:, :4, :4], dp), force_mean=pm[:, 4:],
                                 force_cov=pc[:, 4:, 4:], source="task model by phase", dpos=dp)
        # the analytic phase derivative of the time-GMR mean, and the HMM (phase-aware plugins without by_phase)
        return Reference(t=t, dt=dt, mean=mean[:, :4], cov=cov[:, :4, :4], force_mean=mean[:, 4:],
                         force_cov=cov[:, 4:, 4:], source="task model", dpos=time_mean_dpos(self, t),
                         phase_model=PhaseModel.from_task_model(self), by_phase=by_phase)

    # -- files ------------------------------------------------------------------------------
    def save(self, path) -> None:
        """Write ``MODEL.npz`` atomically (keys: :data:`FORMAT` layout, see docs/reference/file-formats.md)."""
        atomic_savez(
            path, format=np.array(FORMAT), version=np.int64(VERSION), features=np.array(FEATURES),
            states=np.int64(self.n_states), means=self.means_, covars=self.covars_,
            transmat=self.transmat_, startprob=self.startprob_, priors=self.priors_,
            scaler_mean=self.scaler_mean_, scaler_std=self.scaler_std_,
            lengths=np.asarray(self.lengths_, dtype=np.int64), durations=self.durations_,
            fit_rate=np.float64(np.nan if self.fit_rate is None else self.fit_rate),
            min_covar=np.float64(self.min_covar), tol=np.float64(self.tol), n_iter_max=np.int64(self.n_iter),
            log_likelihood=np.float64(self.log_likelihood_), n_iter=np.int64(self.n_iter_),
            converged=np.bool_(self.converged_), last_gain=np.float64(self.last_gain_),
            implementation=np.array(self.implementation_), seed=np.int64(self.seed),
            fit_seconds=np.float64(self.fit_seconds_), sources=np.array(self.sources_, dtype=str),
            **({"phase_means": self.phase_means_, "phase_covars": self.phase_covars_} if self.has_phase else {}),
            **({k: getattr(self, k + "_") for k in _DURATION_ARRAYS} if self.has_state_durations else {}))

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
        _check_arrays(path, arrays, expected, "covars")
        if arrays["durations"].ndim != 1 or arrays["durations"].size == 0 or np.any(arrays["durations"] <= 0):
            raise InputError(f"{path}: durations must be a non-empty array of positive seconds")
        if np.any(arrays["scaler_std"] <= 0):
            raise InputError(f"{path}: scaler_std must be positive")
        model.means_, model.covars_ = arrays["means"], arrays["covars"]
        model.transmat_, model.startprob_, model.priors_ = arrays["transmat"], arrays["startprob"], arrays["priors"]
        model.scaler_mean_, model.scaler_std_ = arrays["scaler_mean"], arrays["scaler_std"]
        model.lengths_ = arrays["lengths"].astype(np.int64)
        model.durations_ = arrays["durations"]
        model.sources_ = [str(s) for s in np.atleast_1d(data.get("sources", np.array([], dtype=str)))]
        model.phase_means_ = model.phase_covars_ = None
        present = [k for k in _PHASE_ARRAYS if k in data]
        if present:
            if len(present) < len(_PHASE_ARRAYS):
                raise InputError(f"{path}: {', '.join(sorted(set(_PHASE_ARRAYS) - set(present)))} missing "
                                 f"(the phase fields come together)")
            try:
                ph = {k: np.asarray(data[k], dtype=float) for k in _PHASE_ARRAYS}
            except (TypeError, ValueError):
                raise InputError(f"{path}: a phase_* field is malformed") from None
            _check_arrays(path, ph, {"phase_means": (K, D), "phase_covars": (K, D, D)}, "phase_covars")
            model.phase_means_, model.phase_covars_ = ph["phase_means"], ph["phase_covars"]
        (model.state_duration_mean_, model.state_duration_var_,
         model.state_duration_count_) = _state_durations_in(path, data, K)
        return model


def state_durations(paths, spacings, transmat, longest: float):
    """Each state's duration mean and variance from the Viterbi runs of the demonstrations, s and s^2.

    Parameters
    ----------
    paths : list of ndarray (N_i,)
        The Viterbi path of each fitted sequence.
    spacings : list of float
        Its frame spacing, s.
    transmat : ndarray (K, K)
        The fitted transitions (per frame).
    longest : float
        The longest demonstration, s.

    Returns
    -------
    mean, var, count : ndarray, each (K,)
        :func:`assistlab.models.hmm.duration_moments` of the runs (a run is its frames times the
        spacing).  A state without a run (the last, whose run the end of each demonstration cuts
        short; a state Viterbi never visits) takes the moments of its own geometric duration,
        mean ``h / (1 - a_ii)`` (at most ``longest``) and variance ``mean^2 - h mean`` (h the mean
        spacing), with count 0.
    """
    K = transmat.shape[0]
    runs: list[list[float]] = [[] for _ in range(K)]
    for path, h in zip(paths, spacings, strict=True):
        for k, lengths in enumerate(segment_lengths(path, K)):
            runs[k] += [n * h for n in lengths]
    mean, var, count = duration_moments(runs)
    h = float(np.mean(spacings))
    geo = np.minimum(h / np.maximum(1.0 - np.diag(transmat), 1e-300), longest)
    none = count == 0
    mean[none] = geo[none]
    var[none] = np.maximum(geo[none] ** 2 - h * geo[none], 0.0)
    return mean, var, count


def moments_about(mean: np.ndarray, cov: np.ndarray, dpos: np.ndarray) -> np.ndarray:
    """Second moments of ``[p, dp/dtau]`` about the reference ``[mean_p, dpos]`` (module docstring, "Phase").

    The phase reference's velocity is the derivative of its position mean, not the GMR mean
    ``m_v`` of the warped velocities, so the spread the plan weights by is taken about the velocity
    actually used: ``E[(v - dpos)(v - dpos)'] = C_vv + (m_v - dpos)(m_v - dpos)'``; the position
    block and ``E[(p - m_p)(v - dpos)'] = C_pv`` are unchanged (``E[p - m_p] = 0``).

    Parameters
    ----------
    mean : ndarray (T, 4)
        GMR mean of ``[x, y, dx/dtau, dy/dtau]``.
    cov : ndarray (T, 4, 4)
        Its covariance.
    dpos : ndarray (T, 2)
        The velocity reference, m per s of phase.

    Returns
    -------
    ndarray (T, 4, 4)
    """
    bias = mean[:, 2:] - dpos
    out = np.array(cov, dtype=float)
    out[:, 2:, 2:] += bias[:, :, None] * bias[:, None, :]
    return out


def _state_durations_in(path, data, K: int):
    """The optional ``state_duration_*`` fields of a model file: (mean, var, count), or three None when absent."""
    present = [k for k in _DURATION_ARRAYS if k in data]
    if not present:
        return None, None, None
    if len(present) < len(_DURATION_ARRAYS):
        raise InputError(f"{path}: {', '.join(k for k in _DURATION_ARRAYS if k not in present)} missing "
                         "(the state_duration fields come together)")
    try:
        arr = {k: np.asarray(data[k], dtype=float) for k in _DURATION_ARRAYS}
    except (TypeError, ValueError):
        raise InputError(f"{path}: a state_duration_* field is malformed") from None
    for key, value in arr.items():
        if value.shape != (K,) or not np.all(np.isfinite(value)):
            raise InputError(f"{path}: {key} must be {K} finite numbers, got shape {value.shape}")
    mean, var, count = arr["state_duration_mean"], arr["state_duration_var"], arr["state_duration_count"]
    if np.any(mean <= 0) or np.any(var < 0) or np.any(count < 0) or np.any(count != np.round(count)):
        raise InputError(f"{path}: state_duration_mean must be > 0 s, state_duration_var >= 0 s^2 and "
                         "state_duration_count whole numbers >= 0")
    return mean, var, count.astype(np.int64)


def _check_arrays(path, arrays: dict, expected: dict, covariances: str) -> None:
    """One line naming ``path`` and the field unless every array has its shape, is finite, and the stack
    ``arrays[covariances]`` is positive definite."""
    for key, shape in expected.items():
        if arrays[key].shape != shape:
            raise InputError(f"{path}: {key} has shape {arrays[key].shape}, expected {shape}")
        if not np.all(np.isfinite(arrays[key])):
            raise InputError(f"{path}: {key} contains NaN or inf")
    try:
        np.linalg.cholesky(arrays[covariances])
    except np.linalg.LinAlgError:
        raise InputError(f"{path}: {covariances} are not all positive definite") from None


def align_to_path(t, pos, path, dt_path: float, duration: float) -> np.ndarray:
    """A demonstration's phase at each of its frames: the nearest point of ``path``, monotone, smoothed.

    Parameters
    ----------
    t : ndarray (N,)
        Frame times, s (uniformly spaced, from 0).
    pos : ndarray (N, 2)
        Positions, m.
    path : ndarray (M, 2)
        The mean path on the nominal grid ``tau = j dt_path``, m.
    dt_path : float
        Its spacing, s.
    duration : float
        Nominal duration, s (``(M - 1) dt_path``).

    Returns
    -------
    tau : ndarray (N,)
        Non-decreasing phase, s of nominal time: per frame the nearest point of ``path`` within
        :data:`ALIGN_WINDOW` s of the frame's own time rescaled to the nominal duration, then the
        running maximum, then a centred moving average over :data:`ALIGN_SMOOTH` s (which keeps it
        non-decreasing).
    """
    t = np.asarray(t, dtype=float)
    scale = duration / t[-1] if t[-1] > 0 else 1.0
    w = int(round(ALIGN_WINDOW / dt_path))
    tau = np.empty(len(t))
    for i, ti in enumerate(t):
        c = int(round(ti * scale / dt_path))
        lo, hi = max(c - w, 0), min(c + w, len(path) - 1)
        seg = path[lo:hi + 1]
        tau[i] = (lo + int(np.argmin((seg[:, 0] - pos[i, 0]) ** 2 + (seg[:, 1] - pos[i, 1]) ** 2))) * dt_path
    tau = np.maximum.accumulate(tau)
    h = int(round(0.5 * ALIGN_SMOOTH / (t[1] - t[0]))) if len(t) > 1 else 0
    if h > 0:
        padded = np.concatenate([np.full(h, tau[0]), tau, np.full(h, tau[-1])])
        tau = np.convolve(padded, np.ones(2 * h + 1) / (2 * h + 1), mode="valid")
    return tau


def fit_task_model(demos, n_states: int = 40, seed: int = 0, **options) -> TaskModel:
    """Fit a :class:`TaskModel` (``options``: ``fit_rate``, ``min_covar``, ``n_iter``, ``tol``)."""
    return TaskModel(n_states, seed=seed, **options).fit(demos)


def load_task_model(path) -> TaskModel:
    """Read a ``MODEL.npz`` written by :meth:`TaskModel.save`."""
    return TaskModel.load(Path(path))
