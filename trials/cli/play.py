"""``assistlab play``: free play at the operator window, or a headless autopilot run.

Keys: 1-4 switch to controllers a-d (0: none), R restarts, Esc quits.  Switching
restarts the run, since the gains and the reference are indexed by time from
the start.  Controllers a-d need ``--reference``; without it the HUD says so.

Headless (``--headless``, SDL's dummy video driver): ``--autopilot PROFILE``
drives the window through the real input path, ``--frames N`` frames are
drawn on a simulated 60 Hz clock (``--realtime`` locks them to the wall clock),
and ``--screenshot FILE.png`` keeps the last one.

``--theta X`` is the signed theta of eq. (10)-(13), as in ``gains`` and
``trial``; here it goes to the one controller of its sign, risk-averse (c) for
X < 0 or risk-seeking (d) for X > 0, and the others keep their defaults (a, b:
0; the other of c, d: the plugin's -beta / +beta), so that every key still
switches.  A theta of the wrong sign for ``--controller``, 0, or one without
``--reference`` exits 2 before any window opens.
"""

from __future__ import annotations

import argparse
import math
import os
import uuid
from pathlib import Path

from assistlab.models.errors import InputError
from assistlab.trials.cli.argtypes import positive_int

HELP = "free play at the operator window (keys 1-4 switch controllers a-d, R restarts, Esc quits)"

#: keys 1-4 -> controller aliases a-d; 0 -> none
SLOTS = {1: "a", 2: "b", 3: "c", 4: "d", 0: "none"}
PLAY_TIME_LIMIT = 120.0   #: s per run of free play
#: the controllers a signed --theta can go to (by its sign): alias, the sign each needs
THETA_TARGETS = {"risk-averse": ("c", "< 0"), "risk-seeking": ("d", "> 0")}


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"window size must look like 960x720, got '{text}'") from None
    if w < 320 or h < 240:
        raise argparse.ArgumentTypeError(f"window size must be at least 320x240, got '{text}'")
    return w, h


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controller", default="none", help="controller to start with (default: none)")
    p.add_argument("--reference", type=Path, help="reference.npz the controllers a-d track")
    p.add_argument("--theta", type=float,
                   help="signed theta of eq. (10)-(13), N^-2, for the controller of its sign: < 0 risk-averse (c), "
                        "> 0 risk-seeking (d); the others keep their defaults")
    p.add_argument("--input", choices=("mouse", "gamepad", "keyboard"), default="mouse",
                   help="how you push: mouse drag (virtual coupling), gamepad stick, arrow keys (default: mouse)")
    p.add_argument("--headless", action="store_true", help="no window: SDL's dummy video driver (needs --frames)")
    p.add_argument("--autopilot", metavar="PROFILE",
                   help="a scripted human drives the input (leader, disagreeing, delayed)")
    p.add_argument("--frames", type=positive_int, metavar="N", help="stop after N frames")
    p.add_argument("--screenshot", type=Path, metavar="FILE.png", help="save the last frame as an image")
    p.add_argument("--realtime", action="store_true",
                   help="headless: lock the frames to the wall clock (default: a simulated 60 Hz clock)")
    p.add_argument("--out", type=Path, help="save every finished run as OUT/run-NNN/ (trial.npz, metrics.json, trial.rrd)")
    p.add_argument("--no-frames", action="store_true", help="with --out: leave the window frames out of trial.rrd")
    p.add_argument("--seed", type=int, default=0, help="seed of the autopilot's noise (default: 0)")
    p.add_argument("--time-limit", type=float, default=PLAY_TIME_LIMIT,
                   help=f"s per run (default: {PLAY_TIME_LIMIT:g})")
    p.add_argument("--size", type=_size, default=(960, 720), help="window size WxH (default: 960x720)")


def _check(args):
    from assistlab import controllers
    from assistlab.models.reference import Reference
    from assistlab.trials.humans import profile_params

    if args.headless and args.frames is None:
        raise InputError("--headless needs --frames N (nobody can press Esc)")
    if args.screenshot is not None:
        if args.screenshot.suffix.lower() not in (".png", ".jpg", ".jpeg", ".bmp", ".tga"):
            raise InputError(f"--screenshot {args.screenshot}: use a .png (or .jpg, .bmp, .tga) file name")
        from assistlab.models.fileio import check_writable_file

        folder = args.screenshot.parent
        if not folder.is_dir():
            raise InputError(f"--screenshot {args.screenshot}: folder {folder} does not exist")
        check_writable_file(args.screenshot)     # a real probe: root passes os.access even in /proc
    if args.seed < 0:
        raise InputError(f"--seed must be a non-negative integer, got {args.seed}")
    if not (args.time_limit > 0 and args.time_limit < 3600):
        raise InputError(f"--time-limit must be in (0, 3600) s, got {args.time_limit}")
    if args.autopilot is not None:
        profile_params(args.autopilot)
    name = controllers.canonical(args.controller)
    reference = Reference.load(args.reference) if args.reference else None
    if reference is None and controllers.get(name).needs_reference:
        raise InputError(f"--controller {args.controller}: it needs a reference (--reference REF.npz)")
    target = _theta_target(args, name, reference)
    from assistlab.trials.operator.run import plan_controller
    # plan the first controller and the one --theta goes to now: a bad reference or a theta
    # past breakdown exits 2 before any window opens, not at a key press
    names = [name] if target in (None, name) else [name, target]
    planned = {n: plan_controller(n, reference, _params(n, args.theta)) for n in names}
    return name, reference, planned


