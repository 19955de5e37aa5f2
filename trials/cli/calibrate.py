"""``assistlab calibrate``: adaptive-risk's disagreement statistic calibrated on a person's practice trials.

Reads the ``disagreement`` series of each practice trial's ``trial.npz`` (trials run with
``--controller adaptive-risk``, by ``assistlab trial`` or a device trial) and prints the
person's ``baseline`` and ``alarm_level`` (:func:`assistlab.models.disagreement.calibrate`)
as the ``--controller-param`` options and the study-file parameters that give them to the
plan.  Writes nothing.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from assistlab.models.basics.errors import InputError
from assistlab.models.basics.fileio import load_npz
from assistlab.models.disagreement import SETTLE, calibrate

HELP = "calibrate adaptive-risk's disagreement statistic on a person's practice trials (prints its parameters)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("trials", type=Path, nargs="+", metavar="TRIAL",
                   help="practice trial folders (or their trial.npz), run with --controller adaptive-risk")
    p.add_argument("--alarm", type=float, default=0.99,
                   help="the quantile of the practice statistic that becomes the alarm level (default 0.99)")
    p.add_argument("--settle", type=float, default=SETTLE,
                   help=f"s at each trial's start left out: the statistic's smoothing settling (default {SETTLE:g})")


#: adaptive-risk's parameters a calibration is not bound to (the calibration's own; the rounds change them)
_OWN = ("baseline", "alarm_level")
#: the parameters shown with a calibration: what changes the statistic a person produces
_SHOWN = ("feedforward", "averse", "seeking", "window", "wp", "wv")


def _series(path: Path) -> tuple[np.ndarray, float, dict]:
    """A practice trial's ``disagreement (n,)``, its dt (s) and its controller's parameters."""
    npz = path / "trial.npz" if path.is_dir() else path
    if not npz.is_file():
        raise InputError(f"{path}: no trial.npz there (a practice trial's folder is what assistlab trial --out wrote)")
    data = load_npz(npz)
    info = json.loads(str(data["info"])) if "info" in data else {}
    series = np.asarray(data["disagreement"], dtype=float) if "disagreement" in data else None
    if series is None:
        raise InputError(f"{npz}: no disagreement series: the trial ran {info.get('controller', 'a controller')!r}, "
                         "not adaptive-risk")
    params = {k: v for k, v in info.get("controller_params", {}).items() if k not in _OWN}
    return series, float(info.get("dt", 0.001)), params


def run(args) -> int:
    loaded = [_series(p) for p in args.trials]
    dts = {dt for _, dt, _ in loaded}
    if len(dts) != 1:
        raise InputError(f"the practice trials ran at different steps ({', '.join(f'{d:g} s' for d in sorted(dts))})")
    if not args.settle >= 0:
        raise InputError(f"--settle must be a non-negative number of seconds, got {args.settle!r}")
    first = loaded[0][2]
    for path, (_, _, params) in zip(args.trials[1:], loaded[1:]):
        differ = sorted(k for k in set(first) | set(params) if first.get(k) != params.get(k))
        if differ:
            raise InputError(f"{path}: its plan differs from {args.trials[0]}'s in {', '.join(differ)}: a calibration "
                             "holds for the plan it was practised with")
    cal = calibrate([s for s, _, _ in loaded], args.alarm, dt=dts.pop(), settle=args.settle)
    print(f"calibrated on {len(loaded)} practice trial(s), {cal.samples} steps after the first {args.settle:g} s of "
          f"each: baseline {cal.baseline:.6g} (the statistic's mean), alarm_level {cal.alarm_level:.6g} "
          f"(its {cal.alarm:g} quantile)")
    if first:
        print("for adaptive-risk with " + ", ".join(f"{k}={first[k]}" for k in _SHOWN if k in first)
              + " (the plan practised with)")
    print(f"assistlab trial: --controller-param baseline={cal.baseline:.6g} "
          f"--controller-param alarm_level={cal.alarm_level:.6g}")
    print(f"study file, the participant's entry: condition_params = {{ CONDITION = {{ baseline = {cal.baseline:.6g}, "
          f"alarm_level = {cal.alarm_level:.6g} }} }}")
    return 0
