"""``assistlab report``: tables (printed, CSV, Markdown) and figures of a study."""

from __future__ import annotations

from pathlib import Path

HELP = ("summarise a study folder: table with 95 percent CIs, hypotheses H1-H3 (mixed models, Wilcoxon with Holm, "
        "effect sizes, power), paired-line and interval figures, Fig. 7 per participant")


def add_arguments(p):
    p.add_argument("dir", type=Path, help="a study output folder (holds trials.csv)")
    p.add_argument("--no-figures", action="store_true", help="tables only")


def run(args) -> int:
    from assistlab.trials.study.report import report  # heavy (matplotlib, scipy.stats): only when run

    result = report(args.dir, figures=not args.no_figures)
    print("wrote " + ", ".join(str(p) for p in result["written"]))
    return 0
