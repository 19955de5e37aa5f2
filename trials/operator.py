"""The operator in the loop: real-time trials at the window, as at the paper's 2-DoF device.

Physics runs at 1 kHz in sub-steps of each ~60 Hz frame, locked to a clock:
at the start of a frame the simulation is advanced to the clock's time since
the trial started (``floor(elapsed / dt)`` steps in all), the inputs held for
the frame; then the scene is drawn.  With :class:`WallClock` the clock is real
time (an interactive session); with :class:`SimulatedClock` every frame is
exactly ``1 / fps`` s (headless autopilot runs: deterministic and as fast as
the machine goes).

Measured every frame (:class:`LoopStats`):

* frame time: the work of one frame (events, physics sub-steps, drawing, the
  copy of the frame to capture and the hand-over of recording jobs to the
  :class:`RecordWorker` thread, which encodes and writes while the loop sleeps),
  s, from ``time.perf_counter``;
* physics lag: wall-clock time since the trial started minus the simulated
  time, at the end of the frame's physics: how stale the drawn state is
  (wall clock only; up to one ``dt`` of it is the step quantisation);
* overruns: frames whose work exceeded the frame period; catch-ups longer than
  ``MAX_CATCHUP`` s are cut (the trial's clock is moved on, the steps counted as
  dropped, and the dropped time counted in that frame's lag) so that a stall
  does not spiral.

The trial's data have the headless layout (``trials.loop``): row k holds the
state at k and the forces applied from k to k+1, with the human force the one
the device's sensor read (the mouse coupling's force is computed inside the
step, :mod:`app.coupling`), so eq. (3) holds with ``u = force_human + force_robot``.

A study's operator participant goes through :func:`operator_trial`:
instructions, a countdown, the trial, feedback, an optional 1-7 rating.
Esc aborts the trial in progress only; the finished ones are the caller's.
"""

from __future__ import annotations

import gc
import math
import queue
import threading
import time
from dataclasses import dataclass, field

import numpy as np

import controllers
from app.coupling import CoupledDevice, VirtualCoupling
from app.input_devices import InputDevice, MouseInput, ScriptedInput
from app.track import Track
from app.world import DT, World
from app.window import Overlay, SceneState, Window
from models.errors import InputError
from models.reference import Reference
from trials.humans import intended_trajectory, make_human, profile_params
from trials.loop import GOAL_RADIUS, GOAL_SPEED, TrialResult, _COLUMNS, _LogView
from trials.metrics import trial_metrics

FRAME_RATE = 60.0          #: Hz, display frames
CAPTURE_RATE = 10.0        #: Hz, window frames into the recording
MAX_CATCHUP = 0.1          #: s of physics one frame may catch up; beyond, time is dropped
TRAIL_SECONDS = 3.0        #: s of trail behind the object
OPERATOR_TIME_LIMIT = 60.0 #: s, default length limit of an operator trial
#: rows handed to the recorder at a time in operator sessions (every ~15 frames); the
#: recorder batches them further (at most ``max_wait`` s apart), in the worker thread
OPERATOR_CHUNK_STEPS = 250
COUNTDOWN = 3              #: s of countdown before a trial
RATING_QUESTION = "How helpful was the assistance?  1 = not at all ... 7 = very"

pg = None  # pygame, bound once a Window exists (pygame starts with the window's video driver)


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


# -- one trial's physics and log -------------------------------------------------
def plan_controller(controller, reference: Reference | None, params: dict | None = None):
    """A planned controller from a registry name (or an instance), checked against the reference."""
    ctrl = controllers.get(controller, **(params or {})) if isinstance(controller, str) else controller
    if ctrl.needs_reference and reference is None:
        raise InputError(f"controller '{ctrl.name}' needs a reference (--reference REF.npz)")
    if reference is not None and abs(reference.dt - DT) > 1e-12:
        raise InputError(f"{reference.source}: dt={reference.dt} s, but the trial runs at dt={DT} s")
    A, B = World(dt=DT).model()
    return ctrl.plan(A, B, DT, reference)


