"""A study's analysis plan: its ``[[hypotheses]]``, ``[sesoi]`` and ``[pareto]`` (docs/reference/study-file.md).

``[pareto]`` names two costs on which the report compares the study's plans
(:mod:`assistlab.trials.analysis.pareto` computes the front).

The plan is part of the study file, fixed before anything runs, and travels with the
study's output in ``manifest.json`` (:meth:`AnalysisPlan.to_json`), so that
``assistlab report`` tests what the study declared and nothing else.

A hypothesis compares two conditions, named, on one metric (its primary outcome) and
expects ``A`` lower or higher than ``B``; the hypotheses of one ``family`` are
Holm-corrected together.  The smallest effect size of interest (SESOI) of a metric is a
number in the metric's SI unit, or a fraction of the unassisted mean (default 5 %).
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field

from assistlab import controllers
from assistlab.models.basics.errors import InputError
from assistlab.trials.metrics import NAMES as METRIC_NAMES

#: ``A`` below ``B`` (``lower``) or above it (``higher``)
DIRECTIONS = ("lower", "higher")
#: the metrics a hypothesis or a SESOI may name: every metric column of ``trials.csv`` and the operator's rating
METRICS = METRIC_NAMES + ("rating",)
#: the default SESOI: this fraction of the unassisted condition's mean
DEFAULT_FRACTION = 0.05
KEYS = {"name", "metric", "a", "b", "direction", "family", "statement"}


@dataclass(frozen=True)
class Hypothesis:
    """``A - B`` on ``metric`` is expected negative (``direction = "lower"``) or positive (``"higher"``).

    ``a``, ``b`` are condition names; ``family`` groups the hypotheses Holm corrects together.
    """

    name: str
    metric: str
    a: str
    b: str
    direction: str
    family: str
    statement: str = ""

    @property
    def sign(self) -> int:
        """The expected sign of ``A - B``: -1 (lower) or +1 (higher)."""
        return -1 if self.direction == "lower" else 1


@dataclass(frozen=True)
class Sesoi:
    """A smallest effect size of interest: ``value`` in the metric's SI unit, or (``relative``) a
    fraction of the unassisted mean."""

    value: float
    relative: bool = False


@dataclass(frozen=True)
class AnalysisPlan:
    """The hypotheses and the per-metric SESOI of a study (the metrics not named: :data:`DEFAULT_FRACTION`),
    and the two costs its plans are compared on (:mod:`assistlab.trials.analysis.pareto`; None: none)."""

    hypotheses: tuple[Hypothesis, ...] = ()
    sesoi: dict = field(default_factory=dict)
    pareto: Pareto | None = None

    def families(self) -> dict[str, list[Hypothesis]]:
        """family -> its hypotheses, both in file order."""
        out: dict[str, list[Hypothesis]] = {}
        for h in self.hypotheses:
            out.setdefault(h.family, []).append(h)
        return out

    def sesoi_of(self, metric: str) -> Sesoi:
        return self.sesoi.get(metric, Sesoi(DEFAULT_FRACTION, relative=True))

    def to_json(self) -> dict:
        """Plain data for the manifest (:meth:`from_json` reads it back)."""
        return {"hypotheses": [{"name": h.name, "metric": h.metric, "a": h.a, "b": h.b, "direction": h.direction,
                                "family": h.family, "statement": h.statement} for h in self.hypotheses],
                "sesoi": {m: ({"relative": s.value} if s.relative else s.value) for m, s in self.sesoi.items()},
                **({"pareto": self.pareto.to_json()} if self.pareto is not None else {})}

    @classmethod
    def from_json(cls, data: dict, src: str = "manifest.json") -> AnalysisPlan:
        """The plan of :meth:`to_json`; InputError naming ``src`` when it is malformed."""
        try:
            hyps = tuple(Hypothesis(**h) for h in data.get("hypotheses", []))
            sesoi = {m: _sesoi(src, f"sesoi.{m}", v) for m, v in data.get("sesoi", {}).items()}
            pareto = Pareto.from_json(data["pareto"]) if "pareto" in data else None
        except (TypeError, AttributeError, KeyError) as exc:
            raise InputError(f"{src}: analysis plan: malformed ({exc})") from None
        return cls(hyps, sesoi, pareto)


def _fail(src, key, message):
    raise InputError(f"{src}: {key}: {message}")


#: the keys of ``[pareto]`` and of each of its two axes
PARETO_KEYS = ("x", "y")
AXIS_KEYS = ("metric", "intent")


@dataclass(frozen=True)
class Axis:
    """One cost: ``metric`` (a metric column of trials.csv, SI) in each plan's condition of ``intent``."""

    metric: str
    intent: str


