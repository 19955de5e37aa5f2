"""The ``assistlab`` command: one module per verb under ``trials/cli``.

Each verb module defines ``HELP`` (one line), ``add_arguments(parser)`` and
``run(args) -> int``.  Bad input anywhere raises :class:`assistlab.models.InputError`,
which becomes one line on stderr and exit code 2.

The command line lives in ``trials`` rather than ``app`` because it drives
studies, models and controllers; in ``app`` it would make the app depend on
``trials`` and close a dependency cycle.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from assistlab.models.basics.errors import InputError
from assistlab.trials.cli.outdir import close_lsl
from assistlab.trials.recording.layout import RecordingError

#: verb name -> module under assistlab.trials.cli, in the order ``--help`` lists them
VERBS = {
    "demo": "demo",
    "trial": "trial",
    "model": "model",
    "gains": "gains",
    "verify": "verify",
    "calibrate": "calibrate",
    "study": "study",
    "report": "report",
    "play": "play",
    "review": "review",
    "export": "export",
    "bench": "bench",
    "device": "device",
}


class _Parser(argparse.ArgumentParser):
    """argparse that exits 2 with one line (its default prints the usage too)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="assistlab", description=(
        "Risk-sensitive optimal feedback control for haptic assistance: "
        "trials, task models, controllers, studies and their review."))
    sub = parser.add_subparsers(dest="verb", metavar="VERB", parser_class=_Parser)
    for verb, module_name in VERBS.items():
        module = importlib.import_module(f"assistlab.trials.cli.{module_name}")
        p = sub.add_parser(verb, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:   # --help (0) or a usage error (2), already printed
        return int(exc.code or 0)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        try:
            return int(args._run(args) or 0)
        finally:
            close_lsl(args)
    except InputError as exc:
        print(f"assistlab {args.verb}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"assistlab {args.verb}: interrupted", file=sys.stderr)
        return 130
    except RecordingError as exc:   # Rerun refused to open or write a recording
        print(f"assistlab {args.verb}: recording failed: {exc}", file=sys.stderr)
        return 1
    except (FileNotFoundError, PermissionError, IsADirectoryError, NotADirectoryError) as exc:
        print(f"assistlab {args.verb}: {exc.filename or ''}: {exc.strerror}", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug, not bad input: say so in one line
        if os.environ.get("ASSISTLAB_DEBUG"):
            raise
        print(f"assistlab {args.verb}: internal error: {type(exc).__name__}: {exc} "
              "(set ASSISTLAB_DEBUG=1 for the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
