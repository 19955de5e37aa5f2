"""``assistlab calibrate``: adaptive-risk's disagreement statistic calibrated on a person's practice trials.

Reads the ``disagreement`` series of each practice trial's ``trial.npz`` (trials run with
``--controller adaptive-risk``: ``assistlab trial``, ``assistlab play`` or ``device trial``)
and prints the person's ``baseline`` and ``alarm_level``
(:func:`assistlab.models.disagreement.calibrate`) as the ``--controller-param`` options and
the study file's ``condition_params`` entry that give them to the plan.  The practice trials
must share one plan (every parameter, the calibration they ran with included: one round at a
time) and one task model.  Writes nothing.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from assistlab.controllers.adaptive_risk import AdaptiveRisk
from assistlab.models.basics.errors import InputError
from assistlab.models.basics.fileio import load_npz
from assistlab.models.disagreement import SETTLE_WINDOWS, calibrate

HELP = "calibrate adaptive-risk's disagreement statistic on a person's practice trials (prints its parameters)"

#: adaptive-risk's defaults, as a trial's info records parameters: what the printed plan leaves out
_DEFAULTS = AdaptiveRisk().json_params()


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("trials", type=Path, nargs="+", metavar="TRIAL",
                   help="practice trial folders (or their trial.npz), run with --controller adaptive-risk")
    p.add_argument("--alarm", type=float, default=0.99,
                   help="the quantile of the practice statistic that becomes the alarm level (default 0.99)")
    p.add_argument("--settle", type=float,
                   help=f"s at each trial's start left out, the statistic's smoothing settling (default "
                        f"{SETTLE_WINDOWS:g} x the plan's window: 1.5 s at the default 0.5 s)")


def _practice(path: Path) -> tuple[np.ndarray, dict]:
    """A practice trial's ``disagreement (n,)`` and its ``info`` (checked: adaptive-risk, its parameters, dt)."""
    npz = path / "trial.npz" if path.is_dir() else path
    if not npz.is_file():
        raise InputError(f"{path}: no trial.npz there (a practice trial's folder is what assistlab trial --out wrote)")
    data = load_npz(npz)
    try:
        info = json.loads(str(data["info"])) if "info" in data else None
    except ValueError:
        info = None
    if not isinstance(info, dict):
        raise InputError(f"{npz}: no readable info (JSON) in it: not a trial.npz assistlab wrote")
    if "disagreement" not in data:
        raise InputError(f"{npz}: no disagreement series: the trial ran {info.get('controller', 'a controller')!r}, "
                         "not adaptive-risk")
    if not isinstance(info.get("controller_params"), dict) or not isinstance(info.get("dt"), (int, float)):
        raise InputError(f"{npz}: its info does not record the plan's parameters and dt (a trial written before "
                         "they were): run the practice again")
    return np.asarray(data["disagreement"], dtype=float), info


def _plan_line(params: dict) -> str:
    """The practised plan's parameters that differ from adaptive-risk's defaults (or "the defaults")."""
    shown = [f"{k}={v}" for k, v in params.items() if k not in ("baseline", "alarm_level") and v != _DEFAULTS.get(k)]
    return ", ".join(shown) if shown else "its defaults"


def run(args) -> int:
    loaded = [_practice(p) for p in args.trials]
    first = loaded[0][1]
    for path, (_, info) in zip(args.trials[1:], loaded[1:]):
        for key, what in (("controller_params", "its plan's parameters"), ("reference_sha256", "its task model"),
                          ("dt", "its step")):
            if info.get(key) != first.get(key):
                differ = ""
                if key == "controller_params":
                    a, b = first[key], info[key]
                    differ = " (" + ", ".join(sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))) + ")"
                raise InputError(f"{path}: {what}{differ} differ from {args.trials[0]}'s: a calibration holds for "
                                 "the plan and the task model it was practised with, one round at a time")
    params = first["controller_params"]
    settle = args.settle
    if settle is None:
        settle = SETTLE_WINDOWS * float(params.get("window", _DEFAULTS["window"]))
    if not (math.isfinite(settle) and settle >= 0):
        raise InputError(f"--settle must be a finite number of seconds >= 0, got {settle!r}")
    cal = calibrate([s for s, _ in loaded], args.alarm, dt=float(first["dt"]), settle=settle)
    print(f"calibrated on {len(loaded)} practice trial(s), {cal.samples} steps after the first {settle:g} s of "
          f"each: baseline {cal.baseline:.6g} (the statistic's mean), alarm_level {cal.alarm_level:.6g} "
          f"(its {cal.alarm:g} quantile)")
    ran = ("uncalibrated (a first round)" if params.get("baseline") is None else
           f"calibrated at baseline {params['baseline']:.6g}, alarm_level {params['alarm_level']:.6g}")
    model = first.get("reference_sha256")
    print(f"practised with adaptive-risk, {_plan_line(params)}, {ran}, on the task model "
          f"sha256 {str(model)[:12]}: the calibration holds for that plan and model")
    print(f"assistlab trial: --controller-param baseline={cal.baseline:.6g} "
          f"--controller-param alarm_level={cal.alarm_level:.6g}")
    print(f"study file, the participant's entry: condition_params = {{ CONDITION = {{ baseline = {cal.baseline:.6g}, "
          f"alarm_level = {cal.alarm_level:.6g} }} }}")
    return 0
