"""A headless trial through the device bridge: the same controllers, the person on the device.

:func:`run_device_trial` plans the controller exactly as
:func:`assistlab.trials.loop.run_trial` does, opens a session with a device
(:class:`assistlab.app.bridge.client.DeviceClient`) and, until the device says
the trial ended:

* **table mode**: sends the rows of the plan for the next ``PLAN_ROWS`` ticks
  from the newest tick it has seen (``PLAN_SEGMENTS`` Table packets), at the
  start and then every ``1 / rate`` s (default ``TABLE_RATE``); a plan that moves
  while the trial runs (a phase estimate, adaptive-risk) right after each of its
  law's updates instead (the first state of each ``UPDATE_EVERY``-tick block), and
  after ``HOLD_RESEND`` periods without one;
* **direct mode**: answers each newest state with the plugin's force for it.

The device runs the ticks (state, the person's force through its sensor, the
robot force, its step); each state received in order is a tick of the stepping
kernel (:meth:`assistlab.trials.kernel.Kernel.receive`), as in process: the
plugin's 1 kHz law answers it (a phase-aware plugin's estimator updates from
them, told the force the device applied), and the trial ends at the goal and
the time limit by the in-process test.

The trial log is the device's states as received (rows of lost state packets are
missing: ``t`` says which ticks arrived); the device's own log is complete.  The
device's limit counts are not sent over the wire: the metrics' saturation counts
are zero here (the emulator's log holds them).

Recording (``record=``, a :class:`assistlab.trials.recording.writer.Recorder`):
the layout of an in-process trial (docs/reference/recordings.md) on the device's ticks,
``sim_time = tick dt``; a tick whose state never arrived is a row of NaN
(``/signals/bridge/received`` says 0 there), so the recording's rows are the
ticks ``0 .. N-1`` while the trial file keeps only the received ones.  The
bridge's own signals (:data:`assistlab.trials.schema.BRIDGE_ARRAYS`), per
tick as the host saw them when that tick's state arrived: ``/signals/bridge/rtt``
(the newest round trip, s), ``/signals/bridge/packets`` (device packets lost and
late so far), ``/signals/bridge/table_margin`` (ticks of plan the device held
beyond the tick, table mode), ``/signals/bridge/watchdog`` (the watchdog, table-empty and
ramping status bits, 0/1) and ``/signals/bridge/status`` (all status bits).
The rows are written when the trial ends, not while it runs: a chunk written in
the session loop stalled the host's table re-sends by 20-60 ms under load (one
core busy), past the device's 40 ms watchdog: 38-219 ramping ticks a 10.7 s
trial with chunks of 500-8000 rows against 0 with the rows written at the end
(2026-12-16).  A device that falls silent, a Ctrl-C or an error still ends the
recording with every tick received, marked ``interrupted``; a host killed
outright (SIGKILL) leaves the recording with its scene and no rows (the
device's own log is complete).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from assistlab import controllers
from assistlab.app.bridge import protocol as P
from assistlab.app.bridge.client import DeviceClient, TablePlanner
from assistlab.app.bridge.safety import WATCHDOG_TIMEOUT
from assistlab.app.device import LimitCounts
from assistlab.app.track import Track
from assistlab.controllers.phase_plan import UPDATE_EVERY
from assistlab.models.basics.errors import InputError
from assistlab.models.basics.fileio import atomic_savez, atomic_write_text
from assistlab.models.plant import DT, discrete_model
from assistlab.models.reference import Reference
from assistlab.trials.kernel import Kernel
from assistlab.trials.metrics import trial_metrics

TABLE_RATE = 100.0      #: Hz, table re-sends
#: a moving plan's fallback re-send, in table periods without an update (its 132-tick rows outlast 10 ms by far)
HOLD_RESEND = 5
SILENCE = 1.0           #: s without a state packet: the device is gone, the trial is interrupted
#: exit code of ``assistlab device trial`` for a trial interrupted by the link (the device fell silent, or closed
#: the session while this host was paused past its session timeout): what arrived is kept, marked interrupted
INTERRUPTED_EXIT = 3
FRAME_PERIOD = 1.0 / 60.0   #: s between ``on_frame`` calls (a window's frames)

# columns of the host's per-tick buffer (NaN: the tick's state never arrived)
_X, _VX, _FH, _FR, _STATUS, _MARGIN, _RTT, _LOST, _LATE, _SEQ, _LATERAL, _ARRIVED = 0, 2, 4, 6, 8, 9, 10, 11, 12, 13, 14, 15
_WIDTH = 16
_FLAGS = (P.STATUS_WATCHDOG, P.STATUS_TABLE_EMPTY, P.STATUS_RAMPING)


@dataclass
class DeviceTrialResult:
    """A trial run through the bridge.

    Attributes
    ----------
    log : dict
        ``t, pos, vel, force_human, force_robot, status`` (and in table mode ``table_margin``, ticks)
        of the ticks received; assisted trials
        add ``ref_mean``, ``gains`` (and ``phase``, ``phase_rate``) as the host's plugin computed them.
    metrics : dict
    info : dict
    link : dict
        Received, lost and late state packets, drops by reason, RTT p50/p99 (s), the smallest
        table margin (ticks), watchdog ticks (status bits seen).
    complete : bool
        False when the device stopped answering (the log keeps what arrived).
    """

    log: dict
    metrics: dict
    info: dict = field(default_factory=dict)
    link: dict = field(default_factory=dict)
    complete: bool = True

    def save(self, out_dir) -> Path:
        """Write ``trial.npz``, ``metrics.json`` and ``link.json`` into ``out_dir`` (atomically)."""
        out = Path(out_dir)
        atomic_savez(out / "trial.npz", **self.log, info=np.array(json.dumps(self.info)))
        atomic_write_text(out / "metrics.json", json.dumps(self.metrics, indent=2) + "\n")
        atomic_write_text(out / "link.json", json.dumps(self.link, indent=2) + "\n")
        return out


class _Ticks:
    """The device's states by tick as the host received them: a growing (ticks, _WIDTH) buffer, NaN where none."""

    def __init__(self, track: Track):
        self.track = track
        self.buf = np.full((4096, _WIDTH), np.nan)
        self.n = 0            # ticks 0 .. n-1 seen (the highest received + 1)
        self.frozen = 0       # rows below are final (their lateral error projected)
        self.received = 0

    def put(self, s: P.State, rtt: float, lost: int, late: int, arrived: float = math.nan) -> None:
        k = s.tick
        if k >= self.buf.shape[0]:
            grown = np.full((max(2 * self.buf.shape[0], k + 1), _WIDTH), np.nan)
            grown[:self.n] = self.buf[:self.n]
            self.buf = grown
        row = self.buf[k]
        if not math.isnan(row[_SEQ]):
            if ((s.seq - int(row[_SEQ])) & 0xFFFFFFFF) >= 1 << 31:
                return        # an older packet of a tick already held (tick 0 repeats until the trial starts)
        else:
            self.received += 1
        row[:_LATERAL] = (*s.pos, *s.vel, *s.f_human, *s.f_robot, s.status,
                          s.table_end - s.tick if s.table_end >= 0 else np.nan, rtt, lost, late, s.seq)
        row[_ARRIVED] = arrived
        self.n = max(self.n, k + 1)

    def freeze(self, k1: int) -> None:
        """Rows below ``k1`` become final; their lateral error is projected (once)."""
        k0 = self.frozen
        if k1 <= k0:
            return
        rows = self.buf[k0:k1]
        ok = ~np.isnan(rows[:, _SEQ])
        if ok.any():
            rows[ok, _LATERAL] = self.track.project(rows[ok, _X:_X + 2])[1]
        self.frozen = k1

    def ticks(self) -> np.ndarray:
        return np.flatnonzero(~np.isnan(self.buf[:self.n, _SEQ]))

    def dense(self, n: int, table: bool) -> dict:
        """Per-tick arrays of ticks < n (frozen), NaN where no state arrived: a recorder's log.

        ``host_time`` is when each state arrived, s on the session's ``clock`` (``time.monotonic``,
        which is also liblsl's clock): an LSL stream stamps the rows from it
        (:class:`assistlab.trials.lsl.LslTrialStream`).
        """
        b = self.buf[:n]
        status = b[:, _STATUS]
        bits = np.nan_to_num(status).astype(np.uint32)
        flags = np.column_stack([(bits & f) != 0 for f in _FLAGS]).astype(float)
        flags[np.isnan(status)] = np.nan
        log = {"t": np.arange(n) * DT, "pos": b[:, _X:_X + 2], "vel": b[:, _VX:_VX + 2],
               "force_human": b[:, _FH:_FH + 2], "force_robot": b[:, _FR:_FR + 2], "lateral": b[:, _LATERAL],
               "status": status, "bridge_rtt": b[:, _RTT], "bridge_packets": b[:, _LOST:_LATE + 1],
               "bridge_watchdog": flags, "received": (~np.isnan(b[:, _SEQ])).astype(float),
               "host_time": b[:, _ARRIVED]}
        if table:
            log["table_margin"] = b[:, _MARGIN]
        return log


