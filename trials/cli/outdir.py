"""The ``--out`` folder of a verb: refused when it holds anything unless ``--force``; ``--record``, ``--lsl``.

A folder that already holds results mixes two runs (a new ``trial.npz`` beside an old
``trial.rrd``, which ``model fit DIR/trial.rrd`` would then read), so every verb that
writes a folder refuses a non-empty one.  ``--force`` removes what the verb writes
(the names it owns, listed by the verb) and leaves anything else in the folder alone.
Studies and the demo resume into their own folder (the manifest says it is theirs):
:func:`check_out` is for a folder that is not one.

While a ``--force`` run writes, the outputs it replaces wait in a hidden ``.replaced-*``
folder of ``--out`` (with a ``.claimed.json`` naming the process and the verb's names).  A
run killed outright (SIGKILL, power loss) leaves it behind; the next verb into that folder
puts those outputs back, removing what the killed run had written of its names (it never
finished), and says so in one line, before it checks the folder.  A run that finished
renames the folder ``.discarded-*`` before deleting it, so a kill during the deletion leaves
only what the next verb deletes.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

from assistlab.models.basics.errors import InputError
from assistlab.trials.recording.layout import RECORD_MODES, record_mode


def add_force(p: argparse.ArgumentParser, what: str) -> None:
    """``--force``: remove ``what`` (the verb's own outputs) from a non-empty ``--out`` first."""
    p.add_argument("--force", action="store_true",
                   help=f"write into a non-empty --out: remove {what} there first (other files are left alone)")


def add_record(p: argparse.ArgumentParser) -> None:
    """``--record full|decimated|none`` and its older spelling ``--no-record``."""
    p.add_argument("--record", choices=RECORD_MODES, default=None,
                   help="the Rerun recording of each trial: full (every 1 kHz row), decimated (signals at "
                        "100 Hz, the world at 30 Hz; ~6x smaller) or none (default: full)")
    p.add_argument("--no-record", action="store_true", help="the same as --record none")


def lsl_outlets(args, study: str | None = None):
    """The Lab Streaming Layer outlets of ``--lsl`` (:class:`assistlab.trials.lsl.LslOutlets`), or None.

    Kept on ``args`` (``lsl_outlets_``) so that :func:`close_lsl` closes them when the verb returns.
    """
    if not getattr(args, "lsl", False):
        return None
    from assistlab.trials.lsl import LslOutlets  # pylsl: only with --lsl

    outlets = LslOutlets(study=study)
    print(f"lsl: streaming '{outlets.name}' (1 kHz signals) and '{outlets.name}-events' "
          f"(source ids {outlets.source}-signals, -events)", flush=True)
    args.lsl_outlets_ = outlets
    return outlets


def close_lsl(args) -> None:
    """Close the verb's LSL outlets, if it opened any: the last samples reach the consumers first
    (:meth:`assistlab.trials.lsl.LslOutlets.close`)."""
    outlets = getattr(args, "lsl_outlets_", None)
    if outlets is not None:
        outlets.close()


def record_of(args) -> str | None:
    """``"full"``, ``"decimated"`` or None from ``--record`` / ``--no-record``."""
    if args.no_record and args.record not in (None, "none"):
        raise InputError(f"--no-record and --record {args.record}: give one")
    return None if args.no_record else record_mode(args.record or "full")


def owned(out: Path, names) -> list[Path]:
    """The entries of ``out`` matching the glob patterns ``names``, sorted."""
    return sorted({p for pattern in names for p in out.glob(pattern)})


ASIDE = ".replaced-"       #: prefix of the folder the replaced outputs wait in while a --force run writes
DISCARDED = ".discarded-"  #: prefix of that folder once the run has finished (deleted next)
CLAIM = ".claimed.json"    #: in it: {"pid": ..., "names": [...]}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:      # another user's process
        return True
    return True


def recover(out: Path) -> None:
    """Put back what a killed ``--force`` run into ``out`` had moved aside (module docstring); delete what a
    finished one left to delete.

    Raises
    ------
    InputError
        Another process that is still running is writing into ``out``.
    """
    out = Path(out)
    if not out.is_dir():
        return
    for junk in sorted(out.glob(DISCARDED + "*")):
        shutil.rmtree(junk, ignore_errors=True)
    for aside in sorted(p for p in out.glob(ASIDE + "*") if p.is_dir()):
        try:
            claim = json.loads((aside / CLAIM).read_text())
            pid, names = int(claim["pid"]), tuple(claim["names"])
        except (OSError, ValueError, KeyError, TypeError):
            # killed before the claim was written: nothing was moved yet, or (an old folder) its entries alone
            pid, names = None, tuple(p.name for p in aside.iterdir())
        if pid is not None and pid != os.getpid() and _alive(pid):
            raise InputError(f"{out}: another process (pid {pid}) is writing into this folder; wait for it, "
                             "or use another --out")
        kept = [p for p in aside.iterdir() if p.name != CLAIM]
        if kept:
            for path in owned(out, names):
                _remove(path)
            for path in kept:
                os.replace(path, out / path.name)
            print(f"{out}: a run into this folder was killed before it finished: put back the "
                  f"{len(kept)} outputs it had replaced ({', '.join(sorted(p.name for p in kept)[:3])}"
                  f"{' ...' if len(kept) > 3 else ''})", file=sys.stderr, flush=True)
        shutil.rmtree(aside)


def check_out(out: Path, force: bool, verb: str) -> None:
    """Refuse a non-empty ``out`` unless ``force`` (a file in its place always); first :func:`recover` it."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: is a file, expected an output folder")
    recover(out)
    if force or not out.is_dir():
        return
    shown = sorted(p.name for p in out.iterdir())
    if shown:
        more = f" and {len(shown) - 3} more" if len(shown) > 3 else ""
        raise InputError(f"{out}: output folder is not empty ({', '.join(shown[:3])}{more}); "
                         f"use another --out, or --force to replace what {verb} writes there")


@contextlib.contextmanager
def claimed(out: Path, force: bool, names, verb: str):
    """A block that writes the verb's outputs ``names`` into ``out``, replacing earlier ones only with ``force``.

    A non-empty ``out`` is refused without ``force``.  With it, the entries matching
    ``names`` are moved aside into a hidden folder of ``out`` for the block, and
    deleted when it ends normally; if the block raises (bad input found late, Ctrl-C),
    what it wrote of ``names`` is removed and the earlier entries are put back, so a
    failed run loses nothing that was there.

    Parameters
    ----------
    out : Path
        The ``--out`` folder (it need not exist).
    force : bool
    names : iterable of str
        Glob patterns of what the verb writes into ``out`` (``"trial.npz"``, ``"run-*"``).
    verb : str
        For the message.

    Raises
    ------
    InputError
        ``out`` is a file, or holds something and ``force`` is not given.
    """
    out = Path(out)
    names = tuple(names)
    check_out(out, force, verb)
    aside = None
    earlier = owned(out, names) if out.is_dir() else []
    if earlier:
        aside = Path(tempfile.mkdtemp(prefix=ASIDE, dir=out))
        (aside / CLAIM).write_text(json.dumps({"pid": os.getpid(), "names": list(names)}))
        for path in earlier:
            os.replace(path, aside / path.name)
    try:
        yield out
    except BaseException:
        if aside is not None:
            for path in owned(out, names):
                _remove(path)
            for path in aside.iterdir():
                if path.name != CLAIM:
                    os.replace(path, out / path.name)
            shutil.rmtree(aside)
        raise
    if aside is not None:
        done = aside.with_name(DISCARDED + aside.name[len(ASIDE):])
        os.replace(aside, done)      # from here on the earlier outputs are given up, even if this is killed
        shutil.rmtree(done)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    else:
        path.unlink()
