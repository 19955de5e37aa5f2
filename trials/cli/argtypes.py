"""argparse ``type=`` converters shared by the verbs (a bad value exits 2 with argparse's message)."""

from __future__ import annotations

import argparse
import math
import os


def _int_at_least(text: str, minimum: int, expected: str) -> int:
    """``int(text)`` if it is >= ``minimum``; else argparse's error "<expected>, got '<text>'"."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{expected}, got '{text}'") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"{expected}, got '{text}'")
    return value


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    return _int_at_least(text, 1, "must be a positive integer")


#: ``--workers`` may ask for this many processes per CPU at most.  Trials are CPU-bound and each
#: worker is a spawned interpreter with its own imports, so beyond a few per CPU they only queue
#: and take memory; more is refused rather than clamped, so that a typo (80 for 8) is seen
WORKERS_PER_CPU = 4


def usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:      # macOS, Windows
        return os.cpu_count() or 1


def max_workers() -> int:
    """The largest ``--workers``: ``WORKERS_PER_CPU`` x :func:`usable_cpus`."""
    return WORKERS_PER_CPU * usable_cpus()


def worker_count(text: str) -> int:
    """argparse type: a number of local worker processes, 1 to :func:`max_workers`."""
    value = positive_int(text)
    cpus = usable_cpus()
    if value > WORKERS_PER_CPU * cpus:
        raise argparse.ArgumentTypeError(f"at most {WORKERS_PER_CPU * cpus} ({WORKERS_PER_CPU} per CPU, "
                                         f"{cpus} CPU{'' if cpus == 1 else 's'} here), got '{text}'")
    return value


def seed_type(text: str) -> int:
    """argparse type: a non-negative integer seed."""
    return _int_at_least(text, 0, "seed must be a non-negative integer")


def positive_seconds(text: str) -> float:
    """argparse type: a number of seconds in (0, 3600] (a trial's log is preallocated)."""
    message = f"must be a positive number of seconds up to 3600, got '{text}'"
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(message) from None
    if not (math.isfinite(value) and 0 < value <= 3600.0):
        raise argparse.ArgumentTypeError(message)
    return value


def key_value(text: str) -> tuple[str, object]:
    """argparse type: ``KEY=VALUE`` with VALUE a number, true/false, or JSON (a list, an object); else a string."""
    import json

    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"must be KEY=VALUE, got '{text}'")
    value = value.strip()
    try:
        parsed = json.loads(value)
    except ValueError:
        parsed = value
    return key.strip(), parsed



def add_controller_param(p: argparse.ArgumentParser, whose: str = "the controller") -> None:
    """The repeatable ``--controller-param KEY=VALUE`` option (:func:`with_controller_params` merges it)."""
    p.add_argument("--controller-param", type=key_value, action="append", default=[], metavar="KEY=VALUE",
                   help=f"a parameter of {whose} beyond the options above, e.g. seeking=0.5 or, from "
                        "assistlab calibrate, baseline=3.1 and alarm_level=7.2 for adaptive-risk (repeatable)")


def with_controller_params(params: dict, pairs) -> dict:
    """``params`` with the ``--controller-param`` pairs added; one line if a pair repeats a key another option set."""
    from assistlab.models.basics.errors import InputError

    out = dict(params)
    for key, value in pairs:
        if key in out:
            raise InputError(f"--controller-param {key}=... repeats a value another option set ({key}={out[key]!r})")
        out[key] = value
    return out