def run_device_trial(controller="none", *, address, reference: Reference | None = None, mode: str = "table",
                     controller_params: dict | None = None, rate: float = TABLE_RATE, track: Track | None = None,
                     max_seconds: float = 120.0, clock=time.monotonic, on_state=None,
                     connect_wait: float = 3.0, on_frame=None, record=None, info: dict | None = None,
                     timeout: float = WATCHDOG_TIMEOUT, time_limit: float | None = None, key: bytes | None = None,
                     bind=None) -> DeviceTrialResult:
    """Run one trial with the device at ``address`` (``(host, port)``).

    Parameters
    ----------
    controller : str or Controller
    address : (str, int)
    reference : Reference, optional
    mode : {"table", "direct"}
    controller_params : dict, optional
    rate : float
        Table re-send rate, Hz (50-100 Hz is the protocol's range; any positive rate works).
    track : Track, optional
    max_seconds : float
        Wall-time bound of the whole trial, s.
    on_state : callable, optional
        Called with each received :class:`~assistlab.app.bridge.protocol.State` (tests use it).
    connect_wait : float
        s to wait for the device's answer to the hello.
    on_frame : callable, optional
        ``on_frame(latest_state or None, received) -> bool`` (``received``: ticks received so far),
        every ``FRAME_PERIOD`` s (a window draws and reads its keys); returning False ends the
        trial (``info["ended"] = "aborted"``).
    record : assistlab.trials.loop.Recorder, optional
        Receives the per-tick log when the trial ends (module docstring); opened before the
        handshake.
    info : dict, optional
        Extra trial properties (participant, condition, ...) stored with the log and recording.
    timeout : float
        Watchdog timeout the hello asks for, s (the device enforces the lower of its own and this).
    time_limit : float, optional
        s: the trial ends (complete) at the state of tick ``round(time_limit / dt)``, as
        ``run_trial`` ends at its last row.  The trial also ends at the goal (within
        ``GOAL_RADIUS``, below ``GOAL_SPEED``) and when the device says so (``STATUS_TRIAL_END``).
    key : bytes, optional
        The link's pre-shared key (:func:`assistlab.app.bridge.auth.load_key`); without one, only
        a device on loopback is reached.
    bind : str, optional
        The local address (default: the source address of the route to the device).

    Raises
    ------
    InputError
        No device answers, or it refuses the session (the reason named).
    """
    if not rate > 0:
        raise InputError(f"table rate must be positive, got {rate}")
    if time_limit is not None and not (math.isfinite(time_limit) and time_limit > 0):
        raise InputError(f"time limit must be a positive number of seconds, got {time_limit!r}")
    track = track or Track()
    dt = DT
    A, B = discrete_model(dt=dt)
    ctrl = controllers.get(controller, **(controller_params or {})) if isinstance(controller, str) else controller
    if ctrl.needs_reference and reference is None:
        raise InputError(f"controller '{ctrl.name}' needs a reference (--reference REF.npz)")
    if reference is not None and abs(reference.dt - dt) > 1e-12:
        raise InputError(f"{reference.source}: dt={reference.dt} s, but the device runs at dt={dt} s")
    ctrl.plan(A, B, dt, reference)
    if mode == "table" and not ctrl.rows_carry_law():
        # the host's law reads each state's human force, but the device applies table rows of state feedback
        raise InputError(f"controller '{ctrl.name}' applies a force in proportion to the human force the device "
                         "measures each tick, which table rows (gains, reference, feed-forward) cannot carry: "
                         "run it in direct mode (--mode direct) or in process (assistlab trial, play)")
    planner = TablePlanner(ctrl, dt)
    # a device's tick cannot run ahead of the wall clock: a State naming a tick past twice the trial's
    # wall-time bound is dropped (the host's per-tick buffer would grow to it)
    client = DeviceClient(address, mode=mode, dt=dt, timeout=timeout, key=key, bind=bind,
                          max_tick=int(2 * max_seconds / dt) + P.PLAN_ROWS if math.isfinite(max_seconds) else P.MAX_TICK)
    ticks = _Ticks(track)
    table = mode == "table"
    info = dict(info or {}, controller=ctrl.name, controller_params=ctrl.json_params(),
                reference_sha256=None if reference is None else reference.sha256,
                theta=getattr(ctrl, "theta_", 0.0), human="device", mode=mode, dt=dt,
                device=f"udp://{address[0]}:{address[1]}", table_rate=rate, session=f"{client.token:08x}")
    try:
        if record is not None:
            # before the handshake: opening a recording takes up to a second, and a device whose
            # host is silent that long after the handshake closes the session
            record.begin(info, track, reference, ctrl)
        try:
            ack = client.connect(wait=connect_wait)
        except BaseException:
            if record is not None:   # nothing ran: no recording
                record.end(ticks.dense(0, table), None, complete=False)
                if getattr(record, "path", None) is not None:      # an LSL stream alone has no file
                    Path(record.path).unlink(missing_ok=True)
            raise
        info["device_limits"] = {"force_max": ack.force_max, "timeout": ack.timeout, "ramp": ack.ramp}
        try:
            n_max = None if time_limit is None else int(round(time_limit / dt)) + 1
            # the device runs the ticks; the kernel answers each (the plugin's law) and ends the trial
            kernel = Kernel(None, None, ctrl.loop_force(), goal=track.goal, n_max=n_max, dt=dt,
                            reads_human=ctrl.reads_human, robot_applied=None if planner.pf is None else planner.pf.applied_force)
            link = _session(client, planner, kernel, ticks, mode, 1.0 / rate, max_seconds, clock, on_state, on_frame,
                            record)
        except BaseException:    # Ctrl-C included: the recording keeps what arrived, marked interrupted
            client.stop(reason=2)
            if record is not None:
                ticks.freeze(ticks.n)
                record.end(ticks.dense(ticks.n, table), None, complete=False)
            raise
        client.stop()
    finally:
        client.close()
    ended = link["ended"]
    complete = ended in ("trial end", "goal", "time limit")
    n = ticks.n
    ticks.freeze(n)
    got = ticks.ticks()
    b = ticks.buf[got]
    log = {"t": got * dt, "pos": b[:, _X:_X + 2], "vel": b[:, _VX:_VX + 2], "force_human": b[:, _FH:_FH + 2],
           "force_robot": b[:, _FR:_FR + 2], "status": b[:, _STATUS].astype(np.uint32)}
    if table:
        log["table_margin"] = np.nan_to_num(b[:, _MARGIN], nan=-1).astype(np.int64)   # ticks of plan held beyond
    applied = {key: np.asarray(value) for key, value in (ctrl.applied(n) if n else {}).items()}
    for key, value in applied.items():
        # a plugin's record ends at the last tick it observed (a reordered last state was not): held
        log[key] = value[np.minimum(got, len(value) - 1)]
    reached = kernel.reached      # at the last tick received in order: the highest
    metrics = (trial_metrics(log, track, dt, reached, LimitCounts(), lateral=b[:, _LATERAL])
               if len(got) >= 2 else {})
    info["ended"] = ended
    if record is not None:
        record.end(dict(ticks.dense(n, table), **applied), metrics if complete else None, complete=complete)
    return DeviceTrialResult(log=log, metrics=metrics, info=info, link=link, complete=complete)