@dataclass(frozen=True)
class Pareto:
    """The two costs and the plans compared on them, ``(label, x condition, y condition)`` in file order.

    A plan's label is the name of its condition of the y axis's intent.
    """

    x: Axis
    y: Axis
    plans: tuple[tuple[str, str, str], ...]

    def to_json(self) -> dict:
        return {"x": vars(self.x), "y": vars(self.y), "plans": [list(p) for p in self.plans]}

    @classmethod
    def from_json(cls, data: dict) -> Pareto:
        return cls(Axis(**data["x"]), Axis(**data["y"]), tuple(tuple(p) for p in data["plans"]))


def _plan_key(cond) -> str:
    """What a plan is: the controller and its parameters (theta and risk among them), calibration and deviation."""
    return repr((cond.controller, sorted(cond.controller_params().items()), cond.calibrate, cond.deviation))


def parse_pareto(src: str, table, conditions) -> Pareto:
    """``[pareto]`` of a study file against its ``conditions``.

    Parameters
    ----------
    src : str
        The file, for messages.
    table : dict
        The parsed ``[pareto]`` table: ``x`` and ``y``, each ``{ metric = ..., intent = ... }``.
    conditions : sequence of Condition
        The study's conditions (:class:`assistlab.trials.study.spec.Condition`: name, intent and plan fields).

    Returns
    -------
    Pareto

    Raises
    ------
    InputError
        One line naming the key: an unknown key or metric, an intent no condition has, two conditions of
        one plan with the same intent, fewer than two plans with a condition of both intents.
    """
    if not isinstance(table, dict):
        _fail(src, "pareto", "must be a table: x = { metric = ..., intent = ... }, y = { ... }")
    for key in table:
        if key not in PARETO_KEYS:
            _fail(src, f"pareto.{key}", "unknown key (x and y, each { metric = ..., intent = ... })")
    intents = list(dict.fromkeys(c.intent for c in conditions))
    axes = []
    for key in PARETO_KEYS:
        axis = table.get(key)
        if not isinstance(axis, dict) or set(axis) != set(AXIS_KEYS):
            _fail(src, f"pareto.{key}", f"must be {{ metric = ..., intent = ... }}, got {axis!r}")
        if axis["metric"] not in METRIC_NAMES:
            _fail(src, f"pareto.{key}.metric", f"unknown metric {axis['metric']!r} (a metric column of trials.csv)")
        if axis["intent"] not in intents:
            _fail(src, f"pareto.{key}.intent", f"no condition has intent {axis['intent']!r} (they have: "
                  f"{', '.join(intents)})")
        axes.append(Axis(axis["metric"], axis["intent"]))
    x, y = axes
    by_plan: dict[str, dict[str, str]] = {}
    for c in conditions:
        same = by_plan.setdefault(_plan_key(c), {})
        if c.intent in same:
            _fail(src, "pareto", f"conditions '{same[c.intent]}' and '{c.name}' are one plan with the same intent "
                  f"{c.intent!r}: a point needs one condition per intent")
        same[c.intent] = c.name
    plans = tuple((m[y.intent], m[x.intent], m[y.intent]) for m in by_plan.values() if x.intent in m and y.intent in m)
    if len(plans) < 2:
        _fail(src, "pareto", f"{len(plans)} plan(s) have a condition of intent {x.intent!r} and one of "
              f"{y.intent!r} with the same controller and parameters: a front needs two")
    return Pareto(x, y, plans)


