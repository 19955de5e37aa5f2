"""A study's ``[pareto]`` (parsed with the analysis plan, :class:`~assistlab.trials.analysis.hypotheses.Pareto`):
plans compared on two costs at once, each read in the condition of its own intent.

A *plan* is the conditions of a study that differ only in their name and intent (the same
controller, theta, risk, parameters, calibration and deviation).  ``[pareto]`` names two
costs, each a metric read in the plan's condition of one intent, for instance the
interactive force while the person departs (``intent = "alternative"``) and the human
effort while they agree (``"as-demonstrated"``); both lower is better.  Each plan with a
condition of both intents is a point: per participant the mean over repetitions, then the
mean over participants with its 95 % Student's t interval.  A plan is *dominated* when,
over the participants who met both plans, another plan's mean is no higher on both costs
and lower on one (Pareto 1906; the front is the plans no other dominates); each domination
comes with those paired differences and their 95 % intervals, so that its size can be read
against the SESOI.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from assistlab.trials.analysis.hypotheses import Pareto
from assistlab.trials.analysis.statistics import mean_ci


@dataclass(frozen=True)
class Point:
    """A plan's two costs: mean over participants, 95 % t half-width (NaN for n < 2), participants; and the 95 %
    half-widths of its paired differences from the first plan (``paired``: NaN for the first plan itself)."""

    label: str
    x: float
    x_half: float
    y: float
    y_half: float
    n: int
    x_paired: float = math.nan
    y_paired: float = math.nan


def participant_means(rows: list[dict], condition: str, metric: str) -> dict[str, float]:
    """participant -> mean over its evaluation repetitions of ``metric`` in ``condition`` (finite values only).

    ``rows``: trials.csv's rows (:func:`assistlab.trials.study.results.read_rows`), metrics in SI.
    """
    cells: dict[str, list[float]] = {}
    for r in rows:
        if r["stage"] == "evaluation" and r["condition"] == condition and math.isfinite(r[metric]):
            cells.setdefault(r["participant"], []).append(float(r[metric]))
    return {p: float(np.mean(v)) for p, v in cells.items()}


def points(rows: list[dict], pareto: Pareto) -> dict[str, Point]:
    """Each plan's two costs.

    Parameters
    ----------
    rows : list of dict
        trials.csv's rows (metrics in SI).
    pareto : Pareto

    Returns
    -------
    dict
        label -> :class:`Point`, in the plans' order, over the participants who met both of the plan's
        conditions (a plan that nobody met both of is left out).
    """
    out = {}
    first = None
    for label, cx, cy in pareto.plans:
        xs, ys = participant_means(rows, cx, pareto.x.metric), participant_means(rows, cy, pareto.y.metric)
        both = sorted(set(xs) & set(ys))
        if not both:
            continue
        mx, hx, _ = mean_ci([xs[p] for p in both])
        my, hy, _ = mean_ci([ys[p] for p in both])
        px = py = math.nan
        if first is None:
            first = (xs, ys)
        else:
            common = [p for p in both if p in first[0] and p in first[1]]
            if common:
                px = mean_ci([xs[p] - first[0][p] for p in common])[1]
                py = mean_ci([ys[p] - first[1][p] for p in common])[1]
        out[label] = Point(label, mx, hx, my, hy, len(both), px, py)
    return out


@dataclass(frozen=True)
class Domination:
    """``by`` dominates ``label``: over the ``n`` participants who met both plans, the paired differences
    ``label - by`` are no lower than 0 on both costs on average and above it on one; their means and 95 % t
    half-widths."""

    label: str
    by: str
    dx: float
    dx_half: float
    dy: float
    dy_half: float
    n: int


def dominations(rows: list[dict], pareto: Pareto, pts: dict[str, Point]) -> list[Domination]:
    """Every (dominated, dominator) pair of the plans in ``pts``, by the dominated plan's order then the dominator's.

    Parameters
    ----------
    rows : list of dict
        trials.csv's rows (metrics in SI).
    pareto : Pareto
    pts : dict
        :func:`points`.

    Returns
    -------
    list of Domination
        Decided on the participants each pair has in common (the plans' own means may rest on
        different participants where some met only one of them).
    """
    plans = {label: (cx, cy) for label, cx, cy in pareto.plans if label in pts}
    means = {label: (participant_means(rows, cx, pareto.x.metric), participant_means(rows, cy, pareto.y.metric))
             for label, (cx, cy) in plans.items()}
    out = []
    for a in pts:
        for b in pts:
            (xa, ya), (xb, yb) = means[a], means[b]
            both = sorted(set(xa) & set(ya) & set(xb) & set(yb))
            if a == b or not both:
                continue
            dx, hx, _ = mean_ci([xa[p] - xb[p] for p in both])
            dy, hy, _ = mean_ci([ya[p] - yb[p] for p in both])
            if dx >= 0.0 and dy >= 0.0 and (dx > 0.0 or dy > 0.0):
                out.append(Domination(a, b, dx, hx, dy, hy, len(both)))
    return out


def front(pts: dict[str, Point], doms: list[Domination]) -> list[str]:
    """The labels of ``pts`` that no plan dominates (:func:`dominations`), in their order."""
    dominated = {d.label for d in doms}
    return [k for k in pts if k not in dominated]


def group_fronts(rows: list[dict], pareto: Pareto) -> dict[str, tuple[int, list[str]]]:
    """The front within each population group (trials.csv's ``group``), where the study has two or more.

    Returns
    -------
    dict
        group -> (its participants, the labels on its front); empty with fewer than two groups.
    """
    groups = sorted({r.get("group") or "" for r in rows if r["stage"] == "evaluation"})
    if len(groups) < 2:
        return {}
    out = {}
    for g in groups:
        sub = [r for r in rows if (r.get("group") or "") == g]
        pts = points(sub, pareto)
        if pts:
            out[g or "(none)"] = (max(p.n for p in pts.values()), front(pts, dominations(sub, pareto, pts)))
    return out


def markdown(pareto: Pareto, pts: dict[str, Point], doms: list[Domination], scale: dict, units: dict,
             by_group: dict[str, tuple[int, list[str]]] | None = None) -> str:
    """The report's section: the points, the front, and each domination with its paired differences.

    Parameters
    ----------
    pareto : Pareto
    pts : dict
        :func:`points`.
    doms : list of Domination
        :func:`dominations`.
    scale, units : dict
        metric -> display scale (SI times it) and unit; a metric not named: 1 and none.
    by_group : dict, optional
        :func:`group_fronts`: a table of each group's front follows (is the front the same for every
        model of the person?).

    Returns
    -------
    str
        Markdown, starting with a blank line; plans that nobody met both conditions of are named under the table.
    """
    sx, sy = scale.get(pareto.x.metric, 1.0), scale.get(pareto.y.metric, 1.0)
    ux, uy = units.get(pareto.x.metric, ""), units.get(pareto.y.metric, "")
    on_front = set(front(pts, doms))

    def pm(m, h, s):
        return f"{m * s:.4g}" if h != h else f"{m * s:.4g} ± {h * s:.2g}"

    xname = f"{pareto.x.metric} ({ux}), intent {pareto.x.intent}"
    yname = f"{pareto.y.metric} ({uy}), intent {pareto.y.intent}"
    md = ["", "## Pareto front", "",
          f"Each plan (the conditions that differ only in intent) on two costs, both lower is better: x = {xname}; "
          f"y = {yname}. m ± h: the mean over the n participants of their means over repetitions and its 95 % "
          "interval (Student's t); a plan is dominated when, over the participants who met both, another's mean is no "
          "higher on both and lower on one. Figure: pareto.png.", "",
          "| plan | n | x | y | on the front | dominated by (x, y: paired difference, mean ± 95 % half-width) |",
          "|---|---|---|---|---|---|"]
    for label, p in pts.items():
        by = [d for d in doms if d.label == label]
        cell = "; ".join(f"{d.by} (x {pm(d.dx, d.dx_half, sx)}, y {pm(d.dy, d.dy_half, sy)})" for d in by)
        md.append(f"| {label} | {p.n} | {pm(p.x, p.x_half, sx)} | {pm(p.y, p.y_half, sy)} | "
                  f"{'yes' if label in on_front else 'no'} | {cell} |")
    missing = [label for label, _, _ in pareto.plans if label not in pts]
    if missing:
        md += ["", f"Not on the front: {', '.join(missing)} (no participant met both of the plan's conditions)."]
    if by_group:
        overall = set(on_front)
        md += ["", "By population group (the same rule within each group):", "",
               "| group | n | on the front | as over all participants |", "|---|---|---|---|"]
        for g, (n, labels) in by_group.items():
            md.append(f"| {g} | {n} | {', '.join(labels)} | {'yes' if set(labels) == overall else 'no'} |")
    return "\n".join(md) + "\n"
