"""Lab Streaming Layer: a trial's 1 kHz signals and the study's events, for LabRecorder (``--lsl``).

Two outlets (pylsl, the ``lsl`` extra: its wheel bundles liblsl):

- **signals** (type ``MoCap``, 1000 Hz, ``double64``): :data:`CHANNELS`, each with its
  label, unit and type in the stream's ``desc/channels`` metadata, as the XDF
  specification's channel meta-data lists them.  Row ``k`` of a trial is one sample,
  stamped ``t_begin + k dt`` with ``t_begin`` the LSL clock (``pylsl.local_clock``) when the
  trial's first row was taken, so samples are evenly spaced as the 1 kHz loop is; a
  headless trial, faster than real time, stamps them the same way (its samples come in
  bursts, its time stamps are the simulated clock's).  A trial on a device
  (``device trial``, ``play --device``) hands its rows over when it ends, with the host's
  arrival time of each tick's state (``host_time``): ``t_begin`` is then the device's tick 0
  on the host's clock, the earliest ``host_time[k] - k dt`` (the least delayed state's; a
  state arrives after its tick, never before).
- **events** (type ``Markers``, irregular rate, one ``string`` channel): one JSON object
  per event, e.g. ``{"event": "trial_start", "participant": "P01", "condition": "c",
  "block": 2, "trial": 5, ...}``; ``trial_end`` (with ``status`` and the metrics), and the
  study's own (``block_start``, ``questionnaire``, ``pause``, ``abort``, ``redo``,
  ``session_end``), stamped with the LSL clock when they happen (trial start and end: the
  time stamps of the trial's first and last sample).

LabRecorder, started before the session, finds both by name (``assistlab`` and
``assistlab-events``, source ids ``assistlab-<host>-<pid>`` plus ``-signals`` / ``-events``)
and writes them into one XDF file beside EEG or EMG streams; XDF keeps each stream's
clock offsets, so they are aligned afterwards.

:class:`LslTrialStream` is a trial recorder (:class:`assistlab.trials.loop.Recorder`);
:class:`Tee` hands the rows to it and to a Rerun recorder both.
"""

from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path

import numpy as np

from assistlab.models.basics.errors import InputError

#: the signal stream's channels: (label, unit, type, trial-log key, column or None)
CHANNELS = (
    ("pos_x", "m", "Position", "pos", 0), ("pos_y", "m", "Position", "pos", 1),
    ("vel_x", "m/s", "Velocity", "vel", 0), ("vel_y", "m/s", "Velocity", "vel", 1),
    ("force_human_x", "N", "Force", "force_human", 0), ("force_human_y", "N", "Force", "force_human", 1),
    ("force_robot_x", "N", "Force", "force_robot", 0), ("force_robot_y", "N", "Force", "force_robot", 1),
    ("phase", "s", "Phase", "phase", None),
    ("theta", "N^-2", "Parameter", "theta", None),
)
RATE = 1000.0          #: Hz, nominal rate of the signal stream (the loop's)
NAME = "assistlab"     #: name of the signal stream; the events' is NAME + "-events"
#: s the outlets stay open at close while a consumer is connected (liblsl has no flush: LslOutlets.close)
LINGER = 1.0
#: rows an outlet sends at a time (liblsl's chunk); the trial's own chunks are larger or equal
CHUNK = 50


def _pylsl():
    try:
        import pylsl
    except ImportError:
        raise InputError("--lsl needs pylsl: pip install 'assistlab[lsl]' (its wheel bundles liblsl)") from None
    return pylsl


def source_id() -> str:
    """``assistlab-<host>-<pid>``: the stem of the outlets' source ids (LabRecorder re-finds a restarted one)."""
    return f"{NAME}-{socket.gethostname()}-{os.getpid()}"


