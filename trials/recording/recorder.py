"""Rerun recording of one trial: the :class:`Recorder` that ``run_trial(record=...)`` drives.

Layout of a recording (DESIGN.md sec. 3, extended; timelines ``sim_time`` in
integer nanoseconds and ``tick``, the control step k):

====================================  =========  =====================================================
entity                                rate       content
====================================  =========  =====================================================
``/world``                            static     Transform3D mirroring y, so the 2D view (y down) shows y up
``/world/track``                      static     centre line (LineStrips2D)
``/world/corridor``                   static     left and right corridor edges
``/world/reference/mean``             static     reference mean position (when a reference is given)
``/world/reference/tube``             static     mean +- 2 sigma across the track (when a reference is given)
``/world/mass``                       ~60 Hz     the object (Points2D)
``/world/force/human``, ``/robot``    ~60 Hz     force arrows from the object, ``ARROW_SCALE`` m per N
``/signals/pos``, ``/signals/vel``    1 kHz      [x, y] m, [vx, vy] m/s
``/signals/force/human``, ``/robot``  1 kHz      [x, y] N, row k = force applied from k to k+1
``/signals/error``                    1 kHz      signed lateral error to the centre line, m
``/signals/ref/pos``, ``ref/vel``     1 kHz      the tracked reference mean (assisted trials)
``/signals/gain/pos``, ``gain/vel``   1 kHz      K[k] entries [x, y, xy, yx] (assisted trials), N/m, Ns/m
``/signals/var/pos``, ``var/vel``     1 kHz      diagonal of the predicted state covariance (with a reference)
``/signals/var/force``                1 kHz      diagonal of the predicted force covariance Sigma_eps, N^2
``/window/frame``                     10 Hz      the operator's window as drawn (JPEG; :mod:`assistlab.trials.recording.live`)
====================================  =========  =====================================================

``gain/pos`` holds ``[K[0,0], K[1,1], K[0,1], K[1,0]]`` and ``gain/vel``
``[K[0,2], K[1,3], K[0,3], K[1,2]]``: the x and y gains of the paper's Fig. 7
first, then the cross terms, so that the full ``gains (N,2,4)`` can be read back.

Recording properties (``/__properties/...``): ``trial`` (participant, condition,
controller, theta, seed, trial_index, human, dt, status, rows, info_json),
``track`` (the Track's parameters, so the centre line is rebuilt exactly) and,
at the end, ``metrics``.  ``status`` is ``"running"`` from :meth:`Recorder.begin`,
``"complete"`` after a finished trial and ``"interrupted"`` after an exception,
Ctrl-C or the end of the trial's process (see Faults).

Where the work happens: this module is the trial's side and never imports
``rerun``.  The loop hands the log over every ``chunk_steps`` rows; the
Recorder copies the rows into shared memory once ``batch_steps`` rows wait or
``max_wait`` s have passed since the last hand-over, and tells this process's
recorder process (:mod:`assistlab.trials.recording.service`, started with the first
Recorder), which writes them with :mod:`assistlab.trials.recording.writer` on another core:
all 1 kHz signals of a batch as one Arrow record batch (per-row ``rr.log``
would cost more than the trial itself).  The trial pays for the copy and, at
the end, for the wait until the file's last rows and footer are written
(``assistlab.trials.benchmarks.recording`` measures it).

Faults: an exception or Ctrl-C reaches :meth:`Recorder.end`, which hands over
the rest, marks the trial ``interrupted`` and waits for the file to be closed.
A killed trial process loses only the rows not yet handed over: the recorder
process notices, closes the file as ``interrupted`` and writes its footer.  If
both are killed, the file keeps every batch written before (``assistlab.trials.recording.reader`` also
reads a file cut inside a message), still marked ``running``, without footer.
A failure in the recorder process (it died, or Rerun refused something) is
raised in the trial as :class:`assistlab.trials.recording.service.RecordingError`.
"""

from __future__ import annotations

import json
import os
import re
import sys
import time
import uuid
import zlib
from pathlib import Path

import numpy as np

from assistlab.models.errors import InputError
from assistlab.trials.recording import service as recorder_service