def _target_of(theta: float) -> str:
    return "risk-averse" if theta < 0 else "risk-seeking"


def _theta_target(args, name: str, reference) -> str | None:
    """The controller ``--theta`` goes to (None without ``--theta``); InputError if it fits none."""
    theta = args.theta
    if theta is None:
        return None
    if not math.isfinite(theta):
        raise InputError(f"--theta must be a finite number, got {theta:g}")
    if theta == 0:
        raise InputError("--theta=0 changes nothing: lqr (a) and risk-neutral (b) have theta = 0 already; "
                         "give theta < 0 for risk-averse (c) or theta > 0 for risk-seeking (d)")
    target = _target_of(theta)
    if name in THETA_TARGETS and name != target:
        alias, sign = THETA_TARGETS[name]
        raise InputError(f"--controller {args.controller}: {name} ({alias}) needs theta {sign}, got "
                         f"--theta={theta:g} (a {'negative' if theta < 0 else 'positive'} theta goes to "
                         f"{target} ({THETA_TARGETS[target][0]}))")
    if reference is None:
        raise InputError(f"--theta goes to {target} ({THETA_TARGETS[target][0]}), which needs a reference "
                         "(--reference REF.npz)")
    return target


def _params(name: str, theta) -> dict:
    """Plugin parameters of controller ``name``: ``{"theta": theta}`` if it is the one of theta's sign."""
    if theta is not None and theta != 0 and name == _target_of(theta):
        return {"theta": theta}
    return {}


def run(args) -> int:
    name, reference, planned = _check(args)
    if args.out is None:
        return _play(args, name, reference, planned)
    from assistlab.models.fileio import output_dir

    # the folder is made before the window opens; if no run is saved into it (the window
    # cannot open, Esc before the first goal) and it was made here, it is removed again
    with output_dir(args.out, keep_empty=False):
        return _play(args, name, reference, planned)


def _play(args, name, reference, planned: dict) -> int:
    if args.headless:
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    # pygame starts here, after the video driver is chosen
    from assistlab.app.input_devices import make_input
    from assistlab.app.track import Track
    from assistlab.app.window import Window
    from assistlab.trials.operator.autopilot import MouseAutopilot, scripted_input
    from assistlab.trials.operator.frames import OperatorLoop
    from assistlab.trials.operator.clock import SimulatedClock, WallClock

    track = Track()
    n_steps = int(round(args.time_limit / 1e-3)) + 1
    autopilot = None
    if args.autopilot is not None and args.input == "mouse":
        inp = make_input("mouse")
        autopilot = MouseAutopilot(args.autopilot, track, n_steps)
    elif args.autopilot is not None:
        # a stick or keys cannot be posted as a force: the autopilot pushes through the device
        inp = scripted_input(args.autopilot, track, n_steps, args.seed)
    else:
        inp = None
    window = Window(track, reference, render_mode="rgb_array" if args.headless else "human",
                    size=args.size, title="assistlab play")
    try:
        if inp is None:
            inp = make_input(args.input)
        clock = SimulatedClock() if args.headless and not args.realtime else WallClock()
        loop = OperatorLoop(window, inp, clock, autopilot=autopilot, frames=not args.no_frames)
        loop.max_frames = args.frames
        session = FreePlay(loop, track, reference, name, args)
        session._planned.update(planned)
        session.play()
        if args.screenshot is not None:
            window.save(args.screenshot)
    finally:
        window.close()
    s = loop.stats.summary()
    lag = "n/a (simulated clock)" if s["clock"] == "simulated" else \
        f"p99 {s['lag_ms_p99']:.2f} ms, max {s['lag_ms_max']:.2f} ms"
    print(f"play: {s['frames']} frames, {s['steps']} physics steps, frame time p50 {s['frame_ms_p50']:.2f} ms "
          f"p99 {s['frame_ms_p99']:.2f} ms, lag {lag}, overruns {s['overruns']}, "
          f"dropped steps {s['dropped_steps']}; runs finished {session.finished}")
    for path in session.saved:
        print(f"wrote {path}")
    if args.screenshot is not None:
        print(f"wrote {args.screenshot}")
    return 0