class LslOutlets:
    """The signal and event outlets, opened once per command.

    Parameters
    ----------
    name : str
        Stream name of the signals (the events': ``name + "-events"``).
    source : str, optional
        Source id stem (default :func:`source_id`).
    study : str, optional
        Written into both streams' metadata (``desc/study``).
    """

    def __init__(self, name: str = NAME, source: str | None = None, study: str | None = None):
        pylsl = _pylsl()
        self.pylsl = pylsl
        self.name = name
        self.source = source or source_id()
        info = pylsl.StreamInfo(name, "MoCap", len(CHANNELS), RATE, "double64", f"{self.source}-signals")
        desc = info.desc()
        channels = desc.append_child("channels")
        for label, unit, kind, _, _ in CHANNELS:
            ch = channels.append_child("channel")
            ch.append_child_value("label", label)
            ch.append_child_value("unit", unit)
            ch.append_child_value("type", kind)
        acq = desc.append_child("acquisition")
        acq.append_child_value("manufacturer", "assistlab")
        acq.append_child_value("model", "2-DoF point mass, 40 kg, 90 Ns/m, 1 kHz")
        if study:
            desc.append_child_value("study", study)
        self.signals = pylsl.StreamOutlet(info, CHUNK)
        ev = pylsl.StreamInfo(f"{name}-events", "Markers", 1, pylsl.IRREGULAR_RATE, "string", f"{self.source}-events")
        ev.desc().append_child_value("format", "one JSON object per sample: {\"event\": ..., ...}")
        if study:
            ev.desc().append_child_value("study", study)
        self.events = pylsl.StreamOutlet(ev)

    def now(self) -> float:
        """The LSL clock, s."""
        return self.pylsl.local_clock()

    def event(self, event: str, stamp: float | None = None, **fields) -> None:
        """Push one event: ``{"event": event, **fields}`` as JSON, stamped ``stamp`` (default now)."""
        # NumPy scalars (a study's ints, the metrics) as numbers; anything else JSON cannot hold as its str
        text = json.dumps({"event": event, **fields}, sort_keys=True,
                          default=lambda v: v.item() if isinstance(v, np.generic) else str(v))
        self.events.push_sample([text], self.now() if stamp is None else stamp)

    def push(self, rows: np.ndarray, stamp0: float, dt: float) -> None:
        """Push ``rows (n, len(CHANNELS))``, the first stamped ``stamp0``, one every ``dt``."""
        for i in range(0, rows.shape[0], CHUNK):
            block = np.ascontiguousarray(rows[i:i + CHUNK])
            stamps = stamp0 + (i + np.arange(block.shape[0])) * dt
            self.signals.push_chunk(block, stamps.tolist())

    def close(self, linger: float = LINGER) -> None:
        """Drop the outlets (inlets see the streams end), after ``linger`` s where a consumer is connected.

        liblsl has no flush: samples still queued to a consumer when its outlet is destroyed are
        lost (a trial's last 300 rows were, on a loaded machine), so the outlets stay open that long
        first.  Idempotent.
        """
        if self.signals is None:
            return
        if linger > 0 and (self.signals.have_consumers() or self.events.have_consumers()):
            time.sleep(linger)
        self.signals = self.events = None


def _phase_rows(controller, k0: int, k1: int, t: np.ndarray, dt: float) -> np.ndarray:
    """The plan's phase at rows ``k0:k1``: the estimate of a phase-aware plan, else the clock."""
    pf = getattr(controller, "phase_force_", None)
    updates = getattr(pf, "updates", None)
    if not updates:
        return t
    k = np.arange(k0, k1)
    ks = np.array([u[0] for u in updates], dtype=int)
    which = np.maximum(np.searchsorted(ks, k, side="right") - 1, 0)
    tau = np.array([u[1] for u in updates])[which]
    rate = np.array([u[2] for u in updates])[which]
    return tau + rate * (k - ks[which]) * dt       # the plan's own arithmetic (PhaseForce.applied)


