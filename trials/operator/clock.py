"""Real-time pacing of the operator window: clocks, loop statistics, the recording thread.

A frame loop (:class:`assistlab.trials.operator.frames.OperatorLoop`) asks its clock for
the time and sleeps until the next frame with it: with :class:`WallClock` the
clock is real time (an interactive session); with :class:`SimulatedClock` every
frame is exactly ``1 / fps`` s (headless autopilot runs: deterministic and as
fast as the machine goes).

Measured every frame (:class:`LoopStats`):

* frame time: the work of one frame (events, physics sub-steps, drawing, the
  copy of the frame to capture and the hand-over of recording jobs to the
  :class:`RecordWorker` thread, which encodes and writes while the loop sleeps),
  s, from ``time.perf_counter``;
* physics lag: wall-clock time since the trial started minus the simulated
  time, at the end of the frame's physics: how stale the drawn state is
  (wall clock only; up to one ``dt`` of it is the step quantisation);
* overruns: frames whose work exceeded the frame period; catch-ups longer than
  ``MAX_CATCHUP`` s (:mod:`assistlab.trials.operator.frames`) are cut (the trial's clock is
  moved on, the steps counted as dropped, and the dropped time counted in that
  frame's lag) so that a stall does not spiral.
"""

from __future__ import annotations

import queue
import threading
import time
from dataclasses import dataclass, field

import numpy as np

FRAME_RATE = 60.0          #: Hz, display frames


# -- clocks ---------------------------------------------------------------------
class WallClock:
    """Real time, paced by sleeping until the next frame is due."""

    simulated = False

    def __init__(self, fps: float = FRAME_RATE):
        self.period = 1.0 / fps
        self._due = None

    def now(self) -> float:
        return time.perf_counter()

    def wait_frame(self) -> None:
        """Sleep until the next frame is due (skip when late, without catching up frames)."""
        now = time.perf_counter()
        if self._due is None or now - self._due > self.period:
            self._due = now
        self._due += self.period
        delay = self._due - time.perf_counter()
        if delay > 0:
            time.sleep(delay)


class SimulatedClock:
    """Each frame lasts exactly ``1 / fps`` s of simulated time; nothing sleeps."""

    simulated = True

    def __init__(self, fps: float = FRAME_RATE):
        self.period = 1.0 / fps
        self.t = 0.0
        self._frames = 0

    def now(self) -> float:
        return self.t

    def wait_frame(self) -> None:
        self._frames += 1
        self.t = self._frames * self.period      # no drift from summing periods


@dataclass
class LoopStats:
    """Real-time measurements of a session (all frames of all trials)."""

    clock: str = "wall"
    frame_s: list = field(default_factory=list)     # work per frame, s
    lag_s: list = field(default_factory=list)       # physics lag per trial frame, s (wall clock only)
    overruns: int = 0
    dropped_steps: int = 0
    steps: int = 0

    @property
    def frames(self) -> int:
        return len(self.frame_s)

    def summary(self) -> dict:
        """Frame time and lag percentiles in ms, overruns, dropped steps."""
        f = np.asarray(self.frame_s) * 1e3
        lag = np.asarray(self.lag_s) * 1e3
        pct = (lambda a, q: float(np.percentile(a, q)) if a.size else float("nan"))
        return {"clock": self.clock, "frames": self.frames, "steps": self.steps,
                "frame_ms_p50": pct(f, 50), "frame_ms_p99": pct(f, 99), "frame_ms_max": pct(f, 100),
                "lag_ms_p50": pct(lag, 50), "lag_ms_p99": pct(lag, 99), "lag_ms_max": pct(lag, 100),
                "overruns": self.overruns, "dropped_steps": self.dropped_steps}


class RecordWorker:
    """One background thread that feeds a recording: chunks of signals and window frames.

    The frame loop only hands work over; the recording's cost (arrow
    conversion, JPEG encoding, file writes) then runs while the loop sleeps
    between frames, instead of inside a frame.  Jobs run in order; the
    recorder is touched by this thread only between ``begin`` and ``end``,
    which the loop calls with the worker idle (:meth:`close`).  An error in a
    job is raised again by :meth:`close`.
    """

    def __init__(self):
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="assistlab-record", daemon=True)
        self._thread.start()

    def submit(self, fn, *args) -> None:
        self._q.put((fn, args))

    def _run(self) -> None:
        while True:
            job = self._q.get()
            if job is None:
                return
            if self.error is not None:
                continue
            fn, args = job
            try:
                fn(*args)
            except BaseException as exc:  # raised on the loop's thread by close()
                self.error = exc

    def close(self) -> None:
        """Finish the queued jobs and stop; raise the first job error, if any."""
        if self._thread.is_alive():
            self._q.put(None)
            self._thread.join()
        if self.error is not None:
            error, self.error = self.error, None
            raise error

