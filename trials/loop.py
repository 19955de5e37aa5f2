"""The headless trial: one trial at 1 kHz with a scripted person, logged into preallocated arrays.

:func:`run_trial` plans the controller, makes the person (:func:`trial_person`), the
world and the device, and runs the ticks with the stepping kernel
(:class:`assistlab.trials.kernel.Kernel`, whose module docstring gives the per-tick
order): the controller's 1 kHz law is the robot's, ``u_r[k] = -K[k] (xi[k] - mean[k])``
(eq. 7), and a recorder gets the rows in chunks while it runs.  Then the log, the plan
as applied and the metrics (:mod:`assistlab.trials.metrics`).
"""

from __future__ import annotations

import json
import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from assistlab import controllers
from assistlab.app.device import SimulatedDevice
from assistlab.app.track import Track
from assistlab.app.world import World
from assistlab.models.basics.errors import InputError
from assistlab.models.basics.fileio import atomic_savez, atomic_write_text
from assistlab.models.plant import DAMPING, DT, DURATION_MAX, MASS, discrete_model
from assistlab.models.reference import Reference
from assistlab.trials.humans import ScriptedHuman, intended_duration, intent_info, make_human, person_params
from assistlab.trials.kernel import Kernel
from assistlab.trials.metrics import trial_metrics
from assistlab.trials.schema import BUFFER_ARRAYS, TRIAL_ARRAYS

EXTRA_TIME = 15.0     #: s allowed past the human's intended duration
MAX_TIME_LIMIT = DURATION_MAX  #: s; the log is preallocated (72 B a step), so an hour is 260 MB



class Recorder(Protocol):
    """What ``run_trial(record=...)`` drives (assistlab.trials.recording.writer.Recorder implements it).

    ``chunk`` and ``end`` get :meth:`LogView.views`: the trial arrays of the
    rows so far (keys of :data:`assistlab.trials.schema.TRIAL_ARRAYS`), plus
    ``lateral (n,)``, the signed lateral error (m) that the metrics use too,
    computed once per row when asked for.  ``chunk`` comes every
    ``chunk_steps`` rows, and ``chunk(..., last=True)`` once the trial has
    ended, before the metrics; ``end`` also gets the arrays made after the
    loop (such as ``intent_pos``).
    """

    chunk_steps: int

    def begin(self, info: dict, track: Track, reference: Reference | None, controller) -> None: ...
    def chunk(self, log: dict, k0: int, k1: int, last: bool = False) -> None: ...
    def end(self, log: dict, metrics: dict | None, complete: bool) -> None: ...


@dataclass
class TrialResult:
    """One finished trial.

    Attributes
    ----------
    log : dict of str to ndarray
        The trial-file arrays (docs/reference/file-formats.md#trial-and-demonstration-trialnpz): ``t (N,)``, ``pos (N,2)``,
        ``vel (N,2)``, ``force_human (N,2)``, ``force_robot (N,2)``,
        ``track (K,2)``; assisted trials add ``ref_mean (N,4)`` and ``gains (N,2,4)``;
        scripted people add ``intent_pos (N,2)``, where the person meant to be, m.
    metrics : dict of str to float
    info : dict
        Controller, theta, human profile and parameters (``human_params``: the body's
        HumanParams, the optimal, adaptive or physiological person's own, and the intent's keys),
        ``intent`` (a person with its own intent: the drawn pace, path and events), seed, dt.
    """

    log: dict
    metrics: dict
    info: dict = field(default_factory=dict)
    #: wall time of the parts of the run, s: ``setup`` (plan, human tables), ``loop``
    #: (the 1 kHz steps), ``after`` (log assembly, metrics); not saved (files stay bit-identical)
    seconds: dict = field(default_factory=dict, compare=False)

    def save(self, out_dir) -> Path:
        """Write ``trial.npz`` and ``metrics.json`` into ``out_dir`` (atomically)."""
        out = Path(out_dir)
        atomic_savez(out / "trial.npz", **self.log, info=np.array(json.dumps(self.info)))
        atomic_write_text(out / "metrics.json", json.dumps(self.metrics, indent=2) + "\n")
        return out