def _choice(src, key, value, choices, what):
    if value not in choices:
        close = difflib.get_close_matches(str(value), list(choices), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        _fail(src, key, f"unknown {what} {value!r}{hint}")
    return value


def _text(src, key, value):
    if not isinstance(value, str) or not value.strip():
        _fail(src, key, f"must be a non-empty string, got {value!r}")
    return value


def _condition(src, key, value, conditions) -> str:
    """A condition by name, or ``{ controller = ..., intent = ... }`` naming exactly one condition."""
    names = [c.name for c in conditions]
    if isinstance(value, str):
        return _choice(src, key, value, names, "condition")
    if not isinstance(value, dict) or "controller" not in value or set(value) - {"controller", "intent"}:
        _fail(src, key, f"must be a condition's name or {{ controller = ..., intent = ... }}, got {value!r}")
    try:
        ctrl = controllers.canonical(_text(src, f"{key}.controller", value["controller"]))
    except InputError as exc:
        _fail(src, f"{key}.controller", str(exc).split(";")[0])
    intent = value.get("intent")
    hits = [c.name for c in conditions if c.controller == ctrl and intent in (None, c.intent)]
    where = f"controller {ctrl}" + (f" and intent {intent}" if intent is not None else "")
    if not hits:
        _fail(src, key, f"no condition has {where}")
    if len(hits) > 1:
        _fail(src, key, f"{len(hits)} conditions have {where} ({', '.join(hits)}): name one")
    return hits[0]


def _sesoi(src, key, value) -> Sesoi:
    if isinstance(value, dict):
        if set(value) != {"relative"}:
            _fail(src, key, f"must be a number (the metric's SI unit) or {{ relative = FRACTION }}, got {value!r}")
        frac = value["relative"]
        if isinstance(frac, bool) or not isinstance(frac, (int, float)) or not 0 < frac <= 1:
            _fail(src, f"{key}.relative", f"must be a fraction in (0, 1] of the unassisted mean, got {frac!r}")
        return Sesoi(float(frac), relative=True)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
        _fail(src, key, f"must be a finite number > 0 (the metric's SI unit), got {value!r}")
    return Sesoi(float(value))


def parse_plan(src: str, doc: dict, conditions) -> AnalysisPlan:
    """The ``[[hypotheses]]``, ``[sesoi]`` and ``[pareto]`` of a parsed study file, against its ``conditions``.

    Raises
    ------
    InputError
        One line naming the file and the field: an unknown metric or condition, a bad
        direction, a duplicate name, a hypothesis comparing a condition with itself.
    """
    hyps = []
    raw = doc.get("hypotheses", [])
    if not isinstance(raw, list) or not all(isinstance(h, dict) for h in raw):
        _fail(src, "hypotheses", "must be [[hypotheses]] tables")
    for i, h in enumerate(raw):
        where = f"hypotheses[{i}]"
        for key in h:
            if key not in KEYS:
                close = difflib.get_close_matches(key, sorted(KEYS), n=1)
                _fail(src, f"{where}.{key}", "unknown key" + (f" (did you mean '{close[0]}'?)" if close else ""))
        for key in ("name", "metric", "a", "b", "direction"):
            if key not in h:
                _fail(src, f"{where}.{key}", "missing")
        name = _text(src, f"{where}.name", h["name"])
        if name in {q.name for q in hyps}:
            _fail(src, f"{where}.name", f"duplicate hypothesis name '{name}'")
        metric = _choice(src, f"{where}.metric", h["metric"], METRICS, "metric")
        a = _condition(src, f"{where}.a", h["a"], conditions)
        b = _condition(src, f"{where}.b", h["b"], conditions)
        if a == b:
            _fail(src, f"{where}.b", f"compares condition '{a}' with itself")
        direction = h["direction"]
        if direction not in DIRECTIONS:
            _fail(src, f"{where}.direction", f"must be \"lower\" or \"higher\" (A against B), got {direction!r}")
        family = _text(src, f"{where}.family", h.get("family", name))
        statement = h.get("statement", "")
        if not isinstance(statement, str):
            _fail(src, f"{where}.statement", f"must be a string, got {statement!r}")
        hyps.append(Hypothesis(name, metric, a, b, direction, family, statement))
    table = doc.get("sesoi", {})
    if not isinstance(table, dict):
        _fail(src, "sesoi", "must be a table: metric = number or { relative = FRACTION }")
    sesoi = {_choice(src, f"sesoi.{m}", m, METRICS, "metric"): _sesoi(src, f"sesoi.{m}", v) for m, v in table.items()}
    pareto = parse_pareto(src, doc["pareto"], conditions) if "pareto" in doc else None
    return AnalysisPlan(tuple(hyps), sesoi, pareto)
