"""A headless trial through the device bridge: the same controllers, the person on the device.

:func:`run_device_trial` plans the controller exactly as
:func:`assistlab.trials.loop.run_trial` does, opens a session with a device
(:class:`assistlab.app.bridge.client.DeviceClient`) and, until the device says
the trial ended:

* **table mode**: sends the rows of the plan for the next ``TABLE_ROWS`` ticks
  from the newest tick it has seen, at the start and then every ``1 / rate`` s
  (default 100 Hz); each state received feeds the plugin's 1 kHz law in order
  (a phase-aware plugin's estimator updates from them);
* **direct mode**: answers each newest state with the plugin's force for it.

The trial log is the device's states as received (rows of lost state packets are
missing: ``t`` says which ticks arrived); the device's own log is complete.  The
device's limit counts are not sent over the wire: the metrics' saturation counts
are zero here (the emulator's log holds them).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from assistlab import controllers
from assistlab.app.bridge import protocol as P
from assistlab.app.bridge.client import DeviceClient, TablePlanner
from assistlab.app.device import LimitCounts
from assistlab.app.track import Track
from assistlab.app.world import DT, discrete_model
from assistlab.models.errors import InputError
from assistlab.models.reference import Reference
from assistlab.trials.loop import GOAL_RADIUS, GOAL_SPEED
from assistlab.trials.metrics import trial_metrics

TABLE_RATE = 100.0      #: Hz, table re-sends
SILENCE = 1.0           #: s without a state packet: the device is gone, the trial is interrupted
FRAME_PERIOD = 1.0 / 60.0   #: s between ``on_frame`` calls (a window's frames)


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


def run_device_trial(controller="none", *, address, reference: Reference | None = None, mode: str = "table",
                     controller_params: dict | None = None, rate: float = TABLE_RATE, track: Track | None = None,
                     max_seconds: float = 120.0, clock=time.monotonic, on_state=None,
                     connect_wait: float = 3.0, on_frame=None) -> DeviceTrialResult:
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
        ``on_frame(latest_state or None, rows) -> bool``, every ``FRAME_PERIOD`` s (a window draws
        and reads its keys); returning False ends the trial (``info["ended"] = "aborted"``).

    Raises
    ------
    InputError
        No device answers, or it refuses the session (the reason named).
    """
    if not rate > 0:
        raise InputError(f"table rate must be positive, got {rate}")
    track = track or Track()
    dt = DT
    A, B = discrete_model(dt=dt)
    ctrl = controllers.get(controller, **(controller_params or {})) if isinstance(controller, str) else controller
    if ctrl.needs_reference and reference is None:
        raise InputError(f"controller '{ctrl.name}' needs a reference (--reference REF.npz)")
    ctrl.plan(A, B, dt, reference)
    planner = TablePlanner(ctrl, dt)
    client = DeviceClient(address, mode=mode, dt=dt)
    try:
        ack = client.connect(wait=connect_wait)
        rows, link, complete = _session(client, planner, mode, 1.0 / rate, max_seconds, clock, on_state, on_frame)
        client.stop()
    finally:
        client.close()
    ticks = np.array(sorted(rows), dtype=int)
    table = np.array([rows[k] for k in ticks]).reshape(-1, 10)
    log = {"t": ticks * dt, "pos": table[:, 0:2], "vel": table[:, 2:4], "force_human": table[:, 4:6],
           "force_robot": table[:, 6:8], "status": table[:, 8].astype(np.uint32)}
    if mode == "table":
        log["table_margin"] = table[:, 9].astype(np.int64)   # ticks of plan the device held beyond this one
    n = int(ticks[-1]) + 1 if len(ticks) else 0
    applied = ctrl.applied(n) if n else {}
    for key, value in applied.items():
        log[key] = np.asarray(value)[ticks]
    ended = link["ended"]
    last = table[-1] if len(ticks) else None
    reached = last is not None and bool(math.hypot(last[0] - track.goal[0], last[1] - track.goal[1]) < GOAL_RADIUS
                                        and math.hypot(last[2], last[3]) < GOAL_SPEED)
    metrics = trial_metrics(log, track, dt, reached, LimitCounts()) if len(ticks) >= 2 else {}
    info = {"controller": ctrl.name, "theta": getattr(ctrl, "theta_", 0.0), "mode": mode, "dt": dt,
            "device": f"udp://{address[0]}:{address[1]}", "table_rate": rate,
            "device_limits": {"force_max": ack.force_max, "timeout": ack.timeout, "ramp": ack.ramp}}
    info["ended"] = ended
    return DeviceTrialResult(log=log, metrics=metrics, info=info, link=link, complete=complete)


def _session(client: DeviceClient, planner: TablePlanner, mode: str, period: float, max_seconds: float,
             clock, on_state, on_frame):
    rows: dict[int, tuple] = {}
    seqs: dict[int, int] = {}
    table = mode == "table"
    H = P.TABLE_ROWS
    if table:
        client.send_table(0, planner.rows(0, H))
    t0 = t_sent = t_heard = clock()
    latest = None
    margin = None
    flagged = {"watchdog": 0, "table_empty": 0, "ramping": 0}
    ended = None
    t_frame = -FRAME_PERIOD
    while ended is None:
        now = clock()
        if now - t0 > max_seconds:
            ended = "time"
            break
        states = client.poll(wait=0.0005)
        now = clock()
        force = None
        for s in states:
            t_heard = now
            if on_state is not None:
                on_state(s)
            if s.status & P.STATUS_TRIAL_END:
                ended = "trial end"
                break
            prev = seqs.get(s.tick)
            if prev is None or ((s.seq - prev) & 0xFFFFFFFF) < 1 << 31:   # the newest packet of a tick wins
                seqs[s.tick] = s.seq        # (tick 0 repeats until the trial starts)
                rows[s.tick] = (*s.pos, *s.vel, *s.f_human, *s.f_robot, s.status, s.table_end - s.tick)
            if latest is not None and s.tick <= latest.tick:
                continue       # late (reordered): logged, but the control moved on
            f = planner.observe(s.tick, *s.pos, *s.vel)
            if f is not None:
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
        if ended is not None:
            break
        if now - t_heard > SILENCE:
            ended = "silent"
            break
        if on_frame is not None and now - t_frame >= FRAME_PERIOD:
            t_frame = now
            if on_frame(latest, rows) is False:
                ended = "aborted"
                break
        if latest is None:
            continue
        if table:
            if now - t_sent >= period:
                client.send_table(latest.tick, planner.rows(latest.tick, H))
                t_sent = now
        elif force is not None:
            client.send_force(latest.tick, force)
    st = client.stats
    rtt = np.array(st.rtt) if st.rtt else np.array([np.nan])
    link = {"states": st.states, "lost": st.lost, "late": st.late, "duplicates": st.duplicates,
            "drops": dict(st.drops), "sent": st.sent,
            "rtt_p50": float(np.nanpercentile(rtt, 50)), "rtt_p99": float(np.nanpercentile(rtt, 99)),
            "rtt_samples": len(st.rtt), "table_margin_min": margin, "status_ticks": flagged, "ended": ended}
    if ended == "silent":
        print(f"device trial interrupted: the device stopped answering for {SILENCE:g} s "
              f"(kept {len(rows)} ticks)", flush=True)
    return rows, link, ended == "trial end"
