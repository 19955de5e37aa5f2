"""argparse ``type=`` converters shared by the verbs (a bad value exits 2 with argparse's message)."""

from __future__ import annotations

import argparse
import math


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