def _check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def run_trial(controller="none", *, human="leader", reference: Reference | None = None, seed: int = 0,
              record: Recorder | None = None, controller_params: dict | None = None,
              human_params: dict | None = None, time_limit: float | None = None,
              track: Track | None = None, info: dict | None = None) -> TrialResult:
    """Run one headless trial at 1 kHz.

    Parameters
    ----------
    controller : str or assistlab.controllers.Controller
        A registry name or alias (``none``, ``lqr``/``a`` ... ``risk-seeking``/``d``),
        or a controller instance.  An instance is planned here unless it is
        already planned for this trial's plant and ``reference``
        (:meth:`~assistlab.controllers.base.Controller.planned_for`): then its
        plan is used as it is, so one plan can serve many trials (a study
        plans each participant's controllers once per worker), with the same
        numbers as a fresh plan.  A phase-aware plan (``phase`` "hmm" or
        "path") restarts its phase estimator at step 0 of every run.
    human : str or ScriptedHuman
        A profile name (``leader``, ``disagreeing``, ``delayed``) or a prepared human.
    reference : Reference, optional
        The task model's prediction; required by every controller but ``none``.
    seed : int
        Seeds the human's noise; the same seed gives the same trial, bit for bit.
    record : Recorder, optional
        Receives the log in chunks while the trial runs (a Rerun recording).
    controller_params, human_params : dict, optional
        Keyword parameters of the plugin and of the human profile (none with a
        prepared human: an InputError).
    time_limit : float, optional
        s; default: the human's intended duration plus ``EXTRA_TIME``.
    track : Track, optional
    info : dict, optional
        Extra trial properties (participant, condition, ...) stored with the log.

    Returns
    -------
    TrialResult

    See Also
    --------
    assistlab.trials.batch.run_trials : many trials as one batch, each with these numbers.
    """
    prep = prepare_trial(controller, human=human, reference=reference, seed=seed, record=record,
                         controller_params=controller_params, human_params=human_params,
                         time_limit=time_limit, track=track, info=info)
    track, ctrl = prep.track, prep.controller
    begin_record(prep)
    device = SimulatedDevice(World(dt=prep.dt, start=track.start))
    t_loop = time.perf_counter()
    kernel = Kernel(device, prep.person.force, ctrl.loop_force(), goal=track.goal, n_max=prep.n_max, dt=prep.dt,
                    reads_human=ctrl.reads_human).begin()
    log_view = LogView(kernel.buf, track)
    try:
        n = _run(kernel, record, log_view)
        t_after = time.perf_counter()
        result = finish_trial(prep, kernel.buf, n, kernel.reached, device.limits, log_view)
    except BaseException:  # Ctrl-C included: the recording keeps what was logged
        if record is not None:
            record.end(log_view.views(kernel.rows), None, complete=False)
        raise
    result.seconds = {"setup": t_loop - prep.t_start, "loop": t_after - t_loop,
                      "after": time.perf_counter() - t_after, "steps": n}
    return result


@dataclass
class PreparedTrial:
    """A headless trial before its ticks (:func:`prepare_trial`): what :func:`finish_trial` needs after them."""

    controller: object
    person: ScriptedHuman
    n_max: int
    info: dict
    track: Track
    reference: Reference | None
    record: Recorder | None
    dt: float
    t_start: float


def prepare_trial(controller="none", *, human="leader", reference: Reference | None = None, seed: int = 0,
                  record: Recorder | None = None, controller_params: dict | None = None,
                  human_params: dict | None = None, time_limit: float | None = None,
                  track: Track | None = None, info: dict | None = None) -> PreparedTrial:
    """:func:`run_trial` up to its ticks: the plan, the person, the trial's info, the recording begun.

    Parameters and checks as :func:`run_trial` (its InputErrors, before anything runs); the
    recording is begun by the caller (:func:`begin_record`), once every trial it runs is prepared.
    """
    t_start = time.perf_counter()
    seed = _check_seed(seed)
    track = track or Track()
    dt = DT
    A, B = discrete_model(MASS, DAMPING, dt)          # the world's (A, B), World.model()

    ctrl = controllers.get(controller, **(controller_params or {})) if isinstance(controller, str) else controller
    if ctrl.needs_reference and reference is None:
        raise InputError(f"controller '{ctrl.name}' needs a reference (--reference REF.npz)")
    if reference is not None and abs(reference.dt - dt) > 1e-12:
        raise InputError(f"{reference.source}: dt={reference.dt} s, but the trial runs at dt={dt} s")
    if not ctrl.planned_for(A, B, dt, reference):
        ctrl.plan(A, B, dt, reference)

    person, profile, n_max = trial_person(human, track, seed, dt, human_params, time_limit)

    info = dict(info or {}, controller=ctrl.name, controller_params=ctrl.json_params(),
                reference_sha256=None if reference is None else reference.sha256,
                theta=getattr(ctrl, "theta_", 0.0), human=profile, human_params=person_params(person),
                **intent_info(person), seed=seed, dt=dt)
    return PreparedTrial(ctrl, person, n_max, info, track, reference, record, dt, t_start)


