"""``assistlab device``: the device bridge's reference emulator, and a headless trial through a device.

``assistlab device emulate --port P [--human PROFILE]`` runs the reference
device (:mod:`assistlab.app.bridge.emulator`): the pymunk world at 1 kHz on the
wall clock with a scripted person, speaking the bridge protocol
(:mod:`assistlab.app.bridge.protocol`) on 127.0.0.1 unless ``--host`` says
otherwise.  It prints ``listening on udp://HOST:PORT`` first (``--port 0``
picks a free port), then one line per session event.  ``kill -USR1 PID``
presses its e-stop (latched), ``kill -USR2 PID`` releases it.

Both sides take ``--key FILE``, a pre-shared key (0600) that authenticates every
packet (HMAC-SHA256, :mod:`assistlab.app.bridge.auth`); without it the link is
unauthenticated and loopback only, and both say so at start.  ``assistlab device
keygen FILE`` writes a new key.

``assistlab device trial --device udp://HOST:PORT --controller C`` runs one
trial through the device (:mod:`assistlab.trials.device_trial`), in table mode
(default) or direct mode, and writes ``trial.npz``, ``metrics.json``,
``link.json`` (round trip, lost and late packets, table margin, watchdog ticks)
and ``trial.rrd`` (unless ``--no-record``).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
from pathlib import Path

from assistlab import controllers
from assistlab.app.bridge.auth import load_key, require_loopback_without_key, write_key
from assistlab.app.bridge.client import parse_address
from assistlab.app.bridge.emulator import Emulator
from assistlab.app.bridge.safety import WATCHDOG_TIMEOUT
from assistlab.app.device import ROBOT_FORCE_MAX
from assistlab.app.track import Track
from assistlab.models.basics.errors import InputError
from assistlab.models.basics.fileio import output_dir
from assistlab.models.plant import DT
from assistlab.models.reference import Reference
from assistlab.trials.cli.argtypes import (
    add_controller_param,
    key_value,
    positive_int,
    positive_seconds,
    seed_type,
    with_controller_params,
)
from assistlab.trials.cli.outdir import add_force, add_record, check_out, claimed, lsl_outlets, record_of
from assistlab.trials.device_trial import INTERRUPTED_EXIT, TABLE_RATE, run_device_trial
from assistlab.trials.humans import PROFILES, profile_params
from assistlab.trials.loop import trial_person
from assistlab.trials.study.default_model import default_reference
from assistlab.trials.table import metrics_table

HELP = "the device bridge: run the reference device emulator, or a headless trial through a device"


def _positive(unit: str):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"must be a positive number of {unit}, got '{text}'")
        return value
    return parse


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="device_verb", metavar="ACTION", parser_class=type(p))
    sub.required = True
    e = sub.add_parser("emulate", help="run the reference device emulator (1 kHz, wall clock)")
    e.add_argument("--port", type=int, default=0, help="UDP port (default 0: a free one, printed)")
    e.add_argument("--host", default="127.0.0.1", help="address to bind (default: 127.0.0.1, loopback only)")
    e.add_argument("--human", default="leader", help=f"scripted profile: {', '.join(PROFILES)} (default: leader)")
    e.add_argument("--human-param", type=key_value, action="append", default=[], metavar="KEY=VALUE")
    e.add_argument("--seed", type=seed_type, default=0, help="seed of the person's noise (every session, default 0)")
    e.add_argument("--time-limit", type=positive_seconds, help="s (default: the person's duration + 15 s)")
    e.add_argument("--timeout", type=positive_seconds, default=WATCHDOG_TIMEOUT,
                   help=f"longest watchdog timeout, s (default {WATCHDOG_TIMEOUT:g})")
    e.add_argument("--force-max", type=_positive("N"), default=ROBOT_FORCE_MAX,
                   help=f"robot force limit (norm), N (default {ROBOT_FORCE_MAX:g})")
    e.add_argument("--log", type=Path, help="folder for the session logs (session-NNN.npz); not an existing file")
    e.add_argument("--key", type=Path, metavar="FILE", help="pre-shared key (mode 0600): authenticate every packet "
                   "(without it: unauthenticated, loopback only)")
    e.add_argument("--sessions", type=positive_int, help="exit after this many sessions (default: run until Ctrl-C)")
    w = e.add_argument_group("the person at the window (--operator)")
    w.add_argument("--operator", action="store_true",
                   help="the window's input is the person at the device, the window shows the scene (not --human)")
    w.add_argument("--input", choices=("mouse", "gamepad", "keyboard"), default="mouse", help="how the person pushes (default: mouse)")
    w.add_argument("--headless", action="store_true", help="no screen (SDL's dummy driver): needs --autopilot")
    w.add_argument("--autopilot", metavar="PROFILE", help="a scripted profile drags the mouse (headless runs, tests)")
    w.add_argument("--frames", type=positive_int, help="stop after this many window frames")
    t = sub.add_parser("trial", help="run one headless trial through a device")
    t.add_argument("--device", required=True, help="udp://HOST:PORT")
    t.add_argument("--controller", default="none",
                   help="none, lqr|a, risk-neutral|b, risk-averse|c, risk-seeking|d, adaptive-risk, amplify (--mode direct)")
    t.add_argument("--reference", type=Path, help="reference.npz (a-d; default: the built-in demo participant's model)")
    t.add_argument("--phase", choices=("time", "hmm", "path"), default="time")
    t.add_argument("--feedforward", action="store_true")
    add_controller_param(t)
    t.add_argument("--mode", choices=("table", "direct"), default="table")
    t.add_argument("--rate", type=_positive("Hz"), default=TABLE_RATE, help=f"table re-sends, Hz (default {TABLE_RATE:g})")
    t.add_argument("--wait", type=positive_seconds, default=3.0, help="s to wait for the device's answer (default 3)")
    t.add_argument("--timeout", type=positive_seconds, default=WATCHDOG_TIMEOUT,
                   help=f"watchdog timeout to ask the device for, s (default {WATCHDOG_TIMEOUT:g})")
    t.add_argument("--key", type=Path, metavar="FILE", help="pre-shared key (mode 0600): authenticate every packet "
                   "(without it: unauthenticated, loopback only)")
    t.add_argument("--bind", metavar="ADDR", help="local address (default: the source address of the route to the device)")
    add_record(t)
    t.add_argument("--out", type=Path, default=Path("device-trial-out"))
    add_force(t, "trial.npz, metrics.json, link.json and trial.rrd")
    t.add_argument("--lsl", action="store_true",
                   help="stream the trial's signals (as the host received them) and events to Lab Streaming Layer")
    k = sub.add_parser("keygen", help="write a new pre-shared key for --key (32 random bytes, mode 0600)")
    k.add_argument("file", type=Path, help="the key file to create (never overwritten)")


#: what ``device trial`` writes into --out (``--force`` removes these first)
TRIAL_OUTPUTS = ("trial.npz", "metrics.json", "link.json", "trial.rrd")


def run(args) -> int:
    if args.device_verb == "emulate":
        return _emulate(args)
    if args.device_verb == "keygen":
        print(f"wrote {write_key(args.file)} (keep it private: mode 0600; copy it to the device's host)")
        return 0
    return _trial(args)


def _link(key_path) -> tuple:
    """``(key or None, the words for the start line)``."""
    if key_path is None:
        return None, "unauthenticated (loopback only)"
    return load_key(key_path), f"authenticated (HMAC-SHA256, key {key_path})"


def _emulate(args) -> int:
    params = dict(args.human_param)
    profile_params(args.human, **params)
    if not 0 <= args.port < 65536:
        raise InputError(f"--port must be 0-65535, got {args.port}")
    if args.log is not None and args.log.exists() and not args.log.is_dir():
        raise InputError(f"--log {args.log}: an existing file; --log names a folder for the session logs")
    key, auth = _link(args.key)
    track = Track()
    window = None
    if args.operator:
        window = _operator_window(args, track)
        make_person = window.make_person(window.n_max)
    else:
        if args.autopilot or args.headless or args.frames:
            raise InputError("--autopilot, --headless and --frames are for --operator (the window's person)")

        def make_person(_session):
            person, _, n_max = trial_person(args.human, track, args.seed, DT, params, args.time_limit)
            return person, n_max

    try:
        emu = Emulator(make_person, track.start, track.goal, host=args.host, port=args.port, key=key,
                       force_max=args.force_max, timeout=args.timeout, log_dir=args.log,
                       make_device=window.make_device if window else None, on_frame=window)
    except OSError as exc:
        raise InputError(f"cannot bind udp://{args.host}:{args.port}: {exc.strerror}") from None
    host, port = emu.address
    if hasattr(signal, "SIGUSR1"):   # the e-stop button: SIGUSR1 presses it, SIGUSR2 releases it
        signal.signal(signal.SIGUSR1, lambda *_: emu.press_estop())
        signal.signal(signal.SIGUSR2, lambda *_: emu.clear_estop())
    who = f"the window's {args.input}" if args.operator else f"person {args.human}, seed {args.seed}"
    print(f"listening on udp://{host}:{port} ({who}; {auth})", flush=True)
    try:
        emu.run(sessions=args.sessions)
    finally:
        emu.close()
        if window is not None:
            window.window.close()
    return 0


def _operator_window(args, track):
    """The emulator's window (:mod:`assistlab.trials.operator.device_window`), opened here."""
    if args.human != "leader" or args.human_param:
        raise InputError("--operator: the person is at the window, not a scripted --human")
    if args.headless and not args.autopilot:
        raise InputError("--headless needs --autopilot PROFILE: nobody can move the object without a screen")
    if args.autopilot and args.input != "mouse":
        raise InputError("--autopilot drags the mouse: use it with --input mouse")
    if args.headless:
        os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
        os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    # pygame starts here, after the video driver is chosen (as in 'assistlab play')
    from assistlab.app.input_devices import make_input
    from assistlab.app.window import Window
    from assistlab.trials.operator.autopilot import MouseAutopilot
    from assistlab.trials.operator.device_window import EmulatorWindow
    from assistlab.trials.operator.session import OPERATOR_TIME_LIMIT

    n = int(round((args.time_limit or OPERATOR_TIME_LIMIT) / DT)) + 1
    autopilot = MouseAutopilot(args.autopilot, track, n) if args.autopilot else None
    window = Window(track, render_mode="rgb_array" if args.headless else "human", title="assistlab device emulate")
    out = EmulatorWindow(window, make_input(args.input), autopilot=autopilot, max_frames=args.frames)
    out.n_max = n     # a session's most ticks
    return out


