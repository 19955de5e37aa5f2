"""``assistlab play``: free play at the operator window, or a headless autopilot run.

Keys: 1-4 switch to controllers a-d (0: none), R restarts, Esc quits.  Switching
restarts the run, since the gains and the reference are indexed by time from
the start.  Controllers a-d need ``--reference``; without it the HUD says so.

Headless (``--headless``, SDL's dummy video driver): ``--autopilot PROFILE``
drives the window through the real input path, ``--frames N`` frames are
drawn on a simulated 60 Hz clock (``--realtime`` locks them to the wall clock),
and ``--screenshot FILE.png`` keeps the last one.

``--device udp://HOST:PORT`` runs on a haptic device through the bridge (for
example ``assistlab device emulate``; :mod:`assistlab.trials.operator.device_play`):
the person is at the device, the window draws the state it sends and the bridge's
signals, keys 0-4 start the next run with another controller (``--device-mode
direct`` sends a force per tick instead of the plan's table).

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
from pathlib import Path

from assistlab.models.basics.errors import InputError
from assistlab.trials.cli.argtypes import add_controller_param, positive_int, with_controller_params
from assistlab.trials.cli.outdir import add_force, check_out, claimed, lsl_outlets
from assistlab.trials.operator.freeplay import PLAY_TIME_LIMIT, THETA_TARGETS, plan_params, target_of

HELP = "free play at the operator window (keys 1-4 switch controllers a-d, R restarts, Esc quits)"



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
    p.add_argument("--reference", type=Path,
                   help="reference.npz the controllers a-d track (default for a-d: the built-in demo participant's model)")
    p.add_argument("--phase", choices=("time", "hmm", "path"), default="time",
                   help="index the plan by the clock (time), the HMM's online phase (hmm) or the nearest point of "
                        "the mean path (path) (default: time)")
    p.add_argument("--theta", type=float,
                   help="signed theta of eq. (10)-(13), N^-2, for the controller of its sign: < 0 risk-averse (c), "
                        "> 0 risk-seeking (d); the others keep their defaults")
    add_controller_param(p, "--controller (the controller the window starts with)")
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
    add_force(p, "its run-NNN folders")
    p.add_argument("--lsl", action="store_true",
                   help="stream every run's 1 kHz signals and events to Lab Streaming Layer (LabRecorder; the lsl extra)")
    p.add_argument("--seed", type=int, default=0, help="seed of the autopilot's noise (default: 0)")
    p.add_argument("--time-limit", type=float, default=PLAY_TIME_LIMIT,
                   help=f"s per run (default: {PLAY_TIME_LIMIT:g})")
    p.add_argument("--size", type=_size, default=(960, 720), help="window size WxH (default: 960x720)")
    p.add_argument("--device", metavar="udp://HOST:PORT",
                   help="run on a haptic device through the bridge (e.g. 'assistlab device emulate'): the person "
                        "is at the device, the window shows its state")
    p.add_argument("--device-key", type=Path, metavar="FILE",
                   help="with --device: the link's pre-shared key (mode 0600; without it, only a device on loopback)")
    p.add_argument("--device-mode", choices=("table", "direct"), default="table",
                   help="with --device: send the plan's table (default) or a force per tick")


def _check(args):
    from assistlab import controllers
    from assistlab.models.reference import Reference
    from assistlab.trials.humans import profile_params

    if args.headless and args.frames is None:
        raise InputError("--headless needs --frames N (nobody can press Esc)")
    if args.out is not None:
        check_out(args.out, args.force, "assistlab play")
    if args.screenshot is not None:
        if args.screenshot.suffix.lower() not in (".png", ".jpg", ".jpeg", ".bmp", ".tga"):
            raise InputError(f"--screenshot {args.screenshot}: use a .png (or .jpg, .bmp, .tga) file name")
        from assistlab.models.basics.fileio import check_writable_file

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
    if args.device is not None:
        from assistlab.app.bridge.auth import load_key, require_loopback_without_key
        from assistlab.app.bridge.client import parse_address

        args.device_address = parse_address(args.device)
        args.device_key_bytes = load_key(args.device_key) if args.device_key is not None else None
        require_loopback_without_key(args.device_address[0], args.device_key_bytes, "device", "--device-key FILE")
        if args.autopilot is not None:
            raise InputError("--device: the person is at the device (the emulator's --human), not an --autopilot")
    name = controllers.canonical(args.controller)
    reference = Reference.load(args.reference) if args.reference else None
    if reference is None and controllers.get(name).needs_reference:
        from assistlab.trials.study.default_model import default_reference

        reference = default_reference()
        print("no --reference: using the built-in task model (the demo participant's)")
    target = _theta_target(args, name, reference)
    from assistlab.trials.operator.run import arm_params, plan_controller
    # with the mouse a phase-aware plan takes the coupling as the arm (a device's plans are DevicePlay's)
    arm = {} if args.device is not None else arm_params(args.input)
    # plan the first controller and the one --theta goes to now: a bad reference or a theta
    # past breakdown exits 2 before any window opens, not at a key press
    names = [name] if target in (None, name) else [name, target]
    planned = {n: plan_controller(n, reference, _params_of(args, name, n), arm) for n in names}
    return name, reference, planned


def _params_of(args, start: str, name: str) -> dict:
    """Controller ``name``'s parameters: ``--theta`` and ``--phase`` as they apply to it, and ``--controller-param``
    for the controller the window starts with."""
    params = plan_params(name, args.theta, args.phase)
    return with_controller_params(params, args.controller_param) if name == start else params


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
    target = target_of(theta)
    if name in THETA_TARGETS and name != target:
        alias, sign = THETA_TARGETS[name]
        raise InputError(f"--controller {args.controller}: {name} ({alias}) needs theta {sign}, got "
                         f"--theta={theta:g} (a {'negative' if theta < 0 else 'positive'} theta goes to "
                         f"{target} ({THETA_TARGETS[target][0]}))")
    if reference is None:
        raise InputError(f"--theta goes to {target} ({THETA_TARGETS[target][0]}), which needs a reference "
                         "(--reference REF.npz)")
    return target


def run(args) -> int:
    name, reference, planned = _check(args)
    if args.out is None:
        return _play(args, name, reference, planned)
    from assistlab.models.basics.fileio import output_dir

    # the folder is made before the window opens; if no run is saved into it (the window
    # cannot open, Esc before the first goal) and it was made here, it is removed again
    with claimed(args.out, args.force, ("run-*", ".run-*"), "assistlab play"), output_dir(args.out, keep_empty=False):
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
    from assistlab.trials.operator.clock import SimulatedClock, WallClock
    from assistlab.trials.operator.frames import OperatorLoop
    from assistlab.trials.operator.freeplay import FreePlay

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
    if args.device is not None:
        return _play_device(args, window, name, reference)
    try:
        if inp is None:
            inp = make_input(args.input)
        clock = SimulatedClock() if args.headless and not args.realtime else WallClock()
        loop = OperatorLoop(window, inp, clock, autopilot=autopilot, frames=not args.no_frames)
        loop.max_frames = args.frames
        session = FreePlay(loop, track, reference, name, planned=planned, theta=args.theta, out=args.out,
                           time_limit=args.time_limit, autopilot=args.autopilot is not None, phase=args.phase,
                           lsl=lsl_outlets(args))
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


def _play_device(args, window, name, reference) -> int:
    from assistlab.trials.operator.device_play import DevicePlay

    try:
        session = DevicePlay(window, args.device_address, name, reference,
                             lambda n: _params_of(args, name, n), mode=args.device_mode,
                             max_frames=args.frames, out=args.out, key=args.device_key_bytes, lsl=lsl_outlets(args))
        session.play()
        if args.screenshot is not None:
            window.save(args.screenshot)
    finally:
        window.close()
    print(f"play: {session.frames} frames through {args.device} ({args.device_mode} mode); runs finished "
          f"{session.finished}")
    for path in session.saved:
        print(f"wrote {path}")
    if args.screenshot is not None:
        print(f"wrote {args.screenshot}")
    return 0
