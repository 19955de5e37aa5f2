"""The environment's person: a profile, fixed parameter overrides, and parameters drawn per episode.

A population is written as in a study file (DESIGN.md sec. 3, "Populations"):
each entry maps a :class:`~assistlab.trials.humans.HumanParams` field to a
number (fixed) or to one distribution,

* ``{"lognormal": {"median": m, "gsd": g}}``: ``m * g**z``, ``z ~ N(0, 1)``
  (``g`` is the geometric standard deviation, > 1);
* ``{"uniform": [a, b]}``: uniform on ``[a, b]``.

Draws are made in sorted field order from a generator of the episode's seed,
so one seed gives one person whatever order the dictionary was written in.
"""

from __future__ import annotations

import math

import numpy as np

from assistlab.models.errors import InputError
from assistlab.trials.humans import profile_params

#: spawn key of the population's random stream: independent of the person's noise,
#: which :func:`assistlab.trials.loop.trial_person` seeds with ``SeedSequence(seed)`` itself
POPULATION_STREAM = 0x706F70  # "pop"


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def check_population(population: dict | None, human: str, fixed: dict) -> dict:
    """Validate ``population``; returns a plain copy.

    Raises
    ------
    InputError
        Unknown distribution, bad arguments, or a field the profile does not have
        (checked by :func:`~assistlab.trials.humans.profile_params` on a draw).
    """
    if population is None:
        return {}
    if not isinstance(population, dict):
        raise InputError(f"population must be a dict of parameter -> distribution, got {population!r}")
    out = {}
    for name, spec in population.items():
        where = f"population.{name}"
        if _number(spec):
            out[name] = float(spec)
            continue
        if not (isinstance(spec, dict) and len(spec) == 1):
            raise InputError(f"{where}: expected a number, {{'lognormal': {{...}}}} or {{'uniform': [a, b]}}, got {spec!r}")
        (kind, args), = spec.items()
        if kind == "lognormal":
            if not (isinstance(args, dict) and set(args) == {"median", "gsd"}
                    and _number(args["median"]) and _number(args["gsd"])):
                raise InputError(f"{where}.lognormal: expected {{'median': m, 'gsd': g}} (numbers), got {args!r}")
            if args["median"] <= 0 or args["gsd"] < 1:
                raise InputError(f"{where}.lognormal: median must be > 0 and gsd >= 1, got {args}")
            out[name] = {"lognormal": {"median": float(args["median"]), "gsd": float(args["gsd"])}}
        elif kind == "uniform":
            if not (isinstance(args, (list, tuple)) and len(args) == 2 and all(_number(a) for a in args)):
                raise InputError(f"{where}.uniform: expected [a, b] (numbers), got {args!r}")
            if not args[0] <= args[1]:
                raise InputError(f"{where}.uniform: a must be <= b, got {list(args)}")
            out[name] = {"uniform": [float(args[0]), float(args[1])]}
        else:
            raise InputError(f"{where}: unknown distribution {kind!r}; choose 'lognormal' or 'uniform'")
    both = sorted(set(out) & set(fixed))
    if both:
        raise InputError(f"population and human_params both set {', '.join(both)}")
    # a draw through the profile's own checks: unknown fields and out-of-range values fail here, once
    profile_params(human, **fixed, **draw(out, np.random.default_rng(0)))
    return out


def draw(population: dict, rng: np.random.Generator) -> dict:
    """One person's parameters from a checked ``population`` (sorted field order)."""
    params = {}
    for name in sorted(population):
        spec = population[name]
        if isinstance(spec, float):
            params[name] = spec
        elif "lognormal" in spec:
            p = spec["lognormal"]
            params[name] = p["median"] * p["gsd"] ** float(rng.standard_normal())
        else:
            a, b = spec["uniform"]
            params[name] = float(rng.uniform(a, b))
    return params


def population_rng(seed: int) -> np.random.Generator:
    """The population's generator for episode ``seed`` (a stream apart from the person's noise)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(POPULATION_STREAM,)))