def begin_record(prep: PreparedTrial) -> None:
    """The recorder's ``begin`` (the trial's info, track, reference and plan), if the trial records."""
    if prep.record is not None:
        prep.record.begin(prep.info, prep.track, prep.reference, prep.controller)


def finish_trial(prep: PreparedTrial, buf: np.ndarray, n: int, reached: bool, limits,
                 log_view: LogView | None = None) -> TrialResult:
    """The trial's result from its ``n`` logged rows of ``buf``: the log, the plan as applied, the metrics.

    ``limits`` (LimitCounts): the device's counts.  ``log_view``: the view a recorder read the rows
    through while they were logged; without one (a batch of trials) the recorder gets its chunks now.
    """
    track, ctrl, person, record = prep.track, prep.controller, prep.person, prep.record
    if log_view is None:
        log_view = LogView(buf, track)
        log_view.rows = n
        if record is not None:
            _replay(record, log_view, n)
    log = log_view.arrays(n)
    log["track"] = track.polyline()
    # the reference and gains as applied (copies; the stationary gain past the horizon;
    # phase-aware plugins add phase and phase_rate)
    log.update(ctrl.applied(n))
    intended = getattr(person, "intended_pos", None)
    if intended is not None:   # where the person meant to be at each row (the trial file's intent_pos)
        log["intent_pos"] = intended[np.minimum(np.arange(n), len(intended) - 1)]
    true_phase = getattr(person, "true_phase", None)
    if true_phase is not None:   # the person's own phase, to judge a phase estimate against
        log["true_phase"] = true_phase[np.minimum(np.arange(n), len(true_phase) - 1)]
    metrics = trial_metrics(log, track, prep.dt, reached, limits, lateral=log_view.lateral(n))
    if record is not None:
        record.end(log_view.views(n, extra=log), metrics, complete=True)
    info = prep.info
    if "theta" in log:   # theta set online (adaptive-risk): the trial's mean, not the plan's start
        info = dict(info, theta=float(np.mean(log["theta"])))
    return TrialResult(log=log, metrics=metrics, info=info)


def trial_person(human, track: Track, seed: int, dt: float, human_params: dict | None = None,
                 time_limit: float | None = None):
    """The person of a trial and the trial's length in rows (also used by assistlab.trials.env).

    Parameters
    ----------
    human : str or ScriptedHuman
        A profile name, or a prepared human (profile ``"custom"``).
    track : Track
    seed : int
        Seeds the person's noise (``numpy.random.SeedSequence(seed)``).
    dt : float
        Control period, s.
    human_params : dict, optional
        Overrides of the profile's parameters; with a prepared human, an InputError.
    time_limit : float, optional
        s; default: the intended duration (the own pace, plus any time lost in pauses and hesitations) plus
        ``EXTRA_TIME``.

    Returns
    -------
    person : ScriptedHuman
    profile : str
    n_max : int
        Rows the trial may log: ``round(limit / dt) + 1``.
    """
    if isinstance(human, ScriptedHuman):
        if human_params:
            raise InputError(f"human_params {sorted(human_params)}: a prepared human has its parameters already")
        person, profile = human, "custom"
        duration = person.params.duration
    else:
        profile = human
        duration = intended_duration(human, np.random.SeedSequence(seed), **(human_params or {}))
    limit = float(time_limit) if time_limit is not None else duration + EXTRA_TIME
    if not (math.isfinite(limit) and 0 < limit <= MAX_TIME_LIMIT):
        if time_limit is None:     # the limit comes from the person: say so, not "got None"
            raise InputError(f"human '{profile}': a trial of duration {duration:g} s + {EXTRA_TIME:g} s would last "
                             f"longer than {MAX_TIME_LIMIT:g} s: give a duration up to "
                             f"{MAX_TIME_LIMIT - EXTRA_TIME:g} s (pauses included) or a time limit")
        raise InputError(f"time limit must be a number of seconds in (0, {MAX_TIME_LIMIT:g}], got {time_limit!r}")
    n_max = int(round(limit / dt)) + 1
    if not isinstance(human, ScriptedHuman):
        person = make_human(human, track, n_max, np.random.SeedSequence(seed), dt, **(human_params or {}))
    return person, profile, n_max