class LslTrialStream:
    """A trial recorder that streams the rows to :class:`LslOutlets` as the loop hands them over.

    Parameters
    ----------
    outlets : LslOutlets
    chunk_steps : int
        Rows between the loop's hand-overs (operator sessions: 250, a quarter second).
    properties : dict, optional
        Keys added to the trial's ``trial_start`` event (participant, condition, block ...).
    """

    def __init__(self, outlets: LslOutlets, *, chunk_steps: int = 250, properties: dict | None = None):
        self.outlets = outlets
        self.chunk_steps = chunk_steps
        self.properties = dict(properties or {})
        self.sent = 0

    def begin(self, info: dict, track, reference, controller) -> None:
        self.info = {**info, **self.properties}
        self.dt = float(self.info.get("dt", 1e-3))
        self.theta = float(getattr(controller, "theta_", 0.0) or 0.0)
        self.controller = controller
        self.t_begin = self.outlets.now()
        # the LSL clock less time.monotonic (the same clock on Linux: liblsl's steady_clock), for host_time
        self._lsl_less_monotonic = self.t_begin - time.monotonic()
        self.sent = 0
        self.started = False

    def _start(self, log: dict) -> None:
        """The ``trial_start`` event, stamped as the first row, at the first rows handed over."""
        host_time = log.get("host_time")
        if host_time is not None and np.isfinite(host_time).any():
            self.t_begin = float(np.nanmin(host_time - log["t"])) + self._lsl_less_monotonic
        self.started = True
        keys = ("participant", "condition", "block", "trial_index", "stage", "repetition", "attempt", "controller")
        self.outlets.event("trial_start", self.t_begin, **{k: self.info[k] for k in keys if k in self.info},
                           theta=self.theta)

    def rows(self, log: dict, k0: int, k1: int) -> np.ndarray:
        """Rows ``k0:k1`` of the log as the stream's samples, ``(k1 - k0, len(CHANNELS))``."""
        out = np.empty((k1 - k0, len(CHANNELS)))
        t = np.asarray(log["t"][k0:k1], dtype=float)
        for j, (_, _, _, key, col) in enumerate(CHANNELS):
            if key == "theta":
                out[:, j] = self.theta
            elif key == "phase":
                out[:, j] = log["phase"][k0:k1] if "phase" in log else _phase_rows(self.controller, k0, k1, t, self.dt)
            else:
                out[:, j] = log[key][k0:k1, col]
        return out

    def chunk(self, log: dict, k0: int, k1: int, last: bool = False) -> None:
        if not self.started:
            self._start(log)
        if k1 > self.sent:
            self.outlets.push(self.rows(log, self.sent, k1), self.t_begin + self.sent * self.dt, self.dt)
            self.sent = k1

    def end(self, log: dict, metrics: dict | None, complete: bool) -> None:
        n = int(log["t"].shape[0])
        self.chunk(log, self.sent, n)
        self.outlets.event("trial_end", self.t_begin + max(n - 1, 0) * self.dt,
                           status="complete" if complete else "interrupted", rows=n,
                           **{k: self.info[k] for k in ("participant", "condition", "trial_index") if k in self.info},
                           metrics=dict(metrics or {}))


class Tee:
    """Hand a trial's rows to several recorders (a Rerun :class:`~assistlab.trials.recording.writer.Recorder`
    and an :class:`LslTrialStream`); ``frame`` goes to those that take frames.

    Parameters
    ----------
    *recorders
        Trial recorders; None entries are left out.
    path : Path, optional
        The recording file the caller names (a Rerun recorder's ``path`` by default).
    """

    def __init__(self, *recorders, path: Path | None = None):
        self.recorders = [r for r in recorders if r is not None]
        if not self.recorders:
            raise ValueError("Tee needs a recorder")
        self.chunk_steps = min(r.chunk_steps for r in self.recorders)
        framed = [r for r in self.recorders if hasattr(r, "frame")]
        if framed:
            self.frame = lambda k, jpeg: [r.frame(k, jpeg) for r in framed]
        paths = [r.path for r in self.recorders if getattr(r, "path", None) is not None]
        self.path = path if path is not None else (paths[0] if paths else None)

    def begin(self, info, track, reference, controller) -> None:
        for r in self.recorders:
            r.begin(info, track, reference, controller)

    def chunk(self, log, k0, k1, last=False) -> None:
        for r in self.recorders:
            r.chunk(log, k0, k1, last)

    def end(self, log, metrics, complete) -> None:
        first = None
        for r in self.recorders:       # every recorder closes, even if one fails
            try:
                r.end(log, metrics, complete)
            except Exception as exc:
                first = first or exc
        if first is not None:
            raise first


def with_lsl(recorder, outlets: LslOutlets | None, **properties):
    """``recorder`` alone, or teed with an :class:`LslTrialStream` of ``outlets`` (None: no LSL)."""
    if outlets is None:
        return recorder
    stream = LslTrialStream(outlets, chunk_steps=recorder.chunk_steps if recorder is not None else 250,
                            properties=properties)
    return stream if recorder is None else Tee(recorder, stream)
