"""The Rerun side of a trial recording: rows in, ``.rrd`` out (runs in the recorder process).

:class:`RecordingWriter` writes one recording in the layout that
:mod:`assistlab.trials.recording.recorder` documents.  It runs inside the recorder process
(:mod:`assistlab.trials.recording.service`), which reads the trial's rows from shared
memory: the trial's own process never calls Rerun, so Rerun's encoding, its
writer threads and the file's open and close run beside the trial on another
core instead of inside it.

Everything here imports ``rerun``; :mod:`assistlab.trials.recording.recorder` (the trial's side)
does not.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import rerun as rr

from assistlab.trials.recording import streams as rerun_streams
from assistlab.trials.recording.recorder import (
    ARROW_SCALE,
    DISPLAY_RATE,
    MASS_RADIUS,
    PLAN_SIGNALS,
    SIGNALS,
    VIEWER_PORT,
    cached,
    default_blueprint,
    viewer_listening,
)

# the forces view holds human and robot together: their own names and hues, those of the
# operator window's arrows (assistlab.app.window.COLORS), x full and y lighter
_HUMAN = (64, 214, 230)
_ROBOT = (255, 122, 72)
_COLORS = {"x": (31, 119, 180), "y": (214, 39, 40), "xy": (150, 150, 150), "yx": (90, 90, 90),
           "lateral": (44, 160, 44), "human x": _HUMAN, "human y": (170, 240, 248),
           "robot x": _ROBOT, "robot y": (255, 190, 160)}

#: the 1 kHz signals taken from the trial's log, in order: entity -> log key
LOG_SIGNALS = {"/signals/pos": "pos", "/signals/vel": "vel", "/signals/force/human": "force_human",
               "/signals/force/robot": "force_robot", "/signals/error": "lateral"}


class RecordingWriter:
    """One open recording: properties and scene at construction, rows as they come, then close.

    Parameters
    ----------
    spec : dict
        What :meth:`assistlab.trials.recording.recorder.Recorder.begin` worked out: ``path``,
        ``app_id``, ``recording_id``, ``live``, ``window_view``, ``dt`` (s),
        ``properties`` (str/int/float each), ``name``, ``track`` (the Track's
        parameters), ``tube_key`` and ``tube`` (the reference's mean path and
        2-sigma edges, (M, 2) each, or None) and ``plan_paths`` (the plan's
        1 kHz entities, in order).
    """

    def __init__(self, spec: dict):
        self.path = spec["path"]
        self._dt_ns = int(round(spec["dt"] * 1e9))
        self._stride = max(1, int(round(1.0 / (DISPLAY_RATE * spec["dt"]))))
        self.rows_sent = 0
        self._track = _track(spec["track"])
        sinks = [rr.FileSink(self.path)]
        if spec["live"]:
            if not viewer_listening():
                # before the sink connects (what it sends to no listener is lost); rr.spawn does
                # nothing without an enabled recording, and this project never makes a global
                # one (rr.init): a throwaway stream stands in (released with the others)
                from assistlab.trials.recording.viewer import viewer_executable

                rr.spawn(connect=False, port=VIEWER_PORT, recording=rr.RecordingStream(spec["app_id"]),
                         executable_path=viewer_executable())
            sinks.append(rr.GrpcSink())
        window = bool(spec["window_view"])
        self._rec = rerun_streams.open_stream(spec["app_id"], spec["recording_id"], sinks, ("window", window),
                                              lambda: default_blueprint(window=window))
        self._scalars = rr.Scalars.descriptor_scalars()
        self._positions = rr.Points2D.descriptor_positions()
        self._origins = rr.Arrows2D.descriptor_origins()
        self._vectors = rr.Arrows2D.descriptor_vectors()
        self._vec2_type = rr.components.Position2DBatch([[0.0, 0.0]]).as_arrow_array().type
        self._offsets = {}
        self.signal_paths = (*LOG_SIGNALS, *spec["plan_paths"])
        try:
            # as chunks: they take the record batches' direct path to the file, so they come first
            self._rec.send_chunks([_property("trial", spec["properties"]), _property("track", spec["track"])])
            self._rec.send_recording_name(spec["name"])
            chunks = _scene_chunks(spec["track"])
            if spec["tube"] is not None:
                chunks = chunks + _reference_chunks(spec["tube_key"], spec["tube"])
            self._rec.send_chunks(chunks + _style_chunks(self.signal_paths))
        except BaseException:
            self._disconnect()
            raise

    def rows(self, k0: int, k1: int, log: dict, plan: dict) -> None:
        """Send rows ``k0:k1``: every 1 kHz signal, and the world at display rate.

        ``log`` holds the rows ``k0:k1`` of ``pos``, ``vel``, ``force_human`` and
        ``force_robot`` ((n, 2) each; the lateral error is projected here); ``plan`` maps
        each schedule of ``assistlab.trials.recording.recorder.PLAN_SIGNALS`` to all its rows
        ((T, width)), the last of which is held past its end, as the loop does.
        One Arrow record batch carries all 1 kHz signals and one the world
        entities: Rerun splits each into one chunk per entity (the ``rerun:*`` field metadata name entity, archetype
        and component), at a fraction of the cost of one ``send_columns`` per entity.
        """
        if k1 <= k0:
            return
        ticks = np.arange(k0, k1, dtype=np.int64)
        log = dict(log, lateral=self._track.project(log["pos"])[1])
        columns = []
        for path, key in LOG_SIGNALS.items():
            columns.append(self._scalar_column(path, log[key]))
        taken = {}
        for name, source in plan.items():
            n = source.shape[0]
            taken[name] = source[k0:k1] if k1 <= n else source[np.minimum(ticks, n - 1)]
        for path in self.signal_paths[len(LOG_SIGNALS):]:
            name, cols = PLAN_SIGNALS[path]
            columns.append(self._scalar_column(path, taken[name][:, cols]))
        self._rec.send_record_batch(self._batch(ticks, columns), index=["sim_time", "tick"])
        # world entities at display rate: the rows k with k % stride == 0
        first = -(-k0 // self._stride) * self._stride
        if first < k1:
            shown = np.arange(first, k1, self._stride)
            sel = shown - k0
            p = self._vec2(log["pos"][sel])
            columns = [("/world/mass", self._positions, p, 1), ("/world/force/human", self._origins, p, 1),
                       ("/world/force/robot", self._origins, p, 1)]
            for name, key in (("human", "force_human"), ("robot", "force_robot")):
                columns.append((f"/world/force/{name}", self._vectors, self._vec2(ARROW_SCALE * log[key][sel]), 1))
            self._rec.send_record_batch(self._batch(shown, columns), index=["sim_time", "tick"])
        self.rows_sent = k1

    def jpeg(self, entity: str, k: int, jpeg: bytes) -> None:
        """One JPEG image (``rr.EncodedImage``) under ``entity`` at ``sim_time = k dt``, ``tick = k``."""
        ticks = np.array([k], dtype=np.int64)
        index = [rr.TimeColumn("sim_time", duration=(ticks * self._dt_ns).astype("timedelta64[ns]")),
                 rr.TimeColumn("tick", sequence=ticks)]
        self._rec.send_columns(entity, index, rr.EncodedImage.columns(blob=[jpeg], media_type=["image/jpeg"]))

    def close(self, status: str, metrics: dict | None) -> int:
        """Write the final status (and the metrics), then close the file (footer); returns the rows sent."""
        try:
            chunks = [_property("trial", {"status": status, "rows": np.int64(self.rows_sent)})]
            if metrics:
                chunks.append(_property("metrics", {k: float(v) for k, v in metrics.items()}))
            self._rec.send_chunks(chunks)
        finally:
            self._disconnect()
        return self.rows_sent

    def _disconnect(self) -> None:
        rec, self._rec = self._rec, None
        if rec is not None:
            rec.disconnect()

    def _scalar_column(self, path: str, block: np.ndarray):
        block = np.ascontiguousarray(block, dtype=np.float64)
        width = 1 if block.ndim == 1 else block.shape[1]
        return path, self._scalars, pa.array(block.reshape(-1), type=pa.float64()), width

    def _vec2(self, xy: np.ndarray):
        """(n, 2) -> the arrow array of n Vec2D (float32, as the viewer stores positions)."""
        flat = pa.array(np.ascontiguousarray(xy, dtype=np.float32).reshape(-1), type=pa.float32())
        return pa.FixedSizeListArray.from_arrays(flat, type=self._vec2_type)

    def _batch(self, ticks: np.ndarray, columns):
        """A record batch: the ``sim_time`` (int ns) and ``tick`` timelines, then one list column per
        (entity, component descriptor, flat values, instances per row)."""
        n = ticks.shape[0]
        arrays = [pa.array(ticks * self._dt_ns, type=pa.int64()).view(pa.duration("ns")),
                  pa.array(ticks, type=pa.int64())]
        fields = list(_TIMELINE_FIELDS)
        for path, descriptor, values, width in columns:
            key = (width, n)
            if key not in self._offsets:
                self._offsets[key] = pa.array(np.arange(0, width * n + 1, width, dtype=np.int32))
            arrays.append(pa.ListArray.from_arrays(self._offsets[key], values))
            fields.append(_component_field(path, descriptor, values.type))
        return pa.RecordBatch.from_arrays(arrays, schema=pa.schema(fields))


# -- record-batch fields, built once per process ---------------------------------------

_TIMELINE_FIELDS = (pa.field("sim_time", pa.duration("ns")), pa.field("tick", pa.int64()))
_FIELDS: dict = {}


def _component_field(path: str, descriptor, value_type):
    """The list field of one component column, with the ``rerun:*`` metadata naming its entity."""
    key = (path, descriptor.component, value_type)
    if key not in _FIELDS:
        _FIELDS[key] = pa.field(f"{path}:{descriptor.component}", pa.list_(value_type),
                                metadata={"rerun:kind": "data", "rerun:entity_path": path,
                                          "rerun:archetype": descriptor.archetype,
                                          "rerun:component": descriptor.component,
                                          "rerun:component_type": descriptor.component_type})
    return _FIELDS[key]


# -- static chunks, cached (assistlab.trials.recording.recorder.cached): a study records many trials of one track
# and a few references --

def _property(name: str, values: dict):
    """The recording property ``name`` holding ``values`` (str, int or float each).

    Each value goes to ``rr.AnyValues`` as a one-element batch: a bare scalar
    is parsed by first failing to read it as a sequence, ~0.1 ms a value.
    """
    batches = {k: [v] if isinstance(v, str) else np.atleast_1d(v) for k, v in values.items()}
    return rr.chunk.Chunk.from_property(name, rr.AnyValues(**batches))


def _static(path: str, archetype, instances: int, **fields):
    """One static row of ``archetype`` at ``path`` holding ``instances`` instances."""
    return rr.chunk.Chunk.from_columns(path, [], archetype.columns(**fields).partition([instances]))


def _track(track_params: dict):
    from assistlab.app.track import Track

    return cached(("track", tuple(sorted(track_params.items()))), lambda: (Track(**track_params),))


def _scene_chunks(track_params: dict) -> list:
    def build():
        track = _track(track_params)
        left, right = track.corridor()
        return ([
            # the 2D view draws y downwards; mirror the world so that the 'p' stands upright
            _static("/world", rr.Transform3D, 1, scale=[[1.0, -1.0, 1.0]]),
            _static("/world/track", rr.LineStrips2D, 1, strips=[track.polyline()],
                    colors=[(120, 120, 120)], radii=[0.0004]),
            _static("/world/corridor", rr.LineStrips2D, 2, strips=[left, right],
                    colors=[(60, 60, 60)] * 2, radii=[0.0003] * 2),
            # light: the viewer's background is dark
            _static("/world/mass", rr.Points2D, 1, radii=[MASS_RADIUS], colors=[(235, 235, 235)]),
            _static("/world/force/human", rr.Arrows2D, 1, colors=[_HUMAN], radii=[0.0006]),
            _static("/world/force/robot", rr.Arrows2D, 1, colors=[_ROBOT], radii=[0.0006]),
        ],)
    return cached(("scene", tuple(sorted(track_params.items()))), build)


def _reference_chunks(key, tube) -> list:
    mean, edges = tube
    return cached(("reference", key), lambda: ([
        _static("/world/reference/mean", rr.LineStrips2D, 1, strips=[mean], colors=[(148, 103, 189)],
                radii=[0.0003]),
        _static("/world/reference/tube", rr.LineStrips2D, 2, strips=list(edges), colors=[(197, 176, 213)] * 2,
                radii=[0.0002] * 2),
    ],))


def _style_chunks(paths: tuple) -> list:
    def build():
        return ([_static(path, rr.SeriesLines, len(SIGNALS[path][0]), names=list(SIGNALS[path][0]),
                         colors=[_COLORS[n] for n in SIGNALS[path][0]]) for path in paths],)
    return cached(("styles", paths), build)