class TrialRun:
    """The physics and the log of one operator trial, advanced step by step.

    Parameters
    ----------
    controller : controllers.Controller
        Planned (:func:`plan_controller`).
    track : Track
    input_device : InputDevice
    time_limit : float
        s; the trial ends there at the latest.
    coupling : VirtualCoupling, optional
    stop_at_goal : bool
        End at the goal (within ``GOAL_RADIUS``, below ``GOAL_SPEED``), as headless trials do.
    record : trials.loop.Recorder, optional
    info : dict
        Trial properties stored with the log.
    """

    def __init__(self, controller, track: Track, input_device: InputDevice, *, time_limit: float,
                 coupling: VirtualCoupling | None = None, stop_at_goal: bool = True, record=None,
                 info: dict | None = None, reference: Reference | None = None):
        if not (math.isfinite(time_limit) and time_limit > 0):
            raise InputError(f"time limit must be a positive number of seconds, got {time_limit!r}")
        self.ctrl = controller
        self.track = track
        self.reference = reference
        self.input = input_device
        self.world = World(dt=DT, start=track.start)
        self.device = CoupledDevice(self.world, coupling)
        self.n_max = int(round(time_limit / DT)) + 1
        self.buf = np.empty((self.n_max, len(_COLUMNS)))
        self.view = _LogView(self.buf)
        self.k = 0
        self.done = False
        self.reached = False
        self.stop_at_goal = stop_at_goal
        self.record = record
        self._flushed = 0
        self.info = dict(info or {}, controller=controller.name, theta=getattr(controller, "theta_", 0.0),
                         human="operator", input=input_device.name, dt=DT)
        self.worker = None
        self.pending: list[tuple] = []
        #: clock time of step 0 (set by the frame loop; moved on by time dropped after stalls)
        self.t0: float | None = None
        self._effort_sum = [0.0, 0.0]
        self._effort_rows = 0
        #: frames, overruns, p99 frame time and lag of this trial (set by OperatorLoop.run_trial)
        self.realtime: dict | None = None
        if record is not None:
            record.begin(self.info, track, reference, controller)
            self.worker = RecordWorker()

    def advance(self, k_target: int) -> None:
        """Run steps until ``k`` rows are logged up to ``k_target`` (or the trial ends)."""
        if self.done:
            return
        buf, dev, dt = self.buf, self.device, DT
        state, sense, command, step = dev.state, dev.sense_human, dev.command_robot, dev.step
        human, robot = self.input.force, self.ctrl.force
        gx, gy = float(self.track.goal[0]), float(self.track.goal[1])
        r2, v2 = GOAL_RADIUS**2, GOAL_SPEED**2
        last = self.n_max - 1
        k = self.k
        k_target = min(k_target, self.n_max)
        while k < k_target:
            x, y, vx, vy = state()
            sense(*human(k, x, y, vx, vy))
            rx, ry = command(*robot(k, x, y, vx, vy))
            at_goal = (x - gx) ** 2 + (y - gy) ** 2 < r2 and vx * vx + vy * vy < v2
            if (at_goal and self.stop_at_goal) or k == last:
                # the last row: its forces are commanded, never applied
                hx, hy = dev.human_force_now()
                buf[k] = (k * dt, x, y, vx, vy, hx, hy, rx, ry)
                k += 1
                self.done = True
                self.reached = at_goal
                break
            step()
            hx, hy = dev.applied_human
            buf[k] = (k * dt, x, y, vx, vy, hx, hy, rx, ry)
            k += 1
        self.k = k
        self.view.rows = k

    def flush_record(self) -> None:
        """Send the rows logged since the last chunk once a chunk is full (or the trial is done).

        Kept out of :meth:`advance` so that the recording's cost lands after the
        frame is drawn, not between the clock and the physics.
        """
        k = self.k
        if self.record is not None and k > self._flushed and (self.done or k - self._flushed >= self.record.chunk_steps):
            self.pending.append((self.record.chunk, self._views(k), self._flushed, k))
            self._flushed = k

    def dispatch(self) -> None:
        """Hand the pending recording jobs to the worker thread.

        The loop calls this at the end of a frame, just before it sleeps: the
        worker then holds the GIL while the loop has nothing to do, instead
        of stalling the frame in the middle.
        """
        if self.worker is not None and self.pending:
            for fn, *args in self.pending:
                self.worker.submit(fn, *args)
            self.pending.clear()

    def _views(self, n: int) -> dict:
        """The log arrays as views of the buffer (no copy: a recorder reads rows k0:k1)."""
        b = self.buf[:n]
        return {"t": b[:, 0], "pos": b[:, 1:3], "vel": b[:, 3:5], "force_human": b[:, 5:7],
                "force_robot": b[:, 7:9]}

    @property
    def t(self) -> float:
        """Simulated time of the current state, s."""
        return max(0, self.k - 1) * DT if self.done else self.k * DT

    def state(self):
        return self.device.state()

    def last_forces(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Human and robot forces of the last logged row, N."""
        if self.k == 0:
            return (0.0, 0.0), (0.0, 0.0)
        r = self.buf[self.k - 1]
        return (r[5], r[6]), (r[7], r[8])

    def effort(self) -> tuple[float, float]:
        """Mean human and robot force norms so far (rows whose forces were applied), N.

        Summed incrementally, over the rows added since the last call: a
        frame's cost must not grow with the trial's length.
        """
        n = max(0, self.k - (1 if self.done else 0))
        if n > self._effort_rows:
            b = self.buf[self._effort_rows:n]
            self._effort_sum[0] += float(np.hypot(b[:, 5], b[:, 6]).sum())
            self._effort_sum[1] += float(np.hypot(b[:, 7], b[:, 8]).sum())
            self._effort_rows = n
        if n == 0:
            return 0.0, 0.0
        return self._effort_sum[0] / n, self._effort_sum[1] / n

    def trail(self, seconds: float = TRAIL_SECONDS, points: int = 120) -> np.ndarray:
        lo = max(0, self.k - int(seconds / DT))
        stride = max(1, (self.k - lo) // points)
        return self.buf[lo:self.k:stride, 1:3]

    def result(self, complete: bool = True) -> TrialResult:
        """The trial file: log arrays as headless trials have them, metrics, info."""
        n = self.k
        log = self.view.arrays(n)
        log["track"] = self.track.polyline()
        ctrl = self.ctrl
        if ctrl.K_.shape[0]:
            log["ref_mean"] = ctrl.mean_[np.minimum(np.arange(n), ctrl.mean_.shape[0] - 1)]
            log["gains"] = ctrl.K_[np.minimum(np.arange(n), ctrl.K_.shape[0] - 1)]
        metrics = trial_metrics(log, self.track, DT, self.reached, self.device.limits)
        self.info["coupling_saturation_steps"] = self.device.coupling_saturated
        if self.realtime is not None:
            self.info["realtime"] = dict(self.realtime)
        if self.record is not None:
            record, self.record = self.record, None
            self.dispatch()
            self.worker.close()
            record.end(log, metrics if complete else None, complete=complete)
        return TrialResult(log=log, metrics=metrics, info=dict(self.info))

    def abort(self) -> None:
        """Close the recording as interrupted (the trial is not kept)."""
        if self.record is not None:
            record, self.record = self.record, None
            try:
                self.dispatch()
                self.worker.close()
            finally:
                record.end(self.view.arrays(self.k), None, complete=False)


# -- recording the window -----------------------------------------------------------
def operator_recorder(path, *, frames: bool = True, **kwargs):
    """A :class:`trials.recording.Recorder` for ``path`` that also takes the rendered window.

    Its ``frame(k, jpeg)`` logs one JPEG under ``/window/frame``
    (``rr.EncodedImage``, ``image/jpeg``) at ``sim_time = k dt`` and ``tick = k``,
    beside the signals, so a reviewer sees what the person saw.
    ``frames`` adds the window's tab to the recording's blueprint (the loop
    sends frames only when its own ``frames`` is on too).  ``kwargs`` go to the
    Recorder (``app_id``, ``properties``, ...); ``chunk_steps`` defaults to
    ``OPERATOR_CHUNK_STEPS``.
    """
    from trials.recording import Recorder

    kwargs.setdefault("chunk_steps", OPERATOR_CHUNK_STEPS)

    class OperatorRecorder(Recorder):
        frames_sent = 0

        def frame(self, k: int, jpeg: bytes) -> None:
            """Log the window as drawn at step ``k`` (JPEG bytes)."""
            if self._rec is None:
                return
            rr = self._rr
            ticks = np.array([k], dtype=np.int64)
            index = [rr.TimeColumn("sim_time", duration=(ticks * self._dt_ns).astype("timedelta64[ns]")),
                     rr.TimeColumn("tick", sequence=ticks)]
            self._rec.send_columns("/window/frame", index,
                                   rr.EncodedImage.columns(blob=[jpeg], media_type=["image/jpeg"]))
            self.frames_sent += 1

    rec = OperatorRecorder(path, **kwargs)
    rec.window_view = bool(frames)
    return rec


# -- the mouse autopilot: a scripted human moving the cursor ----------------------
class ScreenAutopilot:
    """Answers the flow's screens as a participant would: Space to go on, a digit to rate.

    Parameters
    ----------
    rating : int or None
        The 1-7 rating it gives (None: it skips the question).
    """

    def __init__(self, rating: int | None = 5):
        if rating is not None and not (isinstance(rating, int) and 1 <= rating <= 7):
            raise InputError(f"autopilot rating must be an integer 1-7 or None, got {rating!r}")
        self.rating = rating

    def reset(self) -> None:
        pass

    def post(self, phase: str, k: int, view) -> None:
        """Post this frame's events for ``phase`` (``trial``, ``instructions``, ``rating``, ...)."""
        if phase in ("instructions", "feedback") or (phase == "rating" and self.rating is None):
            pg.event.post(pg.event.Event(pg.KEYDOWN, key=pg.K_SPACE, mod=0, unicode=" "))
        elif phase == "rating":
            pg.event.post(pg.event.Event(pg.KEYDOWN, key=pg.K_0 + self.rating, mod=0, unicode=str(self.rating)))


class MouseAutopilot(ScreenAutopilot):
    """A scripted human that drags the object by moving the mouse: real pygame events.

    Each frame it posts a ``MOUSEMOTION`` (left button held) to the pixel of
    the point it wants the object at: its intended position ``p_d`` led by its
    feed-forward force over the coupling stiffness,
    ``c = p_d + phi (M^ a_d + D^ v_d) / K_c``, so that the coupling force is
    the profile's feed-forward plus a ``K_c`` spring to ``p_d``.  The window
    reads those events like a person's, through :class:`app.input_devices.MouseInput`.
    Delays and motor noise of the profile are not modelled here (the pixel
    grid quantises the cursor, about 0.5 mm).  The flow's screens it answers
    as :class:`ScreenAutopilot`.
    """

    def __init__(self, profile: str, track: Track, n_steps: int, coupling: VirtualCoupling | None = None,
                 rating: int | None = 5, **overrides):
        super().__init__(rating)
        params = profile_params(profile, **overrides)
        pos, vel, acc = intended_trajectory(track, params, n_steps, DT)
        k_c = (coupling or VirtualCoupling()).stiffness
        ff = params.feedforward * (params.mass_estimate * acc + params.damping_estimate * vel)
        self.cursor_path = pos + ff / k_c
        self.profile = profile
        self._pressed = False

    def reset(self) -> None:
        self._pressed = False

    def post(self, phase: str, k: int, view) -> None:
        if phase != "trial":
            return super().post(phase, k, view)
        c = self.cursor_path[min(k, len(self.cursor_path) - 1)]
        px = view.to_pxi(c[0], c[1])
        if not self._pressed:
            pg.event.post(pg.event.Event(pg.MOUSEBUTTONDOWN, pos=px, button=1))
            self._pressed = True
        pg.event.post(pg.event.Event(pg.MOUSEMOTION, pos=px, rel=(0, 0), buttons=(1, 0, 0)))


def scripted_input(profile: str, track: Track, n_steps: int, seed: int = 0, **overrides) -> ScriptedInput:
    """A scripted human of ``profile`` pushing through the device interface (the stick's path)."""
    human = make_human(profile, track, n_steps, np.random.SeedSequence(seed), DT, **overrides)
    return ScriptedInput(human, label=profile)


# -- the frame loop -----------------------------------------------------------------
class OperatorLoop:
    """Frames at the window: events, physics locked to the clock, drawing, capture.

    Parameters
    ----------
    window : Window
    input_device : InputDevice
    clock : WallClock or SimulatedClock
    autopilot : MouseAutopilot, optional
        Posts input events each frame (headless runs).
    capture : callable(k, jpeg_bytes), optional
        Receives the rendered window at ``CAPTURE_RATE`` during trials.
    capture_width : int
        Captured frames are scaled down to this width, px.
    frames : bool
        Whether :func:`operator_trial` sends the window to a recorder that takes frames
        (``--no-frames`` turns it off).
    """

    def __init__(self, window: Window, input_device: InputDevice, clock=None, *, autopilot=None,
                 capture=None, capture_width: int = 640, frames: bool = True):
        global pg
        pg = window.pg
        self.window = window
        self.input = input_device
        self.clock = clock or WallClock()
        self.autopilot = autopilot
        self.capture = capture
        self.capture_width = capture_width
        self.frames = frames
        #: stop after this many frames (headless runs); loops then return "frames"
        self.max_frames: int | None = None
        self.stats = LoopStats(clock="simulated" if self.clock.simulated else "wall")
        self.hud_extra: list[tuple[str, str]] = []
        self.hints = ""
        self.message = ""
        self._message_until = 0.0
        self._last_lag = float("nan")
        self._warm_up()

    def _warm_up(self) -> None:
        """Draw one frame outside the statistics: the static layer and the fonts are built
        on first use (~20-30 ms), which should not fall in a trial's first frame."""
        track = self.window.track
        hud = [("controller", "none"), ("theta", "0"), ("time", "0.00 s"), ("effort", "-"),
               ("lag", "-"), ("input", self.input.status())]
        self.window.draw(SceneState(pos=tuple(track.start), hud=hud, hints="-", message="-",
                                    overlay=Overlay("assistlab", ["-"], hint="-")))
        self.window.draw(SceneState(pos=tuple(track.start), overlay=Overlay("3", big=True)))

    @property
    def out_of_frames(self) -> bool:
        return self.max_frames is not None and self.stats.frames >= self.max_frames

    def say(self, message: str, seconds: float = 4.0) -> None:
        """Show ``message`` on the message line for ``seconds`` of frames."""
        self.message = message
        self._message_until = self.clock.now() + seconds

    # -- frames ---------------------------------------------------------------
    def frame(self, run: TrialRun | None, phase: str = "trial", overlay: Overlay | None = None,
              t0: float | None = None, k_target: int | None = None) -> list:
        """One frame; returns its events (after the input device has seen them).

        In the ``"trial"`` phase the physics of ``run`` is advanced to the clock:
        ``t0`` is the clock time at which the trial's step 0 started (taken
        on the first frame, kept in ``run.t0``, and moved forward by the time
        dropped after a stall); ``k_target`` overrides the clock.
        """
        start = time.perf_counter()
        w = self.window
        k_now = run.k if run is not None else 0
        if self.autopilot is not None:
            self.autopilot.post(phase, k_now, w.view)
        events = w.events()
        lag = None
        if run is not None and phase == "trial":
            for ev in events:
                self.input.handle(ev, w.view)
            if run.t0 is None:
                run.t0 = self.clock.now() if t0 is None else t0
            dropped = 0
            if k_target is None:
                # floor, with a nanosecond of slack so that 3/60 s is 50 steps, not 49
                k_target = math.floor((self.clock.now() - run.t0) / DT + 1e-6)
                behind = k_target - run.k
                cap = int(MAX_CATCHUP / DT)
                if behind > cap:
                    # after a stall: drop the time beyond the cap (the trial's clock moves on)
                    dropped = behind - cap
                    self.stats.dropped_steps += dropped
                    run.t0 += dropped * DT
                    k_target = run.k + cap
            self.input.update(run.device, w.view, max(0, k_target - run.k) * DT)
            k0 = run.k
            run.advance(k_target)
            self.stats.steps += run.k - k0
            if not self.clock.simulated:
                # the dropped time counts in this frame's lag: the drawn state is that stale
                lag = (self.clock.now() - run.t0) - run.k * DT + dropped * DT
                self._last_lag = lag
        w.draw(self.scene(run, overlay))
        if run is not None and phase == "trial":
            if self.capture is not None:
                self._maybe_capture(run)
            run.flush_record()
        work = time.perf_counter() - start
        self.stats.frame_s.append(work)
        if lag is not None:
            self.stats.lag_s.append(lag)
        if work > self.clock.period:
            self.stats.overruns += 1
        if run is not None:
            run.dispatch()
        self.clock.wait_frame()
        return events

    def _maybe_capture(self, run: TrialRun) -> None:
        due = getattr(run, "_next_capture", 0)
        if run.k >= due or run.done:
            k = max(0, run.k - 1)
            if run.worker is not None:
                # a scaled copy now; the encoding in the background
                run.pending.append((_encode_and, self.capture, k, self.window.snapshot(), self.window,
                                    self.capture_width))
            else:
                self.capture(k, self.window.jpeg(self.capture_width))
            run._next_capture = run.k + int(round(1.0 / (CAPTURE_RATE * DT)))

    def scene(self, run: TrialRun | None, overlay: Overlay | None = None) -> SceneState:
        track = self.window.track
        if self.message and self.clock.now() > self._message_until:
            self.message = ""
        if run is None:
            return SceneState(pos=tuple(track.start), overlay=overlay, hints=self.hints, message=self.message)
        x, y, vx, vy = run.state()
        fh, fr = run.last_forces()
        s, lat = track.project(np.array([x, y]))
        he, re = run.effort()
        lag = "n/a (simulated clock)" if self.clock.simulated else f"{self._last_lag * 1e3:.2f} ms"
        hud = [("controller", run.ctrl.name), ("theta", f"{getattr(run.ctrl, 'theta_', 0.0):.3g}"),
               ("time", f"{run.t:.2f} s"), ("effort", f"human {he:.1f} N  robot {re:.1f} N"),
               ("lag", f"{lag}  overruns {self.stats.overruns}"), ("input", self.input.status())]
        cursor = self.input.cursor()
        return SceneState(pos=(x, y), force_human=fh, force_robot=fr, k=run.k, trail=run.trail(),
                          cursor=cursor, grabbing=run.device.cursor is not None,
                          outside=abs(float(lat)) > 0.5 * track.width,
                          progress=float(s) / track.length, hud=hud + self.hud_extra,
                          hints=self.hints, message=self.message, overlay=overlay)

    def run_trial(self, run: TrialRun, *, on_event=None) -> str:
        """Frames until the trial ends; returns ``"done"``, ``"aborted"`` (Esc) or ``"closed"``.

        ``on_event(event) -> str | None`` may end the trial early with its answer
        (free play's R and 1-4).
        """
        self.input.reset()
        if self.autopilot is not None:
            self.autopilot.reset()
        first = (self.stats.frames, len(self.stats.lag_s), self.stats.overruns, self.stats.dropped_steps)
        # the objects alive now (modules, the recorder, pygame) leave the collector's
        # view for the trial: a full collection over them took ~30 ms, two frames
        gc.freeze()
        try:
            return self._run_frames(run, on_event)
        finally:
            gc.unfreeze()
            st = self.stats
            f = np.asarray(st.frame_s[first[0]:]) * 1e3
            lag = np.asarray(st.lag_s[first[1]:]) * 1e3
            run.realtime = {
                "clock": st.clock, "frames": int(f.size), "frame_overruns": st.overruns - first[2],
                "dropped_steps": st.dropped_steps - first[3],
                "frame_ms_p99": float(np.percentile(f, 99)) if f.size else float("nan"),
                "lag_ms_p99": float(np.percentile(lag, 99)) if lag.size else float("nan")}

    def _run_frames(self, run: TrialRun, on_event) -> str:
        run.t0 = self.clock.now()
        while not run.done:
            for ev in self.frame(run, "trial"):
                if ev.type == pg.KEYDOWN and ev.key == pg.K_ESCAPE:
                    return "aborted"
                if on_event is not None:
                    answer = on_event(ev)
                    if answer:
                        return answer
            if self.window.closed:
                return "closed"
            if self.out_of_frames and not run.done:
                return "frames"
        return "done"

    def wait_key(self, phase: str, overlay: Overlay, run: TrialRun | None, keys: dict, timeout: float | None = None):
        """Show ``overlay`` until one of ``keys`` (pygame key -> answer) or Esc; returns the answer.

        Esc gives ``"aborted"``; closing the window ``"closed"``; ``timeout`` s gives None.
        """
        t_end = None if timeout is None else self.clock.now() + timeout
        while True:
            for ev in self.frame(run, phase, overlay=overlay):
                if ev.type == pg.KEYDOWN:
                    if ev.key == pg.K_ESCAPE:
                        return "aborted"
                    if ev.key in keys:
                        return keys[ev.key]
            if self.window.closed:
                return "closed"
            if self.out_of_frames:
                return "frames"
            if t_end is not None and self.clock.now() >= t_end:
                return None


def _encode_and(capture, k: int, surface, window: Window, width: int) -> None:
    capture(k, window.encode_jpeg(surface, width))


# -- a study's operator trial -----------------------------------------------------------
#: the instructions screen of a trial
INSTRUCTIONS = ("Move the disc from START to the GOAL, inside the corridor.",
                "The object is heavy; the robot may assist you.")


@dataclass
class OperatorOutcome:
    """What one operator trial gave the study manager.

    Attributes
    ----------
    status : str
        ``"done"``, ``"aborted"`` (Esc), ``"closed"`` (window closed) or
        ``"frames"`` (the loop's ``max_frames`` ran out).
    result : TrialResult or None
        The trial, when done.
    rating : int or None
        The 1-7 rating of the assistance, when asked and given.
    """

    status: str
    result: TrialResult | None = None
    rating: int | None = None

    @property
    def frame_overruns(self) -> int | None:
        """Frames of the trial whose work exceeded the frame period (for ``trials.csv``)."""
        if self.result is None or "realtime" not in self.result.info:
            return None
        return int(self.result.info["realtime"]["frame_overruns"])


def operator_trial(loop: OperatorLoop, controller, *, reference: Reference | None = None,
                   track: Track | None = None, time_limit: float = OPERATOR_TIME_LIMIT,
                   record=None, info: dict | None = None, title: str = "Trial",
                   ask_rating: bool = True, countdown: int = COUNTDOWN,
                   controller_params: dict | None = None,
                   instructions: list[str] | None = None) -> OperatorOutcome:
    """One trial for a person at the window: instructions, countdown, trial, feedback, rating.

    Parameters
    ----------
    loop : OperatorLoop
    controller : str or controllers.Controller
        Planned here if a name.
    reference : Reference, optional
    track : Track, optional
    time_limit : float
        s.
    record : trials.loop.Recorder, optional
        Receives the log; frames too, if it has ``frame(k, jpeg)`` and the loop captures.
    info : dict, optional
        Trial properties (participant, condition, trial index ...).
    title : str
        Heading of the instructions screen, e.g. "Trial 3 of 8".
    ask_rating : bool
    countdown : int
        Seconds of countdown.
    instructions : list of str, optional
        Lines of the instructions screen (default: :data:`INSTRUCTIONS`).

    Returns
    -------
    OperatorOutcome
        Esc at any screen gives status ``"aborted"`` and no result; the
        recording of an aborted trial is closed as interrupted.
    """
    track = track or loop.window.track
    ctrl = plan_controller(controller, reference, controller_params) if isinstance(controller, str) \
        else controller
    loop.window.set_reference(reference)
    hint = loop.input.hint
    lines = list(INSTRUCTIONS if instructions is None else instructions)
    answer = loop.wait_key("instructions", Overlay(title, [*lines, f"Input: {loop.input.name} - {hint}."],
                                                   hint="press Space to start  -  Esc to stop the session"),
        None, {pg.K_SPACE: "go", pg.K_RETURN: "go"})
    if answer != "go":
        return OperatorOutcome(answer or "aborted")
    for n in range(countdown, 0, -1):
        answer = loop.wait_key("countdown", Overlay(str(n), big=True), None, {}, timeout=1.0)
        if answer is not None:
            return OperatorOutcome(answer)

    run = TrialRun(ctrl, track, loop.input, time_limit=time_limit, record=record, info=info, reference=reference)
    previous = loop.capture
    if record is not None and loop.frames and hasattr(record, "frame"):
        loop.capture = record.frame
    try:
        status = loop.run_trial(run)
    except BaseException:
        run.abort()
        raise
    finally:
        loop.capture = previous
    if status != "done":
        run.abort()
        return OperatorOutcome(status)
    result = run.result()
    m = result.metrics
    lines = [("Goal reached in %.1f s" % m["completion_time"]) if m["reached_goal"] else "Time is up",
             f"RMS distance from the centre line: {m['rms_lateral_error'] * 1e3:.1f} mm",
             f"Time outside the corridor: {m['time_outside_corridor']:.1f} s",
             f"Your mean force: {m['human_effort_mean']:.1f} N   robot: {m['robot_effort_mean']:.1f} N"]
    answer = loop.wait_key("feedback", Overlay("Well done" if m["reached_goal"] else "Trial over", lines,
                                               hint="press Space to continue"),
                           run, {pg.K_SPACE: "go", pg.K_RETURN: "go"})
    if answer in ("aborted", "closed"):
        # the trial is finished and kept; only the rest of the flow is skipped
        return OperatorOutcome(answer, result=result)
    rating = None
    if ask_rating:
        keys = {getattr(pg, f"K_{i}"): i for i in range(1, 8)}
        keys.update({getattr(pg, f"K_KP{i}"): i for i in range(1, 8)})
        keys[pg.K_SPACE] = None
        r = loop.wait_key("rating", Overlay("Rate the assistance", [RATING_QUESTION],
                                            hint="press 1-7, or Space to skip"), run, keys)
        if r in ("aborted", "closed"):
            return OperatorOutcome(r, result=result)
        rating = r
    return OperatorOutcome("done", result=result, rating=rating)


def open_session(input_name: str = "mouse", *, headless: bool = False, autopilot: str | None = None,
                 frames: bool = True, realtime: bool | None = None, size=(960, 720), track: Track | None = None,
                 seed: int = 0, rating: int | None = 5) -> OperatorLoop:
    """A window and its frame loop for operator trials: the study manager's entry point.

    Parameters
    ----------
    input_name : {"mouse", "gamepad", "keyboard"}
    headless : bool
        SDL's dummy video driver (set before pygame starts); needs ``autopilot``
        for anything to move.
    autopilot : str, optional
        A scripted profile that drives the input: by posted mouse events for
        ``mouse``, through the device interface otherwise.
    frames : bool
        Send the window to recorders that take frames (``--no-frames``: False).
    realtime : bool, optional
        Lock frames to the wall clock; default: True unless headless.
    rating : int or None
        What the autopilot answers at the rating screen.

    Returns
    -------
    OperatorLoop
        Use with :func:`operator_trial`; close with ``loop.window.close()``.
    """
    import os

    from app.input_devices import make_input

    if headless:
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    track = track or Track()
    n = int(round(4 * OPERATOR_TIME_LIMIT / DT)) + 1
    pilot = None
    if autopilot is not None:
        profile_params(autopilot)
    window = Window(track, render_mode="rgb_array" if headless else "human", size=size, title="assistlab")
    try:
        if autopilot is not None and input_name == "mouse":
            inp = MouseInput()
            pilot = MouseAutopilot(autopilot, track, n, rating=rating)
        elif autopilot is not None:
            inp = scripted_input(autopilot, track, n, seed)
            pilot = ScreenAutopilot(rating)
        else:
            inp = make_input(input_name)
    except BaseException:
        window.close()
        raise
    live = (not headless) if realtime is None else realtime
    return OperatorLoop(window, inp, WallClock() if live else SimulatedClock(), autopilot=pilot, frames=frames)