def _replay(record: Recorder, log_view: LogView, n: int) -> None:
    """The recorder's chunks of ``n`` rows already logged, as :func:`_run` sends them while they are."""
    chunk = record.chunk_steps
    if not chunk:
        return
    whole = (n // chunk) * chunk
    for k0 in range(0, whole, chunk):
        record.chunk(log_view.views(k0 + chunk), k0, k0 + chunk)
    record.chunk(log_view.views(n), whole, n, last=True)


def _run(kernel: Kernel, record: Recorder | None, log_view: LogView) -> int:
    """The kernel's ticks to the end, the recorder's chunk every ``chunk_steps`` rows; returns the rows logged."""
    chunk = record.chunk_steps if record is not None else 0
    flushed = 0
    while True:
        n = kernel.run(flushed + chunk if chunk else None)
        log_view.rows = n
        if chunk and n - flushed >= chunk:
            record.chunk(log_view.views(n), flushed, n)
            flushed = n
        if kernel.done:
            break
    if chunk:
        record.chunk(log_view.views(n), flushed, n, last=True)
    return n


class LogView:
    """The trial-file arrays as views of the first ``rows`` rows of the buffer.

    Parameters
    ----------
    buf : ndarray, shape (n_max, len(LOG_COLUMNS))
        The log buffer, filled row by row.
    track : Track
        For the lateral error of each row.
    """

    def __init__(self, buf, track: Track):
        self.buf = buf
        self.track = track
        self.rows = 0
        self._lateral = np.empty(buf.shape[0])
        self._projected = 0
        # an operator session's recorder thread and its frame loop may both ask
        self._lock = threading.Lock()

    def lateral(self, n: int) -> np.ndarray:
        """Signed lateral error to the centre line of rows < n, shape (n,), m.

        Each row is projected once, when first asked for (the recorder asks
        chunk by chunk during the trial, the metrics for all rows after it).
        """
        with self._lock:
            if n > self._projected:
                k0 = self._projected
                self._lateral[k0:n] = self.track.project(self.buf[k0:n, 1:3])[1]
                self._projected = n
        return self._lateral[:n]

    def arrays(self, n: int) -> dict:
        """The buffer's trial-file arrays (:data:`assistlab.trials.schema.BUFFER_ARRAYS`) of rows < n, copied."""
        b = self.buf[:n]
        return {key: b[:, cols].copy() for key, cols in BUFFER_ARRAYS.items()}

    def views(self, n: int, extra: dict | None = None) -> Rows:
        """Like :meth:`arrays` without the copies, plus ``lateral`` on first access (for the
        recorder: rows < n never change), plus the per-row trial arrays of ``extra`` (the
        finished log) that the buffer does not hold."""
        b = self.buf[:n]
        rows = Rows(self, n, **{key: b[:, cols] for key, cols in BUFFER_ARRAYS.items()})
        for key, value in (extra or {}).items():
            if key in TRIAL_ARRAYS and key not in rows:
                rows[key] = value
        return rows


class Rows(dict):
    """The trial arrays of the first ``n`` rows (views), and ``lateral`` once asked for.

    A recorder holds rows back and sends them in batches: the lateral error is
    projected only for the rows it sends, in a few large calls (a projection
    per 1000-row chunk would cost more than one of the whole log).  Read it as
    ``rows["lateral"]``: ``get``, ``in`` and ``dict(rows)`` see it only after that.
    """

    def __init__(self, view: LogView, n: int, **arrays):
        super().__init__(**arrays)
        self._view, self._n = view, n

    def __missing__(self, key):
        if key != "lateral":
            raise KeyError(key)
        self["lateral"] = lateral = self._view.lateral(self._n)
        return lateral