#: rows between the loop's calls of :meth:`Recorder.chunk` (1 s at 1 kHz)
CHUNK_STEPS = 1000
#: rows held back at most before they are sent
BATCH_STEPS = 2000
#: s; rows are sent at the next chunk once this long has passed since the last send
MAX_WAIT = 0.5
#: display rate of the world entities, Hz
DISPLAY_RATE = 60.0
#: length of a force arrow per newton, m/N (as in the window: a typical 4 N is 8 mm, twice the
#: object's radius; 100 N, the sensor limit, is 20 cm)
ARROW_SCALE = 2e-3
#: radius of the drawn object, m
MASS_RADIUS = 0.004
#: application id of recordings outside a study
APP_ID = "assistlab"

#: entity -> (series names, unit) of every 1 kHz signal
SIGNALS = {
    "/signals/pos": (("x", "y"), "m"),
    "/signals/vel": (("x", "y"), "m/s"),
    "/signals/force/human": (("human x", "human y"), "N"),
    "/signals/force/robot": (("robot x", "robot y"), "N"),
    "/signals/error": (("lateral",), "m"),
    "/signals/ref/pos": (("x", "y"), "m"),
    "/signals/ref/vel": (("x", "y"), "m/s"),
    "/signals/gain/pos": (("x", "y", "xy", "yx"), "N/m"),
    "/signals/gain/vel": (("x", "y", "xy", "yx"), "Ns/m"),
    "/signals/var/pos": (("x", "y"), "m^2"),
    "/signals/var/vel": (("x", "y"), "m^2/s^2"),
    "/signals/var/force": (("x", "y"), "N^2"),
}

#: columns of K (2, 4) logged in gain/pos and gain/vel, as (row, col) index lists
_GAIN_POS = ([0, 1, 0, 1], [0, 1, 1, 0])
_GAIN_VEL = ([0, 1, 0, 1], [2, 3, 3, 2])

#: the plan's 1 kHz signals: entity -> (schedule, its columns), from the schedules ``mean``
#: (the controller's ``mean_``, (T, 4)), ``K`` (``K_`` flattened row-major, (T-1, 8)),
#: ``state_var`` and ``force_var`` (the diagonals of the reference's ``cov`` and ``force_cov``)
PLAN_SIGNALS = {
    "/signals/ref/pos": ("mean", [0, 1]),
    "/signals/ref/vel": ("mean", [2, 3]),
    "/signals/gain/pos": ("K", [4 * r + c for r, c in zip(*_GAIN_POS)]),
    "/signals/gain/vel": ("K", [4 * r + c for r, c in zip(*_GAIN_VEL)]),
    "/signals/var/pos": ("state_var", [0, 1]),
    "/signals/var/vel": ("state_var", [2, 3]),
    "/signals/var/force": ("force_var", [0, 1]),
}

#: trial properties taken from run_trial's info (``trial`` is an alias of ``trial_index``)
PROPERTY_KEYS = ("participant", "condition", "controller", "theta", "seed", "trial_index", "human",
                 "study", "phase", "repetition", "dt")


def app_id_for(study: str | None) -> str:
    """Application id of the recordings of one study (all trials of a study share it).

    ``assistlab-<study>``, with characters other than letters, digits, ``_`` and
    ``-`` replaced by ``_`` (Rerun rewrites ``/`` and ``.`` in application ids into
    ``-`` plus a hash).
    """
    if not study:
        return APP_ID
    return f"{APP_ID}-{re.sub(r'[^A-Za-z0-9_-]', '_', str(study))}"


def display_available() -> bool:
    """Whether a viewer window can open here (an X11 or Wayland display on Linux)."""
    if sys.platform.startswith("linux"):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


#: the port rerun's viewers and ``rr.GrpcSink()`` use by default
VIEWER_PORT = 9876


def viewer_listening(port: int = VIEWER_PORT) -> bool:
    """Whether something accepts connections on ``127.0.0.1:port`` (a running Rerun viewer)."""
    import socket

    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.2):
            return True
    except OSError:
        return False


