"""The options of ``PTrackEnv`` (keywords of ``gymnasium.make``), checked: bad input is one-line InputError."""

from __future__ import annotations

import math
import weakref
from pathlib import Path

import numpy as np

from assistlab.controllers import phase_plan
from assistlab.models.basics.errors import InputError
from assistlab.models.plant import DT
from assistlab.models.reference import Reference
from assistlab.trials.humans import DISAGREEMENT, NOVEL_DEVIATION, profile_params
from assistlab.trials.study.default_model import default_reference

#: default reward weights: per N of the person's force, per m of error, per N of the robot's force, each per s
REWARD_WEIGHTS = {"human": 1.0, "error": 1000.0, "robot": 0.1}
ERROR_TARGETS = ("intent", "track")
INTENTS = ("as-demonstrated", "alternative", "novel")
PHASES = phase_plan.PHASES
DEFAULT_CONTROL_PERIOD = 0.01   #: s, 10 physics steps


def number(value) -> bool:
    """A finite real number (not a bool)."""
    return isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool) and math.isfinite(value)


def steps_per_action(control_period) -> int:
    """Physics steps of 1 ms in one control period."""
    if not number(control_period) or control_period <= 0:
        raise InputError(f"control_period must be a positive number of seconds, got {control_period!r}")
    n = int(round(control_period / DT))
    if n < 1 or abs(n * DT - control_period) > 1e-9:
        raise InputError(f"control_period must be a whole number of {DT * 1e3:g} ms physics steps, got {control_period!r} s")
    return n


def weights(reward_weights) -> dict:
    """The reward weights: the defaults, overridden by ``reward_weights``."""
    weights = dict(REWARD_WEIGHTS)
    if reward_weights is None:
        return weights
    if not isinstance(reward_weights, dict):
        raise InputError(f"reward_weights must be a dict with keys {', '.join(REWARD_WEIGHTS)}, got {reward_weights!r}")
    unknown = sorted(set(reward_weights) - set(REWARD_WEIGHTS))
    if unknown:
        raise InputError(f"reward_weights: unknown key(s) {', '.join(unknown)}; known: {', '.join(REWARD_WEIGHTS)}")
    for key, value in reward_weights.items():
        if not number(value) or value < 0:
            raise InputError(f"reward_weights.{key} must be a finite number >= 0, got {value!r}")
        weights[key] = float(value)
    return weights


def intended_segments(intent, human: str, params: dict) -> list | None:
    """The person's segments for ``intent`` (as assistlab.trials.study.runner builds an evaluation trial's)."""
    if isinstance(intent, (list, tuple)):
        return [dict(s) for s in intent]
    if intent not in INTENTS:
        raise InputError(f"intent must be one of {', '.join(INTENTS)} or a list of segments, got {intent!r}")
    if intent == "alternative":
        return [dict(s) for s in DISAGREEMENT]
    if intent == "novel":
        own = profile_params(human, **params).segments
        return [dict(s) for s in own] + [dict(s) for s in NOVEL_DEVIATION]
    return None


def load_reference(reference) -> Reference | None:
    """The option ``reference``: "default", None, a Reference or a reference .npz path."""
    if reference is None or isinstance(reference, Reference):
        pass
    elif isinstance(reference, str) and reference == "default":
        reference = default_reference()
    elif isinstance(reference, (str, Path)):
        reference = Reference.load(reference)
    else:
        raise InputError(f"reference must be 'default', None, a Reference or a reference .npz path, got {reference!r}")
    if reference is not None and abs(reference.dt - DT) > 1e-12:
        raise InputError(f"{reference.source}: dt={reference.dt} s, but the environment simulates at dt={DT} s")
    return reference


#: the last two references' rows ((weak reference, rows), ...): a vector environment's N sub-environments
#: share one reference (and, by phase, its reference by phase), and its rows take ~30 ms to build
_last_rows: list = []


def reference_rows(reference: Reference | None) -> list[tuple]:
    """Per reference step the 10 observation values ``ref_mean, ref_var_pos, ref_var_vel, ref_var_force``.

    The list is shared by the callers of one reference (read it, do not change it); a
    reference is a fitted model, not changed in place.
    """
    if reference is None:
        return [(0.0,) * 10]
    for ref, rows in _last_rows:
        if ref() is reference:
            return rows
    var = np.diagonal(reference.cov, axis1=1, axis2=2)
    fvar = np.diagonal(reference.force_cov, axis1=1, axis2=2)
    rows = [tuple(row) for row in np.hstack([reference.mean, var, fvar]).tolist()]
    _last_rows[:] = [(weakref.ref(reference), rows), *_last_rows[:1]]
    return rows
