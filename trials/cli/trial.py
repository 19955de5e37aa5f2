"""``assistlab trial``: one headless trial with a scripted human."""

from __future__ import annotations

import argparse
from pathlib import Path

from assistlab import controllers
from assistlab.models.basics.errors import InputError
from assistlab.models.basics.fileio import output_dir
from assistlab.models.reference import Reference
from assistlab.trials.cli.argtypes import (
    add_controller_param,
    key_value,
    positive_seconds,
    seed_type,
    with_controller_params,
)
from assistlab.trials.cli.outdir import add_force, add_record, check_out, claimed, lsl_outlets, record_of
from assistlab.trials.humans import PROFILES, profile_params
from assistlab.trials.loop import run_trial
from assistlab.trials.lsl import with_lsl
from assistlab.trials.study.default_model import default_reference
from assistlab.trials.table import metrics_table

#: what the verb writes into --out (``--force`` removes these first)
OUTPUTS = ("trial.npz", "metrics.json", "trial.rrd")

HELP = "run one headless trial with a scripted human and write trial.npz, metrics.json (and trial.rrd)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controller", default="none",
                   help="none, amplify, lqr|a, risk-neutral|b, risk-averse|c, risk-seeking|d, or a plugin "
                        "(default: none)")
    p.add_argument("--human", default="leader", help=f"scripted profile: {', '.join(PROFILES)} (default: leader)")
    p.add_argument("--reference", type=Path,
                   help="reference.npz the controller tracks (a-d; default: the built-in demo participant's model)")
    p.add_argument("--theta", type=float, help="risk-sensitivity theta of eq. (10)-(13); negative is risk-averse")
    p.add_argument("--risk", type=float,
                   help="c, d: |theta| as a fraction in [0, 1] of the plan's admissible bound (default 0.5)")
    p.add_argument("--phase", choices=("time", "hmm", "path"), default="time",
                   help="index the plan by the clock (time, the paper's), the HMM's online phase (hmm) or the "
                        "nearest point of the mean path (path) (default: time)")
    p.add_argument("--feedforward", action="store_true", help="also plan the feed-forward of the moving reference")
    p.add_argument("--intent", choices=("arm", "observer"),
                   help="with --phase hmm|path: take off the robot's push through the assumed arm (default) or read "
                        "the person's intent from the measured force (the intent observer)")
    p.add_argument("--person-delay", type=float, help="with --intent observer: the person's feedback delay, s (0.15)")
    p.add_argument("--alpha", type=float,
                   help="amplify: the robot renders alpha times the measured human force (default 0.5, at most 5)")
    add_controller_param(p)
    p.add_argument("--human-param", type=key_value, action="append", default=[], metavar="KEY=VALUE",
                   help="a parameter of the human (the optimal and adaptive people also take their own, e.g. "
                        "replan=0.1 or kappa=0), e.g. duration=8 or "
                        "'segments=[{\"kind\": \"pause\", \"t\": 6, \"duration\": 1}]' (repeatable)")
    p.add_argument("--seed", type=seed_type, default=0, help="seed of the human's noise (default: 0)")
    p.add_argument("--time-limit", type=positive_seconds, help="s (default: the human's duration + 15 s)")
    p.add_argument("--out", type=Path, default=Path("trial-out"), help="output folder (default: trial-out)")
    add_record(p)
    add_force(p, "trial.npz, metrics.json and trial.rrd")
    p.add_argument("--lsl", action="store_true",
                   help="also stream the 1 kHz signals and the trial's events to Lab Streaming Layer (the lsl extra)")
    p.add_argument("--live", action="store_true",
                   help="also stream the recording to the Rerun viewer on port 9876 (opened if none "
                        "listens there, which needs a display)")


def run(args) -> int:
    # validate every name before anything is created on disk
    name = controllers.canonical(args.controller)
    human_params = dict(args.human_param)
    profile_params(args.human, **human_params)
    reference = Reference.load(args.reference) if args.reference else None
    params = {} if args.theta is None else {"theta": args.theta}
    if args.risk is not None:
        params["risk"] = args.risk
    if args.alpha is not None:
        params["alpha"] = args.alpha
    if name != "none" and args.phase != "time":
        params["phase"] = args.phase
    if name != "none" and args.feedforward:
        params["feedforward"] = True
    if args.intent is not None:
        params["intent"] = args.intent
    if args.person_delay is not None:
        params["person_delay"] = args.person_delay
    params = with_controller_params(params, args.controller_param)
    assisted = controllers.get(name, **params).needs_reference       # a parameter it does not take: one line
    if reference is None and assisted:
        reference = default_reference()
        print("no --reference: using the built-in task model (the demo participant's)")
    record = record_of(args)
    if args.live and record is None:
        raise InputError("--live streams the recording: it cannot be combined with --record none")
    check_out(args.out, args.force, "assistlab trial")
    # run_trial plans the controller: a theta past breakdown or a reference of another dt is
    # found there, after the folder exists; output_dir then removes the folder if it made it
    with claimed(args.out, args.force, OUTPUTS, "assistlab trial"), output_dir(args.out) as out:
        recorder = None
        if record is not None:
            from assistlab.trials.recording.writer import Recorder

            recorder = Recorder(out / "trial.rrd", live=args.live, mode=record)
        result = run_trial(args.controller, human=args.human, reference=reference, seed=args.seed,
                           controller_params=params, human_params=human_params, time_limit=args.time_limit,
                           record=with_lsl(recorder, lsl_outlets(args)))
        result.save(out)
    print(metrics_table(result.metrics, title=f"trial: controller={result.info['controller']} "
                        f"human={args.human} seed={args.seed}"))
    written = [out / "trial.npz", out / "metrics.json"] + ([recorder.path] if recorder else [])
    print("wrote " + ", ".join(str(p) for p in written))
    return 0