class FreePlay:
    """Runs one after another; keys switch controllers and restart."""

    def __init__(self, loop, track, reference, controller: str, args):
        self.loop, self.track, self.reference, self.args = loop, track, reference, args
        self.name = controller
        self._planned = {}
        self.finished = 0
        self.saved: list[Path] = []
        self._switch_to = None
        loop.hints = "1-4 controllers a-d, 0 none\nR restart   Esc quit"

    def controller(self, name: str):
        """The planned controller ``name`` (planned once, then reused)."""
        from assistlab.trials.operator.run import plan_controller

        if name not in self._planned:
            self._planned[name] = plan_controller(name, self.reference, _params(name, self.args.theta))
        return self._planned[name]

    def on_event(self, ev):
        pg = self.loop.window.pg
        if ev.type != pg.KEYDOWN:
            return None
        if ev.key == pg.K_r:
            return "restart"
        digit = ev.key - pg.K_0 if pg.K_0 <= ev.key <= pg.K_4 else None
        if digit is None and pg.K_KP0 <= ev.key <= pg.K_KP4:
            digit = [pg.K_KP0, pg.K_KP1, pg.K_KP2, pg.K_KP3, pg.K_KP4].index(ev.key)
        if digit is None:
            return None
        from assistlab import controllers

        alias = SLOTS[digit]
        try:
            name = controllers.canonical(alias)
            needs = controllers.get(name).needs_reference
        except InputError:
            self.loop.say(f"key {digit}: no controller '{alias}' is registered")
            return None
        if needs and self.reference is None:
            self.loop.say(f"{name} ({alias}) needs a reference: run assistlab play --reference REF.npz")
            return None
        try:
            self.controller(name)          # planned now (~30 ms): a failure keeps the current one
        except InputError as exc:
            self.loop.say(f"{name}: {exc}")
            return None
        self._switch_to = name
        return "switch"

    def _recorder(self, index: int):
        if self.args.out is None:
            return None, None
        from assistlab.trials.recording.live import operator_recorder

        partial = self.args.out / f".run-{index:03d}.partial.rrd"
        # an autopilot's run is a function of its description, so its id is derived from it; a
        # person's run-001 of two sessions would share that description: a random id keeps
        # them apart when both are opened in one viewer
        rid = None if getattr(self.args, "autopilot", None) is not None else uuid.uuid4().hex
        return operator_recorder(partial, frames=self.loop.frames, properties={"trial_index": index},
                                 recording_id=rid), partial

    def play(self) -> None:
        from assistlab.trials.operator.run import TrialRun
        from assistlab.app.window import Overlay

        loop = self.loop
        index = 1
        while not loop.out_of_frames:
            ctrl = self.controller(self.name)
            record, partial = self._recorder(index)
            run = TrialRun(ctrl, self.track, loop.input, time_limit=self.args.time_limit, record=record,
                           info={"trial_index": index, "mode": "play"}, reference=self.reference)
            loop.capture = record.frame if record is not None and loop.frames else None
            try:
                status = loop.run_trial(run, on_event=self.on_event)
            except BaseException:      # Ctrl-C included: no partial recording is left behind
                run.abort()
                if partial is not None and partial.exists():
                    partial.unlink()
                raise
            if status == "done":
                result = run.result()
                self.finished += 1
                if self.args.out is not None:
                    folder = self.args.out / f"run-{index:03d}"
                    result.save(folder)
                    os.replace(partial, folder / "trial.rrd")
                    self.saved.append(folder)
                index += 1
                m = result.metrics
                head = f"Goal in {m['completion_time']:.1f} s" if m["reached_goal"] else "Time is up"
                if getattr(self.args, "autopilot", None) is not None:
                    continue     # the autopilot plays on, without the feedback screen
                answer = loop.wait_key("feedback", Overlay(head, [
                    f"RMS distance from the centre line {m['rms_lateral_error'] * 1e3:.1f} mm",
                    f"your mean force {m['human_effort_mean']:.1f} N, robot {m['robot_effort_mean']:.1f} N"],
                    hint="R to play again, 1-4 to switch controller, Esc to quit"), run,
                    {pg_key("r"): "restart", pg_key("1"): 1, pg_key("2"): 2, pg_key("3"): 3,
                     pg_key("4"): 4, pg_key("0"): 0})
                if answer in ("aborted", "closed", "frames"):
                    return
                if isinstance(answer, int):
                    self.on_event(loop.window.pg.event.Event(loop.window.pg.KEYDOWN, key=pg_key(str(answer))))
                    if self._switch_to:
                        self.name, self._switch_to = self._switch_to, None
                continue
            run.abort()
            if partial is not None and partial.exists():
                partial.unlink()
            if status in ("aborted", "closed", "frames"):
                return
            if status == "switch":
                self.name, self._switch_to = self._switch_to, None
                loop.say(f"controller: {self.name} - restarted")
            elif status == "restart":
                loop.say("restarted")


def pg_key(name: str) -> int:
    import pygame

    return pygame.key.key_code(name)
