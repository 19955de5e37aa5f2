"""``assistlab play --device udp://HOST:PORT``: the window shows a trial that runs on a haptic device.

The person is at the device's handle (or, with the emulator, its scripted
person), so the window takes no force input: it draws the state the device
sends, the HUD says what the bridge does (round trip, lost packets, table
margin, watchdog), and the keys choose the controller.  Each run is one
session and one trial (:func:`assistlab.trials.device_trial.run_device_trial`,
table mode unless ``mode="direct"``): keys 0-4 end the run and start the next
with controller none or a-d, R restarts it, Esc quits.  A run that the device
ends is saved as ``OUT/run-NNN/`` (``trial.npz``, ``metrics.json``, ``link.json``, ``trial.rrd``)
when an output folder is given (a run ended otherwise leaves only its
``trial.rrd``, marked interrupted, which the next run overwrites).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from assistlab.app.bridge import protocol as P
from assistlab.app.window import SceneState, Window
from assistlab.trials.device_trial import run_device_trial
from assistlab.trials.recording.writer import Recorder

KEYS = {"0": "none", "1": "lqr", "2": "risk-neutral", "3": "risk-averse", "4": "risk-seeking"}
CONNECT_WAIT = 10.0   #: s: after a session the emulator builds its next person (a second or more)


class DevicePlay:
    """Runs at the window, through a device.

    Parameters
    ----------
    window : Window
    address : (str, int)
    name : str
        The first controller.
    reference : Reference or None
    params : callable
        ``params(name) -> dict``: each controller's plugin parameters (phase, theta).
    mode : {"table", "direct"}
    max_frames : int, optional
        Stop after this many frames (headless runs).
    out : Path, optional
    """

    def __init__(self, window: Window, address, name: str, reference, params, *, mode: str = "table",
                 max_frames: int | None = None, out: Path | None = None):
        self.window, self.address, self.name = window, address, name
        self.reference, self.params, self.mode = reference, params, mode
        self.max_frames, self.out = max_frames, out
        self.frames = 0
        self.finished = 0
        self.saved: list[Path] = []
        self._next: str | None = None
        self._quit = False
        self._trail: list[tuple[float, float]] = []
        self._client_stats = None

    def _on_frame(self, state, received: int) -> bool:
        pg = self.window.pg
        for ev in self.window.events():
            if ev.type == pg.QUIT or (ev.type == pg.KEYDOWN and ev.key == pg.K_ESCAPE):
                self._quit = True
            elif ev.type == pg.KEYDOWN and ev.unicode in KEYS and (self.reference is not None or ev.unicode == "0"):
                self._next = KEYS[ev.unicode]
            elif ev.type == pg.KEYDOWN and ev.unicode.lower() == "r":
                self._next = self.name
        self.frames += 1
        if self.max_frames is not None and self.frames >= self.max_frames:
            self._quit = True
        if state is None:
            pos, fh, fr, k, status = tuple(self.window.track.start), (0.0, 0.0), (0.0, 0.0), 0, 0
        else:
            pos, fh, fr, k, status = state.pos, state.f_human, state.f_robot, state.tick, state.status
            if not self._trail or self._trail[-1] != pos:
                self._trail.append(pos)
        why = [n for bit, n in ((P.STATUS_WATCHDOG, "watchdog"), (P.STATUS_TABLE_EMPTY, "table empty"),
                                (P.STATUS_ESTOP, "e-stop"), (P.STATUS_FORCE_LIMIT, "force limit"),
                                (P.STATUS_WORKSPACE_LIMIT, "workspace")) if status & bit]
        margin = "-" if state is None or state.table_end < 0 else f"{state.table_end - state.tick} ticks"
        hud = [("controller", self.name), ("device", f"udp://{self.address[0]}:{self.address[1]} ({self.mode})"),
               ("time", f"{k * 1e-3:.2f} s"), ("ticks received", str(received)),
               ("table margin", margin if self.mode == "table" else "-"),
               ("status", ", ".join(why) if why else ("waiting for the device" if state is None else "ok"))]
        trail = np.array(self._trail[-2000:]) if len(self._trail) > 1 else None
        self.window.draw(SceneState(pos=tuple(pos), force_human=tuple(fh), force_robot=tuple(fr), k=k, trail=trail,
                                    hud=hud, hints="0-4 controller, R restart, Esc quit"))
        return not (self._quit or self._next)

    def play(self) -> None:
        index = 1
        while not self._quit:
            self._trail = []
            folder = None if self.out is None else self.out / f"run-{index:03d}"
            record = None
            if folder is not None:
                folder.mkdir(parents=True, exist_ok=True)
                record = Recorder(folder / "trial.rrd")
            result = run_device_trial(self.name, address=self.address, reference=self.reference, mode=self.mode,
                                      controller_params=self.params(self.name), connect_wait=CONNECT_WAIT,
                                      on_frame=self._on_frame, track=self.window.track, record=record)
            if result.complete:
                self.finished += 1
                if folder is not None:
                    self.saved.append(result.save(folder))
                index += 1
            if result.info["ended"] == "silent":
                return
            if self._next:
                self.name, self._next = self._next, None

