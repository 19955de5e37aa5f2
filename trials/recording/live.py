"""Recordings of real-time operator sessions: the Rerun recording plus the rendered window.

:class:`OperatorRecorder` is a :class:`assistlab.trials.recording.writer.Recorder` that also
takes the window's frames (``frame(k, jpeg)``, which the frame loop calls at
``CAPTURE_RATE`` through its ``capture``), so a reviewer sees what the person saw.
The session streams into it from a thread of its own
(:class:`assistlab.trials.operator.clock.RecordWorker`): chunks of rows and
frames are written while the frame loop sleeps, never inside a frame; with
``live=True`` they also stream to a Rerun viewer as they come.
"""

from __future__ import annotations

from assistlab.trials.recording.writer import Recorder

#: rows handed to the recorder at a time in operator sessions (every ~15 frames, 4 a second),
#: written by the worker thread
OPERATOR_CHUNK_STEPS = 250
#: entity of the window's frames
FRAME_ENTITY = "/window/frame"


class OperatorRecorder(Recorder):
    """A :class:`assistlab.trials.recording.writer.Recorder` that also logs the window as drawn.

    Parameters
    ----------
    path : path-like
        The ``.rrd`` file.
    frames : bool
        Add the window's tab to the recording's blueprint.
    chunk_steps : int
        Rows between the loop's calls of ``chunk``.
    **kwargs
        The Recorder's other parameters (``app_id``, ``properties``, ...).

    Attributes
    ----------
    frames_sent : int
        Window frames written so far.
    """

    def __init__(self, path, *, frames: bool = True, chunk_steps: int = OPERATOR_CHUNK_STEPS, **kwargs):
        super().__init__(path, chunk_steps=chunk_steps, **kwargs)
        self.window_view = bool(frames)
        self.frames_sent = 0

    def frame(self, k: int, jpeg: bytes) -> None:
        """Log the window as drawn at step ``k`` (JPEG bytes)."""
        if self.send_jpeg(FRAME_ENTITY, k, jpeg):
            self.frames_sent += 1


def operator_recorder(path, *, frames: bool = True, **kwargs) -> OperatorRecorder:
    """A :class:`assistlab.trials.recording.writer.Recorder` for ``path`` that also takes the rendered window.

    Its ``frame(k, jpeg)`` logs one JPEG under ``/window/frame``
    (``rr.EncodedImage``, ``image/jpeg``) at ``sim_time = k dt`` and ``tick = k``,
    beside the signals, so a reviewer sees what the person saw.
    ``frames`` adds the window's tab to the recording's blueprint (the loop
    sends frames only when its own ``frames`` is on too).  ``kwargs`` go to the
    Recorder (``app_id``, ``properties``, ...); ``chunk_steps`` defaults to
    ``OPERATOR_CHUNK_STEPS``.
    """
    return OperatorRecorder(path, frames=frames, **kwargs)
