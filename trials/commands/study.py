"""``assistlab study``: run or resume a study from its TOML file."""

from __future__ import annotations

import argparse
from pathlib import Path

from trials.study_spec import load_study

HELP = "run (or resume) a study: acquisition, practice and evaluation trials, into an output folder"


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got '{text}'") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got '{text}'")
    return value


def add_arguments(p):
    p.add_argument("study", type=Path, help="the study file (TOML; see README, 'Study file')")
    p.add_argument("--out", type=Path, required=True, help="output folder; re-run the same command to resume")
    p.add_argument("--workers", type=positive_int, default=1, help="local worker processes (default: 1)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run trials on a Dask distributed scheduler, e.g. tcp://host:8786 "
                        "(needs the 'dask' extra and an output folder the workers share)")
    p.add_argument("--restart", action="store_true",
                   help="start over: delete this folder's earlier results (needed when the study file changed)")
    p.add_argument("--no-record", action="store_true", help="skip the Rerun recordings (trial.rrd)")


def run(args) -> int:
    from trials.study import run_study  # heavy (matplotlib, scipy.stats, hmmlearn): only when run

    study = load_study(args.study)
    summary = run_study(study, args.out, workers=args.workers, scheduler=args.scheduler,
                        restart=args.restart, record=not args.no_record)
    print(f"study {study.name}: {summary['ran']} trials run, {summary['skipped']} already finished, "
          f"{summary['total']} in all -> {args.out / 'trials.csv'}")
    return 0
