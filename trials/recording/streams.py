"""Opening and closing one Rerun recording stream per trial, without leaks (rerun-sdk 0.41).

Used by :mod:`assistlab.trials.recording.writer`, which writes every recording of a
process in that process; the one module that touches rerun's private API.

Two things in rerun-sdk 0.41 make the plain path (``rec.set_sinks(FileSink(path),
default_blueprint=bp)`` per trial, then ``rec.disconnect()``) unfit for a study
of hundreds of trials, both measured here:

- every ``default_blueprint`` creates a blueprint stream that is never freed:
  2 threads and about 1 MB a recording (300 recordings: 605 threads, +300 MB,
  42 ms of CPU a second while idle);
- a dropped ``RecordingStream`` keeps its 2 threads until
  ``flush_and_cleanup_orphaned_recordings`` runs, which only ``rr.init`` calls.

So one blueprint stream per (application id, layout) lives for the process;
before each recording it receives the blueprint's chunks again (stored once,
from a saved ``.rbl``) into a fresh in-memory sink, which becomes the new
recording's default blueprint.  Sending stored chunks also replaces about 25
``rr.log`` calls a file (~2.5 ms).  Every recording of a process therefore holds
the same blueprint store id and rows, as it holds the same layout; the viewer keeps
one blueprint per application id anyway.  This needs four functions of
``rerun_bindings`` and ``RecordingStream._from_native``, which the public API does
not expose; the project pins ``rerun-sdk==0.41.*``, and ``tests/trials/recording/test_streams.py``
checks the written blueprint store against rerun's own path and that threads do not
pile up.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

#: (application id, layout key) -> _BlueprintStream
_STREAMS: dict = {}
#: layout key -> the blueprint's chunks
_CHUNKS: dict = {}


def blueprint_chunks(key, build) -> list:
    """The chunks of the blueprint ``build()`` (a ``rerun.blueprint.Blueprint``), stored once per ``key``."""
    if key not in _CHUNKS:
        import rerun as rr

        with tempfile.TemporaryDirectory(prefix="assistlab-blueprint-") as folder:
            path = Path(folder) / "blueprint.rbl"
            build().save("assistlab", path)
            reader = rr.chunk.RrdReader(path)
            (store,) = reader.blueprints()
            _CHUNKS[key] = reader.stream(store=store).to_chunks()
        release_closed_streams()   # the stream that save() used
    return _CHUNKS[key]


class _BlueprintStream:
    """A blueprint stream kept for the process; hands out one in-memory copy per recording."""

    def __init__(self, app_id: str, chunks: list):
        import rerun as rr
        from rerun import bindings

        self._native = bindings.new_blueprint(application_id=app_id, make_default=False,
                                              make_thread_default=False, default_enabled=True)
        self._stream = rr.RecordingStream._from_native(self._native)
        self._chunks = chunks

    def storage(self):
        """A new in-memory sink holding the blueprint (consumed by the next ``set_sinks``)."""
        from rerun import bindings

        storage = bindings.memory_recording(self._native)
        self._stream.send_chunks(self._chunks)
        return storage


def open_stream(app_id: str, recording_id: str, sinks: list, blueprint_key, build_blueprint):
    """A ``rerun.RecordingStream`` writing to ``sinks``, with the blueprint as its default.

    Parameters
    ----------
    app_id, recording_id : str
    sinks : list
        ``rr.FileSink`` and optionally ``rr.GrpcSink``.
    blueprint_key : hashable
        Names the layout (e.g. with or without the operator window).
    build_blueprint : callable
        Returns that layout as a ``rerun.blueprint.Blueprint`` (called once per key).
    """
    import rerun as rr
    from rerun import bindings

    _forked()
    key = (app_id, blueprint_key)
    if key not in _STREAMS:
        _STREAMS[key] = _BlueprintStream(app_id, blueprint_chunks(blueprint_key, build_blueprint))
    rec = rr.RecordingStream(app_id, recording_id=recording_id)
    bindings.set_sinks(list(sinks), default_blueprint=_STREAMS[key].storage(), recording=rec.to_native())
    return rec


#: the process that made the blueprint streams in ``_STREAMS``: a process forked from it holds
#: copies that rerun cannot free (their in-memory sink refers back to them), and every flush there
#: fails with "Fork detected during flush"; such a child makes its own and leaves closed streams be
_OWNER = os.getpid()
_CAN_RELEASE = True


def _forked() -> bool:
    """True (once and for good) in a process forked from one that had blueprint streams."""
    global _OWNER, _CAN_RELEASE
    if os.getpid() != _OWNER:
        if _STREAMS:
            _CAN_RELEASE = False
        _STREAMS.clear()   # the parent's: this process makes its own
        _OWNER = os.getpid()
    return not _CAN_RELEASE


def release_closed_streams() -> None:
    """Let rerun free the threads of recording streams nothing refers to any more.

    Does nothing in a process forked after blueprint streams were made (see
    ``_forked``); ``assistlab study --workers`` therefore spawns its workers.
    """
    if _forked():
        return
    from rerun import bindings

    bindings.flush_and_cleanup_orphaned_recordings()
