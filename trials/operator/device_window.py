"""``assistlab device emulate --operator``: the window's input as the person at the emulated device.

The reference emulator (:class:`assistlab.app.bridge.emulator.Emulator`) runs
its 1 kHz loop; between ticks, every 1/60 s, :class:`EmulatorWindow` reads the
window's events into the input (:func:`assistlab.app.input_devices.make_input`:
the mouse drags the object through the virtual coupling of
:mod:`assistlab.app.coupling`, a gamepad stick or the arrow keys push it
directly, as in ``assistlab play``) and draws the scene the device holds
(:class:`assistlab.app.window.Window`).  The session's device is a
:class:`~assistlab.app.coupling.CoupledDevice`, so the human force of each
state is what the coupling applied in that tick's step; the robot force is the
host's, through the device's safety layer.

Headless (SDL's dummy driver) a :class:`assistlab.trials.operator.autopilot.MouseAutopilot`
posts the mouse events a person would, at the device's tick.  Drawing a frame
takes a few ms of the loop: the ticks it delays run at once after it (the
emulator's catch-up), so the device's tick gaps show the frame period.
"""

from __future__ import annotations

import numpy as np

from assistlab.app.bridge import protocol as P
from assistlab.app.coupling import CoupledDevice
from assistlab.app.input_devices import InputDevice
from assistlab.app.window import SceneState, Window

TRAIL = 3000   #: ticks of trail drawn behind the object


class EmulatorWindow:
    """The emulator's window: the input of the person at the device, the scene the device holds.

    Use it as ``Emulator(make_person=w.make_person(n_max), make_device=w.make_device, on_frame=w)``.

    Parameters
    ----------
    window : Window
    input_device : InputDevice
        The person's input (mouse, gamepad, keyboard).
    autopilot : MouseAutopilot, optional
        Posts mouse events each frame (headless runs).
    max_frames : int, optional
        Stop the emulator after this many frames.
    """

    def __init__(self, window: Window, input_device: InputDevice, autopilot=None, max_frames: int | None = None):
        self.window, self.input, self.autopilot = window, input_device, autopilot
        self.max_frames = max_frames
        self.frames = 0
        self.quit = False

    def make_person(self, n_max: int):
        """``make_person(session) -> (person, n_max)`` for the Emulator: the input, reset per session."""
        def make(_session):
            self.input.reset()
            if self.autopilot is not None:
                self.autopilot.reset()
            return self.input, n_max
        return make

    def make_device(self, world, force_max: float) -> CoupledDevice:
        return CoupledDevice(world, robot_force_max=force_max)

    def __call__(self, emu) -> bool:
        """One frame (the Emulator's ``on_frame``): events, input, drawing; False to stop."""
        win, pg = self.window, self.window.pg
        live = emu.peer is not None and emu.device is not None and emu.ended is None
        k = emu.tick if live else 0
        if self.autopilot is not None and live and emu.started:
            self.autopilot.post("trial", k, win.view)
        for ev in win.events():
            if ev.type == pg.QUIT or (ev.type == pg.KEYDOWN and ev.key == pg.K_ESCAPE):
                self.quit = True
            self.input.handle(ev, win.view)
        if live:
            self.input.update(emu.device, win.view, emu.frame_period)
        self.frames += 1
        if self.max_frames is not None and self.frames >= self.max_frames:
            self.quit = True
        win.draw(self._scene(emu, live))
        return not self.quit

    def _scene(self, emu, live: bool) -> SceneState:
        track = self.window.track
        if not live:
            what = "session over: waiting for the next host" if emu.peer is not None else "waiting for a host"
            return SceneState(pos=tuple(track.start), hud=[("device", f"udp://{emu.address[0]}:{emu.address[1]}"),
                                                           ("status", what)],
                              hints="Esc quits", message=f"emulator: {what}")
        x, y, vx, vy = emu.device.state()
        row = emu.rows[-1] if emu.rows else None
        fh = (row[6], row[7]) if row else (0.0, 0.0)
        fr = (row[8], row[9]) if row else (0.0, 0.0)
        status = int(row[10]) if row else 0
        trail = np.array([r[2:4] for r in emu.rows[-TRAIL::10]]) if len(emu.rows) > 20 else None
        why = [n for bit, n in ((P.STATUS_WATCHDOG, "watchdog"), (P.STATUS_TABLE_EMPTY, "table empty"),
                                (P.STATUS_ESTOP, "e-stop"), (P.STATUS_FORCE_LIMIT, "force limit"),
                                (P.STATUS_WORKSPACE_LIMIT, "workspace")) if status & bit]
        s, lat = track.project(np.array([x, y]))
        hud = [("device", f"udp://{emu.address[0]}:{emu.address[1]}"), ("host", f"{emu.peer[0]}:{emu.peer[1]}"),
               ("time", f"{emu.tick * emu.dt:.2f} s"), ("input", self.input.status()),
               ("status", ", ".join(why) if why else ("ok" if emu.started else "waiting for the host's plan"))]
        return SceneState(pos=(x, y), force_human=fh, force_robot=fr, k=emu.tick, trail=trail,
                          cursor=self.input.cursor(), grabbing=emu.device.cursor is not None,
                          outside=abs(float(lat)) > 0.5 * track.width, progress=float(s) / track.length,
                          hud=hud, hints="Esc quits")