def _session(client: DeviceClient, planner: TablePlanner, kernel: Kernel, ticks: _Ticks, mode: str, period: float,
             max_seconds: float, clock, on_state, on_frame, record) -> dict:
    table = mode == "table"
    H = P.PLAN_ROWS
    stats = client.stats
    sent_block = 0                # the law's update block (UPDATE_EVERY ticks) of the last table sent
    if table:
        client.send_plan(0, planner.rows(0, H))
    t0 = t_sent = t_heard = clock()
    latest = None
    margin = None
    flagged = {"watchdog": 0, "table_empty": 0, "ramping": 0}
    ended = None
    t_frame = -FRAME_PERIOD
    stall = 0.0            # the longest this loop went between two turns (a host not scheduled, SIGSTOP)
    last_turn = t0
    while ended is None:
        now = clock()
        if now - t0 > max_seconds:
            ended = "time"
            break
        states = client.poll(wait=0.0005)
        now = clock()
        stall, last_turn = max(stall, now - last_turn), now     # a pause anywhere in a turn shows here
        force = None
        for s in states:
            t_heard = now
            if on_state is not None:
                on_state(s)
            if s.status & P.STATUS_HOST_LOST:
                ended = "host lost"    # the device closed the session: this host was silent past its timeout
                break
            if s.status & P.STATUS_TRIAL_END:
                ended = "trial end"
                break
            waiting = bool(s.status & P.STATUS_WAITING)
            if not waiting:    # a device waiting for its first plan: answered below, not a row of the trial
                ticks.put(s, stats.rtt[-1] if stats.rtt else np.nan, stats.lost, stats.late, now)
            f = kernel.receive(s.tick, *s.pos, *s.vel, *s.f_human, *s.f_robot, waiting=waiting)
            if f is None:
                continue       # late (reordered) or repeated: logged, but the control moved on
            force = f
            latest = s
            if s.status & P.STATUS_WATCHDOG:
                flagged["watchdog"] += 1
            if s.status & P.STATUS_TABLE_EMPTY and s.tick > 0:
                flagged["table_empty"] += 1
            if s.status & P.STATUS_RAMPING:
                flagged["ramping"] += 1
            if table and s.table_end >= 0 and s.tick > 0:
                m = s.table_end - s.tick
                margin = m if margin is None else min(margin, m)
            if kernel.done:            # as run_trial: this tick is the last row
                ended = "goal" if kernel.reached else "time limit"
                break
        if ended is not None:
            break
        if now - t_heard > SILENCE:
            ended = "silent"
            break
        if on_frame is not None and now - t_frame >= FRAME_PERIOD:
            t_frame = now
            if on_frame(latest, ticks.received) is False:
                ended = "aborted"
                break
        if latest is None:
            continue
        if table:
            block = latest.tick // UPDATE_EVERY
            if planner.moves:      # right after the law's update: only the link's latency between plan and rows
                # (a device still waiting for its first plan, which may have been lost, gets it on the table clock)
                hold = period if latest.status & P.STATUS_WAITING else HOLD_RESEND * period
                due = block != sent_block or now - t_sent >= hold
            else:
                due = now - t_sent >= period
            if due:
                client.send_plan(latest.tick, planner.rows(latest.tick, H))
                t_sent, sent_block = now, block
        elif force is not None:
            client.send_force(latest.tick, force)
    rtt = np.array(stats.rtt) if stats.rtt else np.array([np.nan])
    link = {"states": stats.states, "lost": stats.lost, "late": stats.late, "duplicates": stats.duplicates,
            "drops": dict(stats.drops), "sent": stats.sent,
            "rtt_p50": float(np.nanpercentile(rtt, 50)), "rtt_p99": float(np.nanpercentile(rtt, 99)),
            "rtt_samples": len(stats.rtt), "table_margin_min": margin, "status_ticks": flagged, "ended": ended,
            "host_stall_max": stall}
    kept = f"kept {ticks.received} ticks{'; recording marked interrupted' if record is not None else ''}"
    if ended == "silent":
        print(f"device trial interrupted: the device stopped answering for {SILENCE:g} s ({kept})", flush=True)
    elif ended == "host lost":
        print(f"device trial interrupted: the device closed the session, having heard nothing from this host for its "
              f"session timeout (this host did not run for {stall:.2f} s; {kept})", flush=True)
    return link