def check_live() -> None:
    """Raise InputError unless ``--live`` can stream: to a viewer listening on the default port,
    or to one it spawns, which needs a display."""
    if not viewer_listening() and not display_available():
        raise InputError(f"--live needs a Rerun viewer: none listens on port {VIEWER_PORT}, and "
                         "without a display (DISPLAY and WAYLAND_DISPLAY are unset) none can be opened; "
                         "start one elsewhere (e.g. python -m rerun_cli --headless) or drop --live")


def default_blueprint(window: bool = False):
    """The world view beside Fig. 7-style time series (gains, variances, forces, error).

    ``window=True`` adds a tab with ``/window/frame``, the operator's window as drawn.
    """
    import rerun.blueprint as rrb

    def series(origin, name):
        return rrb.TimeSeriesView(origin=origin, name=name)

    # y is mirrored by the Transform3D on /world, hence the negative y range
    world = rrb.Spatial2DView(origin="/", contents="/world/**", name="world",
                              visual_bounds=rrb.VisualBounds2D(x_range=[-0.06, 0.16], y_range=[-0.23, 0.03]))
    if window:
        world = rrb.Tabs(world, rrb.Spatial2DView(origin="/window", name="window"))
    return rrb.Blueprint(
        rrb.Horizontal(
            world,
            rrb.Vertical(
                series("/signals/gain/pos", "position gain"),
                series("/signals/var/pos", "position variance"),
                series("/signals/gain/vel", "velocity gain"),
                series("/signals/var/vel", "velocity variance"),
                series("/signals/var/force", "force variance"),
                rrb.Tabs(series("/signals/force", "forces"), series("/signals/pos", "position"),
                         series("/signals/vel", "velocity")),
                series("/signals/error", "lateral error"),
            ),
            column_shares=[2, 3],
        ),
        collapse_panels=False,
    )


#: namespace of the derived recording ids (uuid5)
_ID_NAMESPACE = uuid.uuid5(uuid.NAMESPACE_DNS, "assistlab.recording")


def default_recording_id(app_id: str, info: dict, track=None, reference=None, controller=None) -> str:
    """A recording id that is a function of the trial: uuid5 over its canonical description.

    The description is the canonical JSON (sorted keys) of the app id, the
    trial's ``info`` (controller, theta, human and its parameters, seed, dt,
    properties such as participant and trial index), the track's parameters,
    the SHA-256 digest of the reference's arrays (once per reference), the
    controller's class and parameters (:func:`controller_config`) and CRC-32s
    of its planned schedule (``K_``, ``mean_``, ``ff_``).  A value JSON cannot
    hold stands as its type's name, never as a ``repr`` with a memory address.  Identical trials get one id, so
    re-running a trial yields the same recording id; trials that differ in any
    of these get different ids, so the viewer never merges them.

    Returns
    -------
    str
        32 hex digits.
    """
    doc = {"app_id": app_id, "info": info}
    if track is not None:
        doc["track"] = {k: getattr(track, k) for k in ("stem", "radius", "tail", "width", "duration")}
    if reference is not None:
        # a study records many trials of one reference: hash its ~3 MB once
        doc["reference"] = _reference_digest(reference)
    if controller is not None:
        doc["controller"] = controller_config(controller)
        # CRC-32 of the schedule (~0.3 ms, a seventh of SHA-256 here): plans that differ by
        # something the parameters do not show (a private attribute, the plant) still differ
        doc["plan_crc32"] = [None if a is None else (a.shape, zlib.crc32(np.ascontiguousarray(a)))
                             for a in (getattr(controller, k, None) for k in ("K_", "mean_", "ff_"))]
    text = json.dumps(doc, default=_id_json, sort_keys=True, separators=(",", ":"))
    return uuid.uuid5(_ID_NAMESPACE, text).hex


def controller_config(controller) -> dict:
    """The controller's class and the parameters it was configured with.

    Plugins follow scikit-learn's convention: parameters are public attributes
    set in ``__init__``, learned state ends in ``_`` (``K_``, ``theta_``), so
    the public, non-callable attributes are the configuration.  Hashing them
    costs microseconds where hashing the planned schedule (1-2 MB) cost ~1 ms.
    """
    params = {k: v for k, v in vars(controller).items()
              if not k.startswith("_") and not k.endswith("_") and not callable(v)}
    cls = type(controller)
    return {"class": f"{cls.__module__}.{cls.__qualname__}", "params": params}


