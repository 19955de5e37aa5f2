"""One operator trial's physics and log: :class:`TrialRun`, advanced by a frame loop.

The frame loop (:mod:`assistlab.trials.operator.frames`) advances the run, at 1 kHz in
sub-steps of each display frame, to the step its clock says; the run keeps the
log and hands it, in chunks, to a recorder through a :class:`assistlab.trials.operator.clock.RecordWorker`.

The ticks are the stepping kernel's (:class:`assistlab.trials.kernel.Kernel`), as in a
headless trial, with the input device as the person: the trial's data have the headless
layout (``assistlab.trials.loop``), row k holding the state at k and the forces applied
from k to k+1, the human force the one the device's sensor read (with the mouse, the
virtual coupling's force, :mod:`assistlab.app.coupling`), so eq. (3) holds with
``u = force_human + force_robot``.
"""

from __future__ import annotations

import math

import numpy as np

from assistlab import controllers
from assistlab.app.coupling import CoupledDevice, VirtualCoupling
from assistlab.app.input_devices import InputDevice
from assistlab.app.track import Track
from assistlab.app.world import World
from assistlab.models.basics.errors import InputError
from assistlab.models.plant import DT
from assistlab.models.reference import Reference
from assistlab.trials.kernel import Kernel
from assistlab.trials.loop import LogView, TrialResult
from assistlab.trials.metrics import trial_metrics
from assistlab.trials.operator.clock import RecordWorker

TRAIL_SECONDS = 3.0        #: s of trail behind the object


def arm_params(input_name: str, coupling: VirtualCoupling | None = None) -> dict:
    """The impedance between the person's intent and the object for an input, as plugin parameters.

    With the mouse the person's intent is the cursor, and the virtual coupling is the impedance
    between it and the object, known exactly: ``u_h[k] = K_c (c - x[k+1]) + B_c (c_dot - v[k])``
    (:mod:`assistlab.app.coupling`) with ``x[k+1] = x[k] + dt v[k]`` (eq. (3), ``B``'s position rows
    are 0), i.e. a stiffness ``K_c`` on ``x[k]`` and a damping ``B_c + K_c dt`` on ``v[k]``, the form of
    :class:`assistlab.models.phase.RobotDisplacement`.  A gamepad or the keys are direct forces (the
    person closes the loop by eye): ``{}``, the plugin's assumed arm.  Saturation (``force_max``) is
    not modelled.

    Parameters
    ----------
    input_name : str
        ``InputDevice.name``: "mouse", "gamepad", "keyboard", "scripted", ...
    coupling : VirtualCoupling, optional
        The run's coupling (default: :class:`VirtualCoupling`'s, the one :class:`TrialRun` uses).

    Returns
    -------
    dict
        ``{"arm_stiffness": N/m, "arm_damping": Ns/m}`` for the mouse, else ``{}``.
    """
    if input_name != "mouse":
        return {}
    c = coupling or VirtualCoupling()
    return {"arm_stiffness": c.stiffness, "arm_damping": c.damping + c.stiffness * DT}


def plan_controller(controller, reference: Reference | None, params: dict | None = None, arm: dict | None = None):
    """A planned controller from a registry name (or an instance), checked against the reference.

    ``arm`` (:func:`arm_params`) is added to ``params`` of a phase-aware plan (``phase`` other than
    "time"); ``arm_stiffness`` / ``arm_damping`` given in ``params`` win.
    """
    params = dict(params or {})
    if arm and params.get("phase", "time") != "time":
        params = {**arm, **params}
    ctrl = controllers.get(controller, **params) if isinstance(controller, str) else controller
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
    controller : assistlab.controllers.Controller
        Planned (:func:`plan_controller`).
    track : Track
    input_device : InputDevice
    time_limit : float
        s; the trial ends there at the latest.
    coupling : VirtualCoupling, optional
    stop_at_goal : bool
        End at the goal (within ``GOAL_RADIUS``, below ``GOAL_SPEED``), as headless trials do.
    record : assistlab.trials.loop.Recorder, optional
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
        self.stop_at_goal = stop_at_goal
        self.kernel = Kernel(self.device, input_device.force, controller.loop_force(), goal=track.goal,
                             n_max=self.n_max, reads_human=controller.reads_human, stop_at_goal=stop_at_goal,
                             dt=DT).begin()
        self.buf = self.kernel.buf
        self.view = LogView(self.buf, track)
        self.record = record
        self._flushed = 0
        self.info = dict(info or {}, controller=controller.name, controller_params=controller.json_params(),
                         reference_sha256=None if reference is None else reference.sha256,
                         theta=getattr(controller, "theta_", 0.0), human="operator", input=input_device.name, dt=DT)
        self.worker = None
        self.pending: list[tuple] = []
        #: clock time of step 0 (set by the frame loop; moved on by time dropped after stalls)
        self.t0: float | None = None
        self._effort_sum = [0.0, 0.0]
        self._effort_rows = 0
        #: step from which the frame loop captures the window next (moved on by each capture)
        self.next_capture = 0
        #: frames, overruns, p99 frame time and lag of this trial (set by OperatorLoop.run_trial)
        self.realtime: dict | None = None
        if record is not None:
            record.begin(self.info, track, reference, controller)
            self.worker = RecordWorker()

    def advance(self, k_target: int) -> None:
        """Run steps until ``k`` rows are logged up to ``k_target`` (or the trial ends)."""
        self.view.rows = self.kernel.run(k_target)

    @property
    def k(self) -> int:
        """Rows logged."""
        return self.kernel.rows

    @property
    def done(self) -> bool:
        return self.kernel.done

    @property
    def reached(self) -> bool:
        """The trial ended at the goal (its last row's state is at it)."""
        return self.kernel.reached

    def flush_record(self) -> None:
        """Send the rows logged since the last chunk once a chunk is full (or the trial is done).

        Kept out of :meth:`advance` so that the recording's cost lands after the
        frame is drawn, not between the clock and the physics.
        """
        k = self.k
        if self.record is not None and k > self._flushed and (self.done or k - self._flushed >= self.record.chunk_steps):
            self.pending.append((self.record.chunk, self.view.views(k), self._flushed, k, self.done))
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
        n = self.kernel.k          # the steps taken: every row but one that ended the trial at the goal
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
        # the reference and gains as applied (copies; the stationary gain past the horizon;
        # phase-aware plugins add phase and phase_rate)
        log.update(ctrl.applied(n))
        metrics = trial_metrics(log, self.track, DT, self.reached, self.device.limits,
                                lateral=self.view.lateral(n))
        self.info["coupling_saturation_steps"] = self.device.coupling_saturated
        if self.realtime is not None:
            self.info["realtime"] = dict(self.realtime)
        if self.record is not None:
            record, self.record = self.record, None
            try:
                self.dispatch()
                self.worker.close()   # re-raises a recording job's error
            except BaseException:
                record.end(self.view.views(n), None, complete=False)
                raise
            record.end(self.view.views(n, extra=log), metrics if complete else None, complete=complete)
        return TrialResult(log=log, metrics=metrics, info=dict(self.info))

    def abort(self) -> None:
        """Close the recording as interrupted (the trial is not kept)."""
        if self.record is not None:
            record, self.record = self.record, None
            try:
                self.dispatch()
                self.worker.close()
            finally:
                record.end(self.view.views(self.k), None, complete=False)

