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
``/window/frame``                     10 Hz      the operator's window as drawn (JPEG; :mod:`trials.operator_recording`)
====================================  =========  =====================================================

``gain/pos`` holds ``[K[0,0], K[1,1], K[0,1], K[1,0]]`` and ``gain/vel``
``[K[0,2], K[1,3], K[0,3], K[1,2]]``: the x and y gains of the paper's Fig. 7
first, then the cross terms, so that the full ``gains (N,2,4)`` can be read back.

Recording properties (``/__properties/...``): ``trial`` (participant, condition,
controller, theta, seed, trial_index, human, dt, status, rows, info_json),
``track`` (the Track's parameters, so the centre line is rebuilt exactly) and,
at the end, ``metrics``.  ``status`` is ``"running"`` from :meth:`Recorder.begin`,
``"complete"`` after a finished trial and ``"interrupted"`` after an exception or
Ctrl-C; a killed process leaves ``"running"`` and a file without footer.

Cost and safety: the loop hands over the log every ``chunk_steps`` rows; the
rows go out as columns (per-row ``rr.log`` would cost more than the trial
itself), all signals of a batch in one Arrow record batch, once ``batch_steps``
rows wait or ``max_wait`` s have passed since the last send.  Rerun writes them
to the file in the background, so a killed process keeps every batch sent
before it died (``trials.rrd`` also reads a file cut inside a message); an
exception or Ctrl-C reaches :meth:`Recorder.end`, which sends the rest, marks
the trial ``interrupted`` and closes the file.  ``trials.benchmarks.recording``
measures the overhead.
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

from models.errors import InputError
from trials import rerun_streams

#: rows between the loop's calls of :meth:`Recorder.chunk` (1 s at 1 kHz)
CHUNK_STEPS = 1000
#: rows held back at most before they are sent
BATCH_STEPS = 5000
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

# the forces view holds human and robot together: their own names and hues, those of the
# operator window's arrows (app.window.COLORS), x full and y lighter
_HUMAN = (64, 214, 230)
_ROBOT = (255, 122, 72)
_COLORS = {"x": (31, 119, 180), "y": (214, 39, 40), "xy": (150, 150, 150), "yx": (90, 90, 90),
           "lateral": (44, 160, 44), "human x": _HUMAN, "human y": (170, 240, 248),
           "robot x": _ROBOT, "robot y": (255, 190, 160)}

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
    import hashlib

    def digest(*arrays) -> str | None:
        present = [np.ascontiguousarray(a) for a in arrays if a is not None]
        if not present:
            return None
        h = hashlib.sha256()
        for a in present:
            h.update(str((a.dtype.str, a.shape)).encode())
            h.update(a.tobytes())
        return h.hexdigest()

    doc = {"app_id": app_id, "info": info}
    if track is not None:
        doc["track"] = {k: getattr(track, k) for k in ("stem", "radius", "tail", "width", "duration")}
    if reference is not None:
        # a study records many trials of one reference: hash its ~3 MB once
        doc["reference"] = _cached(("digest", id(reference)), lambda: (reference, digest(
            reference.t, reference.mean, reference.cov, reference.force_mean, reference.force_cov)))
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
    """Write one trial into a Rerun ``.rrd`` while it runs (the ``trials.loop.Recorder`` protocol).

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
        Rows are sent once ``batch_steps`` of them wait or ``max_wait`` s have
        passed since the last send (checked at every chunk), so a killed process
        loses at most ``batch_steps`` rows, and in a real-time session at most
        about ``chunk_steps`` rows.
    properties : dict, optional
        Extra trial properties (participant, condition, trial_index, ...); they
        override the keys of the same name in run_trial's ``info``.

    Attributes
    ----------
    path : Path
    rows_sent : int
        Rows of the trial log written so far.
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
        self._rec = None

    # -- protocol ---------------------------------------------------------------
    def begin(self, info: dict, track, reference, controller) -> None:
        """Open the file and write the static scene, the properties and the series styles."""
        import rerun as rr

        self._rr = rr
        self.info = dict(info)
        self.info.update(self.properties)
        self.track = track
        self.dt = float(self.info.get("dt", 1e-3))
        self._dt_ns = int(round(self.dt * 1e9))
        self._stride = max(1, int(round(1.0 / (DISPLAY_RATE * self.dt))))
        if self.recording_id is None:
            self.recording_id = default_recording_id(self.app_id, self.info, track, reference, controller)
        sinks = [rr.FileSink(self.path)]
        if self.live:
            if not viewer_listening():
                # before the sink connects (what it sends to no listener is lost); rr.spawn does
                # nothing without an enabled recording, and this project never makes a global
                # one (rr.init): a throwaway stream stands in (released with the others)
                from trials.viewer_shot import viewer_executable

                rr.spawn(connect=False, port=VIEWER_PORT, recording=rr.RecordingStream(self.app_id),
                         executable_path=viewer_executable())
            sinks.append(rr.GrpcSink())
        window = self.window_view
        rec = rerun_streams.open_stream(self.app_id, self.recording_id, sinks, ("window", window),
                                        lambda: default_blueprint(window=window))
        self._rec = rec
        self._last_send = time.monotonic()
        self.rows_sent = 0
        self.status = "running"
        import pyarrow as pa

        self._pa = pa
        self._scalars = rr.Scalars.descriptor_scalars()
        self._positions = rr.Points2D.descriptor_positions()
        self._origins = rr.Arrows2D.descriptor_origins()
        self._vectors = rr.Arrows2D.descriptor_vectors()
        self._vec2_type = rr.components.Position2DBatch([[0.0, 0.0]]).as_arrow_array().type
        self._offsets = {}

        try:
            self._plan_arrays(reference, controller)
            self._send_properties()
            self._send_static(track, reference)
        except BaseException:
            # the loop calls end() only once the trial runs: close the file here
            self._rec = None
            rec.disconnect()
            del rec
            rerun_streams.release_closed_streams()
            raise

    def chunk(self, log: dict, k0: int, k1: int, last: bool = False) -> None:
        """New rows ``k0:k1``: send every row not yet sent, unless they are few and recent.

        Rows are held back while fewer than ``batch_steps`` wait and the last send
        is less than ``max_wait`` s ago: a scripted trial (hundreds of times faster
        than real time) then goes out in a few large batches, which costs far less
        than many small ones, while a real-time session sends every chunk.
        ``last=True`` (the trial has ended) sends the rest at once.
        """
        if self._rec is None or k1 <= self.rows_sent:
            return
        if (last or k1 - self.rows_sent >= self.batch_steps
                or time.monotonic() - self._last_send >= self.max_wait):
            self._send_rows(log, self.rows_sent, k1)

    def _send_rows(self, log: dict, k0: int, k1: int) -> None:
        """Send rows ``k0:k1`` of the log (every signal, and the world at display rate).

        One Arrow record batch carries all 1 kHz signals of the chunk and one the
        world entities: Rerun splits each into one chunk per entity (the
        ``rerun:*`` field metadata name entity, archetype and component), at a
        fraction of the cost of one ``send_columns`` call per entity.
        """
        if self._rec is None or k1 <= k0:
            return
        pa, rec = self._pa, self._rec
        ticks = np.arange(k0, k1, dtype=np.int64)
        pos = log["pos"][k0:k1]
        columns = []
        for path, block in self._signal_blocks(log, k0, k1, pos):
            block = np.ascontiguousarray(block, dtype=np.float64)
            width = 1 if block.ndim == 1 else block.shape[1]
            columns.append((path, self._scalars, pa.array(block.reshape(-1), type=pa.float64()), width))
        rec.send_record_batch(self._batch(ticks, columns), index=["sim_time", "tick"])
        # world entities at display rate: the rows k with k % stride == 0
        first = -(-k0 // self._stride) * self._stride
        if first < k1:
            rows = np.arange(first, k1, self._stride)
            sel = rows - k0
            p = self._vec2(pos[sel])
            columns = [("/world/mass", self._positions, p, 1), ("/world/force/human", self._origins, p, 1),
                       ("/world/force/robot", self._origins, p, 1)]
            for name, key in (("human", "force_human"), ("robot", "force_robot")):
                vectors = self._vec2(ARROW_SCALE * log[key][k0:k1][sel])
                columns.append((f"/world/force/{name}", self._vectors, vectors, 1))
            rec.send_record_batch(self._batch(rows, columns), index=["sim_time", "tick"])
        self.rows_sent = k1
        self._last_send = time.monotonic()

    def _vec2(self, xy: np.ndarray):
        """(n, 2) -> the arrow array of n Vec2D (float32, as the viewer stores positions)."""
        pa = self._pa
        flat = pa.array(np.ascontiguousarray(xy, dtype=np.float32).reshape(-1), type=pa.float32())
        return pa.FixedSizeListArray.from_arrays(flat, type=self._vec2_type)

    def _batch(self, ticks: np.ndarray, columns):
        """A record batch: the ``sim_time`` (int ns) and ``tick`` timelines, then one list column per
        (entity, component descriptor, flat values, instances per row)."""
        pa = self._pa
        n = ticks.shape[0]
        arrays = [pa.array(ticks * self._dt_ns, type=pa.int64()).view(pa.duration("ns")),
                  pa.array(ticks, type=pa.int64())]
        fields = _timeline_fields()
        for path, descriptor, values, width in columns:
            key = (width, n)
            if key not in self._offsets:
                self._offsets[key] = pa.array(np.arange(0, width * n + 1, width, dtype=np.int32))
            arrays.append(pa.ListArray.from_arrays(self._offsets[key], values))
            fields.append(_component_field(path, descriptor, values.type))
        return pa.RecordBatch.from_arrays(arrays, schema=pa.schema(fields))

    def end(self, log: dict, metrics: dict | None, complete: bool) -> None:
        """Send the rows not yet sent, the final status and the metrics; close the file.

        Never raises on behalf of the recording when the trial itself failed: the
        trial's exception is the one that matters.
        """
        if self._rec is None:
            return
        rec = self._rec
        try:
            n = int(log["t"].shape[0])
            if n > self.rows_sent:
                self._send_rows(log, self.rows_sent, n)
            self.status = "complete" if complete else "interrupted"
            rr = self._rr
            chunks = [_property(rr, "trial", {"status": self.status, "rows": np.int64(self.rows_sent)})]
            if metrics:
                chunks.append(_property(rr, "metrics", {k: float(v) for k, v in metrics.items()}))
            rec.send_chunks(chunks)
        except Exception:
            if complete:
                raise
        finally:
            self._rec = None
            rec.disconnect()
            del rec
            rerun_streams.release_closed_streams()

    def send_jpeg(self, entity: str, k: int, jpeg: bytes) -> bool:
        """Log one JPEG image (``rr.EncodedImage``) under ``entity`` at step ``k``.

        At ``sim_time = k dt`` and ``tick = k``, beside the signals.  Sends nothing
        and returns False while the file is not open (before :meth:`begin`, after
        :meth:`end`); returns True once sent.
        """
        if self._rec is None:
            return False
        rr = self._rr
        ticks = np.array([k], dtype=np.int64)
        index = [rr.TimeColumn("sim_time", duration=(ticks * self._dt_ns).astype("timedelta64[ns]")),
                 rr.TimeColumn("tick", sequence=ticks)]
        self._rec.send_columns(entity, index, rr.EncodedImage.columns(blob=[jpeg], media_type=["image/jpeg"]))
        return True

    # -- helpers ----------------------------------------------------------------
    def _plan_arrays(self, reference, controller) -> None:
        """Where the plan's 1 kHz signals come from: ``path -> (source, take)``.

        They do not depend on the trial's motion; each batch takes its rows of
        the source (a view, no copy) and ``take`` picks the signal's columns.
        Past the source's end the last row is held, as the loop does.
        """
        K = getattr(controller, "K_", None)
        mean = getattr(controller, "mean_", None)
        plan = {}
        if mean is not None and mean.shape[0]:
            plan["/signals/ref/pos"] = (mean, lambda m: m[:, 0:2])
            plan["/signals/ref/vel"] = (mean, lambda m: m[:, 2:4])
        if K is not None and K.shape[0]:
            plan["/signals/gain/pos"] = (K, lambda g: g[:, _GAIN_POS[0], _GAIN_POS[1]])
            plan["/signals/gain/vel"] = (K, lambda g: g[:, _GAIN_VEL[0], _GAIN_VEL[1]])
        if reference is not None:
            state = np.diagonal(reference.cov, axis1=1, axis2=2)          # views, not copies
            plan["/signals/var/pos"] = (state, lambda v: v[:, 0:2])
            plan["/signals/var/vel"] = (state, lambda v: v[:, 2:4])
            plan["/signals/var/force"] = (np.diagonal(reference.force_cov, axis1=1, axis2=2), lambda v: v)
        self._plan = plan

    def _signal_blocks(self, log, k0, k1, pos):
        yield "/signals/pos", pos
        yield "/signals/vel", log["vel"][k0:k1]
        yield "/signals/force/human", log["force_human"][k0:k1]
        yield "/signals/force/robot", log["force_robot"][k0:k1]
        yield "/signals/error", log["lateral"][k0:k1]
        for path, (source, take) in self._plan.items():
            n = source.shape[0]
            rows = source[k0:k1] if k1 <= n else source[np.minimum(np.arange(k0, k1), n - 1)]
            yield path, take(rows)

    def _send_properties(self) -> None:
        rr, rec, info = self._rr, self._rec, self.info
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
        t = self.track
        # as chunks: they take the record batches' direct path to the file, so they come first
        rec.send_chunks([_property(rr, "trial", props),
                         _property(rr, "track", {k: getattr(t, k) for k in ("stem", "radius", "tail", "width",
                                                                             "duration")})])
        name = " ".join(str(info[k]) for k in ("participant", "condition") if info.get(k) is not None)
        label = f"{name} {info['controller']}".strip()
        if info.get("trial_index") is not None:
            label += f" #{info['trial_index']}"
        rec.send_recording_name(f"{label} seed {info.get('seed', '?')}")

    def _send_static(self, track, reference) -> None:
        """The scene and the series styles, as static chunks (built once per track and reference)."""
        chunks = _scene_chunks(self._rr, track)
        if reference is not None:
            chunks = chunks + _reference_chunks(self._rr, reference, track)
        chunks = chunks + _style_chunks(self._rr, tuple(self.signal_paths()))
        self._rec.send_chunks(chunks)

    def signal_paths(self) -> list[str]:
        """The ``/signals/...`` entities this trial records (known after :meth:`begin`)."""
        return ["/signals/pos", "/signals/vel", "/signals/force/human", "/signals/force/robot",
                "/signals/error", *self._plan]


# -- record-batch fields, built once per process ---------------------------------------

_FIELDS: dict = {}


def _timeline_fields() -> list:
    """The ``sim_time`` (duration, ns) and ``tick`` (int64) fields."""
    if "timelines" not in _FIELDS:
        import pyarrow as pa

        _FIELDS["timelines"] = (pa.field("sim_time", pa.duration("ns")), pa.field("tick", pa.int64()))
    return list(_FIELDS["timelines"])


def _component_field(path: str, descriptor, value_type):
    """The list field of one component column, with the ``rerun:*`` metadata naming its entity."""
    key = (path, descriptor.component, value_type)
    if key not in _FIELDS:
        import pyarrow as pa

        _FIELDS[key] = pa.field(f"{path}:{descriptor.component}", pa.list_(value_type),
                                metadata={"rerun:kind": "data", "rerun:entity_path": path,
                                          "rerun:archetype": descriptor.archetype,
                                          "rerun:component": descriptor.component,
                                          "rerun:component_type": descriptor.component_type})
    return _FIELDS[key]


# -- static chunks, cached: a study records many trials of one track and a few references --

_CACHE: dict = {}
_CACHE_SIZE = 16


def _cached(key, build):
    if key not in _CACHE:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = build()
    return _CACHE[key][-1]


def _property(rr, name: str, values: dict):
    """The recording property ``name`` holding ``values`` (str, int or float each).

    Each value goes to ``rr.AnyValues`` as a one-element batch: a bare scalar
    is parsed by first failing to read it as a sequence, ~0.1 ms a value.
    """
    batches = {k: [v] if isinstance(v, str) else np.atleast_1d(v) for k, v in values.items()}
    return rr.chunk.Chunk.from_property(name, rr.AnyValues(**batches))


def _static(rr, path: str, archetype, instances: int, **fields):
    """One static row of ``archetype`` at ``path`` holding ``instances`` instances."""
    return rr.chunk.Chunk.from_columns(path, [], archetype.columns(**fields).partition([instances]))


def _scene_chunks(rr, track) -> list:
    def build():
        left, right = track.corridor()
        return (track, [
            # the 2D view draws y downwards; mirror the world so that the 'p' stands upright
            _static(rr, "/world", rr.Transform3D, 1, scale=[[1.0, -1.0, 1.0]]),
            _static(rr, "/world/track", rr.LineStrips2D, 1, strips=[track.polyline()],
                    colors=[(120, 120, 120)], radii=[0.0004]),
            _static(rr, "/world/corridor", rr.LineStrips2D, 2, strips=[left, right],
                    colors=[(60, 60, 60)] * 2, radii=[0.0003] * 2),
            # light: the viewer's background is dark
            _static(rr, "/world/mass", rr.Points2D, 1, radii=[MASS_RADIUS], colors=[(235, 235, 235)]),
            _static(rr, "/world/force/human", rr.Arrows2D, 1, colors=[_HUMAN], radii=[0.0006]),
            _static(rr, "/world/force/robot", rr.Arrows2D, 1, colors=[_ROBOT], radii=[0.0006]),
        ])
    return _cached(("scene", track), build)


def _reference_chunks(rr, reference, track) -> list:
    def build():
        mean, tube = reference_tube(reference, track)
        # the cache holds the reference itself, so that its id is not reused while cached
        return (reference, track, [
            _static(rr, "/world/reference/mean", rr.LineStrips2D, 1, strips=[mean],
                    colors=[(148, 103, 189)], radii=[0.0003]),
            _static(rr, "/world/reference/tube", rr.LineStrips2D, 2, strips=tube,
                    colors=[(197, 176, 213)] * 2, radii=[0.0002] * 2),
        ])
    return _cached(("reference", id(reference), track), build)


def _style_chunks(rr, paths: tuple) -> list:
    def build():
        out = []
        for path in paths:
            names = SIGNALS[path][0]
            out.append(_static(rr, path, rr.SeriesLines, len(names), names=list(names),
                               colors=[_COLORS[n] for n in names]))
        return (out,)
    return _cached(("styles", paths), build)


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