class Recorder:
    """Write one trial into a Rerun ``.rrd`` while it runs (the ``assistlab.trials.loop.Recorder`` protocol).

    The rows go to this process's recorder process (:mod:`assistlab.trials.recording.service`),
    which writes the file beside the trial; :meth:`end` returns once the file is
    closed, with its footer.

    Parameters
    ----------
    path : path-like
        The ``.rrd`` file to write (overwritten).
    app_id : str
        Rerun application id; all trials of a study share one (:func:`app_id_for`).
    recording_id : str, optional
        Unique per trial.  Default: derived in :meth:`begin` from the app id and
        what makes the trial (:func:`default_recording_id`), so the same trial
        run twice gets the same id, and another trial another one.
    live : bool
        Also stream to the Rerun viewer listening on port ``VIEWER_PORT``, or to
        one spawned there (which needs a display).
    chunk_steps : int
        Rows between the loop's calls of :meth:`chunk`.
    batch_steps, max_wait : int, float
        Rows are handed over once ``batch_steps`` of them wait or ``max_wait`` s
        have passed since the last hand-over (checked at every chunk), so a killed
        trial loses at most ``batch_steps`` rows, and a real-time session at most
        about ``chunk_steps`` rows.
    properties : dict, optional
        Extra trial properties (participant, condition, trial_index, ...); they
        override the keys of the same name in run_trial's ``info``.

    Attributes
    ----------
    path : Path
    rows_sent : int
        Rows of the trial log handed to the recorder so far (after :meth:`end`:
        the rows in the file).
    status : str
        ``"new"``, ``"running"``, ``"complete"`` or ``"interrupted"``.
    """

    #: add the operator window's tab (``/window/frame``) to the blueprint
    window_view = False

    def __init__(self, path, *, app_id: str = APP_ID, recording_id: str | None = None, live: bool = False,
                 chunk_steps: int = CHUNK_STEPS, batch_steps: int = BATCH_STEPS, max_wait: float = MAX_WAIT,
                 properties: dict | None = None):
        self.path = Path(path)
        if self.path.suffix != ".rrd":
            raise InputError(f"{self.path}: a recording file must end in .rrd")
        if self.path.is_dir():
            raise InputError(f"{self.path}: is a folder, expected a .rrd file")
        folder = self.path.parent if str(self.path.parent) else Path(".")
        if not folder.is_dir() or not os.access(folder, os.W_OK):
            raise InputError(f"{self.path}: folder {folder} does not exist or is not writable")
        for name, value in (("chunk_steps", chunk_steps), ("batch_steps", batch_steps)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InputError(f"{name} must be a positive integer, got {value!r}")
        if not (isinstance(max_wait, (int, float)) and max_wait >= 0):
            raise InputError(f"max_wait must be a non-negative number of seconds, got {max_wait!r}")
        if live:
            check_live()
        self.app_id = app_id
        #: None until :meth:`begin` derives it, unless given
        self.recording_id = recording_id or None
        self.live = bool(live)
        self.chunk_steps = chunk_steps
        self.batch_steps = batch_steps
        self.max_wait = float(max_wait)
        self._last_send = time.monotonic()
        self.properties = dict(properties or {})
        self.rows_sent = 0
        self.status = "new"
        self._token = None
        # started now, so that it starts up while the controller plans
        self._service = recorder_service.get()

    # -- protocol ---------------------------------------------------------------
    def begin(self, info: dict, track, reference, controller) -> None:
        """Open the file: the static scene, the properties and the series styles go first."""
        self.info = dict(info)
        self.info.update(self.properties)
        self.track = track
        dt = float(self.info.get("dt", 1e-3))
        if self.recording_id is None:
            self.recording_id = default_recording_id(self.app_id, self.info, track, reference, controller)
        track_params = {k: getattr(track, k) for k in ("stem", "radius", "tail", "width", "duration")}
        tube_key = tube = None
        if reference is not None:
            tube_key = (_reference_digest(reference), tuple(sorted(track_params.items())))
            tube = cached(("tube", id(reference), track), lambda: (reference, reference_tube(reference, track)))
        plan = self._plan_arrays(reference, controller)
        self._plan_paths = tuple(path for path, (source, _) in PLAN_SIGNALS.items() if source in plan)
        properties, name = self._properties()
        spec = {"path": str(self.path), "app_id": self.app_id, "recording_id": self.recording_id,
                "live": self.live, "window_view": self.window_view, "dt": dt, "properties": properties,
                "name": name, "track": track_params, "tube_key": tube_key, "tube": tube,
                "plan_paths": self._plan_paths}
        self._service = recorder_service.get()
        self._token = self._service.open(spec, plan)
        self._last_send = time.monotonic()
        self.rows_sent = 0
        self.status = "running"

    def chunk(self, log: dict, k0: int, k1: int, last: bool = False) -> None:
        """New rows ``k0:k1``: hand over every row not yet handed over, unless they are few and recent.

        Rows are held back while fewer than ``batch_steps`` wait and the last
        hand-over is less than ``max_wait`` s ago: a scripted trial (hundreds of
        times faster than real time) then goes out in a few large batches, which
        cost Rerun far less than many small ones, while a real-time session sends
        every chunk.  ``last=True`` (the trial has ended) hands over the rest at once.
        A failure of the recorder so far is raised here (RecordingError).
        """
        if self._token is None or k1 <= self.rows_sent:
            return
        if (last or k1 - self.rows_sent >= self.batch_steps
                or time.monotonic() - self._last_send >= self.max_wait):
            try:
                message = self._service.error(self._token)
                if message is None:
                    self._hand_over(self._token, log, self.rows_sent, k1)
            except recorder_service.RecordingError as exc:
                message = str(exc)
            if message is not None:
                raise recorder_service.RecordingError(f"{self.path}: {message}")

    def _hand_over(self, token: int, log: dict, k0: int, k1: int) -> None:
        if k1 > k0:
            self._service.rows(token, k0, k1, log)
            self.rows_sent = k1
        self._last_send = time.monotonic()

    def end(self, log: dict, metrics: dict | None, complete: bool) -> None:
        """Hand over the rows not yet handed over, the final status and the metrics; wait until
        the file is closed.

        Never raises on behalf of the recording when the trial itself failed: the
        trial's exception is the one that matters.
        """
        if self._token is None:
            return
        token, self._token = self._token, None
        status = "complete" if complete else "interrupted"
        try:
            n = int(log["t"].shape[0])
            try:
                if n > self.rows_sent:
                    self._hand_over(token, log, self.rows_sent, n)
            except Exception:
                # the rest did not go over (no room for it, say): close with what did
                status = "interrupted"
                if complete:
                    self._service.close(token, status, None)
                    raise
            self.status = status
            self.rows_sent = self._service.close(token, status, metrics)
        except recorder_service.RecordingError as exc:
            self.status = "interrupted"
            if complete:
                raise recorder_service.RecordingError(f"{self.path}: {exc}") from None
        except Exception:
            self.status = "interrupted"
            if complete:
                raise

    def send_jpeg(self, entity: str, k: int, jpeg: bytes) -> bool:
        """Log one JPEG image (``rr.EncodedImage``) under ``entity`` at step ``k``.

        At ``sim_time = k dt`` and ``tick = k``, beside the signals.  Sends nothing
        and returns False while the file is not open (before :meth:`begin`, after
        :meth:`end`) or the recorder has no room for it (it is behind); returns True once
        handed over.
        """
        token = self._token
        if token is None:
            return False
        # dropped while the recorder is behind: a frame is not worth blocking the trial for
        return self._service.send(("jpeg", token, entity, int(k), bytes(jpeg)), unless_full=True)

    # -- helpers ----------------------------------------------------------------
    def _plan_arrays(self, reference, controller) -> dict:
        """The schedules of the plan's 1 kHz signals (``PLAN_SIGNALS``): name -> (T, width) array.

        They do not depend on the trial's motion; the recorder takes each
        batch's rows from them, holding the last row past the end, as the loop does.
        """
        K = getattr(controller, "K_", None)
        mean = getattr(controller, "mean_", None)
        plan = {}
        if mean is not None and mean.shape[0]:
            plan["mean"] = mean
        if K is not None and K.shape[0]:
            plan["K"] = K.reshape(K.shape[0], -1)
        if reference is not None:
            plan["state_var"] = np.diagonal(reference.cov, axis1=1, axis2=2)
            plan["force_var"] = np.diagonal(reference.force_cov, axis1=1, axis2=2)
        return plan

    def _properties(self) -> tuple[dict, str]:
        """The ``trial`` property's values (str, int64 or float64 each) and the recording's name."""
        info = self.info
        props = {}
        if "trial_index" not in info and "trial" in info:
            info["trial_index"] = info["trial"]
        for key in PROPERTY_KEYS:
            value = info.get(key)
            if value is None:
                continue
            if isinstance(value, (bool, np.bool_)):
                value = str(bool(value)).lower()
            elif isinstance(value, (int, np.integer)):
                value = np.int64(value)
            elif isinstance(value, (float, np.floating)):
                value = np.float64(value)
            else:
                value = str(value)
            props[key] = value
        props["status"] = "running"
        props["info_json"] = json.dumps(info, default=_json_default, sort_keys=True)
        name = " ".join(str(info[k]) for k in ("participant", "condition") if info.get(k) is not None)
        label = f"{name} {info['controller']}".strip()
        if info.get("trial_index") is not None:
            label += f" #{info['trial_index']}"
        return props, f"{label} seed {info.get('seed', '?')}"

    def signal_paths(self) -> list[str]:
        """The ``/signals/...`` entities this trial records (known after :meth:`begin`)."""
        return ["/signals/pos", "/signals/vel", "/signals/force/human", "/signals/force/robot",
                "/signals/error", *self._plan_paths]


# -- cached per reference: a study records many trials of one track and a few references --

_CACHE: dict = {}
_CACHE_SIZE = 16


def cached(key, build):
    """``build()`` returns a tuple whose last item is the value; the rest keeps keyed objects alive
    (so that an ``id()`` in a key is not reused while cached)."""
    if key not in _CACHE:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = build()
    return _CACHE[key][-1]


def _reference_digest(reference) -> str:
    """SHA-256 over the reference's arrays (dtype, shape, bytes), once per reference."""
    import hashlib

    def digest():
        h = hashlib.sha256()
        for a in (reference.t, reference.mean, reference.cov, reference.force_mean, reference.force_cov):
            a = np.ascontiguousarray(a)
            h.update(str((a.dtype.str, a.shape)).encode())
            h.update(a.tobytes())
        return reference, h.hexdigest()
    return cached(("digest", id(reference)), digest)


def reference_tube(reference, track, every: int = 10) -> tuple[np.ndarray, list[np.ndarray]]:
    """The reference mean path and its 2-sigma tube across the track.

    The half-width at step k is ``2 sqrt(n' S_k n)`` with ``S_k`` the predicted
    position covariance and ``n`` the track's normal at the mean's projection
    (the mean's own direction is undefined where it stands still).

    Returns
    -------
    mean : ndarray, shape (M, 2)
        Every ``every``-th mean position, m.
    tube : list of two ndarray (M, 2)
        Left and right edges, m.
    """
    idx = np.arange(0, reference.T, every)
    if idx[-1] != reference.T - 1:
        idx = np.append(idx, reference.T - 1)
    mean = reference.mean[idx, 0:2]
    s, _ = track.project(mean)
    n = track.normal(s)
    S = reference.cov[idx, 0:2, 0:2]
    half = 2.0 * np.sqrt(np.maximum(np.einsum("ki,kij,kj->k", n, S, n), 0.0))
    return mean, [mean + half[:, None] * n, mean - half[:, None] * n]


def _id_json(value):
    """JSON for a recording id: like :func:`_json_default`, but the same in every process."""
    if isinstance(value, (np.ndarray, np.generic)):
        return _json_default(value)
    cls = type(value)
    return f"<{cls.__module__}.{cls.__qualname__}>"


def _json_default(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return str(value)