def _trial(args) -> int:
    address = parse_address(args.device)
    key, auth = _link(args.key)
    require_loopback_without_key(address[0], key, "device")     # before anything is planned or written
    name = controllers.canonical(args.controller)
    reference = Reference.load(args.reference) if args.reference else None
    params = {}
    if name != "none" and args.phase != "time":
        params["phase"] = args.phase
    if name != "none" and args.feedforward:
        params["feedforward"] = True
    params = with_controller_params(params, args.controller_param)
    assisted = controllers.get(name, **params).needs_reference
    if reference is None and assisted:
        reference = default_reference()
        print("no --reference: using the built-in task model (the demo participant's)")
    print(f"device {args.device}: {auth}", flush=True)
    record_mode = record_of(args)
    check_out(args.out, args.force, "assistlab device trial")
    with claimed(args.out, args.force, TRIAL_OUTPUTS, "assistlab device trial"), output_dir(args.out) as out:
        record = None
        if record_mode is not None:
            # as in 'assistlab trial': rerun is imported only to record (the emulator starts without it)
            from assistlab.trials.recording.writer import Recorder
            record = Recorder(out / "trial.rrd", mode=record_mode)
        outlets = lsl_outlets(args)
        if outlets is not None:
            from assistlab.trials.lsl import LslTrialStream, Tee

            # the trial's recording file is named even without one: the bridge removes it when nothing ran
            record = Tee(record, LslTrialStream(outlets), path=out / "trial.rrd")
        # no device answering is an InputError: output_dir then removes the folder if it made it
        result = run_device_trial(name, address=address, reference=reference, mode=args.mode,
                                  controller_params=params, rate=args.rate, connect_wait=args.wait,
                                  record=record, timeout=args.timeout, key=key, bind=args.bind)
        result.save(out)
    if result.metrics:
        print(metrics_table(result.metrics, title=f"device trial: controller={result.info['controller']} "
                            f"mode={args.mode} ({result.info['ended']})"))
    link = result.link
    print(f"link: {link['states']} states, {link['lost']} lost, {link['late']} late, rtt p50 "
          f"{link['rtt_p50'] * 1e3:.2f} ms p99 {link['rtt_p99'] * 1e3:.2f} ms, table margin min "
          f"{link['table_margin_min']} ticks")
    print(f"wrote {out / 'trial.npz'}, {out / 'metrics.json'}, {out / 'link.json'}"
          + ("" if record_mode is None else f", {out / 'trial.rrd'}"))
    return 0 if result.complete else INTERRUPTED_EXIT
