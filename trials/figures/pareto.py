"""Pareto figures: adaptive-risk against fixed risks (the observer benchmark), and a study's plans (the report).

:func:`pareto_figure`: the two costs a risk trades, one panel per feed-forward setting.

Each fixed risk (a signed fraction of the admissible bound, negative risk-averse) is a point of
(interactive force while the person departs, human effort while they agree); the points join in
order of risk, the non-dominated ones (the Pareto front of the fixed risks, both costs lower is
better) are filled, adaptive-risk is the star and adaptive-risk calibrated on the person's
practice (when measured) the diamond. A fixed risk dominates adaptive-risk where it lies below
and to the left of the star (the shaded quadrant).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from assistlab.trials.figures.style import CONTROLLER_COLORS

#: the label of adaptive-risk's point in ``points``
ADAPTIVE = "adaptive-risk"
#: the label of adaptive-risk calibrated on each person's practice trials (optional in ``points``)
CALIBRATED = "adaptive-risk, calibrated"


def front(points: dict[str, tuple[float, float]]) -> list[str]:
    """The labels of the points no other point dominates (both coordinates <=, one <), in the input order."""
    items = list(points.items())
    return [k for k, (x, y) in items
            if not any(u <= x and v <= y and (u < x or v < y) for j, (u, v) in items if j != k)]


def pareto_figure(panels: dict[str, dict[str, tuple[float, float]]], people: str = "") -> Figure:
    """The figure: one panel per entry of ``panels`` (title -> {label: (force N, effort N)}).

    Each panel's ``points`` hold ``ADAPTIVE``, optionally ``CALIBRATED``, and the fixed risks
    labelled as signed fractions ("-0.75" ... "+0.75", "+0" for risk-neutral).
    """
    fig = Figure(figsize=(5.2 * len(panels), 4.4))
    for i, (title, points) in enumerate(panels.items()):
        ax = fig.add_subplot(1, len(panels), i + 1)
        fixed = {k: v for k, v in points.items() if k not in (ADAPTIVE, CALIBRATED)}
        order = sorted(fixed, key=float)
        xy = np.array([fixed[k] for k in order])
        on_front = set(front(fixed))
        ax.plot(xy[:, 0], xy[:, 1], "-", color="#9e9e9e", lw=1, zorder=1)
        for k, (x, y) in zip(order, xy):
            r = float(k)
            color = CONTROLLER_COLORS["risk-averse" if r < 0 else "risk-seeking" if r > 0 else "risk-neutral"]
            ax.scatter([x], [y], s=36, color=color if k in on_front else "white", edgecolor=color, zorder=3,
                       label=None)
            ax.annotate(f"{r:+.2f}" if r else "0 (b)", (x, y), textcoords="offset points", xytext=(5, 4), fontsize=8)
        ax_, ay_ = points[ADAPTIVE]
        ax.scatter([ax_], [ay_], marker="*", s=180, color="#ff7f0e", edgecolor="black", zorder=4, label=ADAPTIVE)
        if CALIBRATED in points:
            cx, cy = points[CALIBRATED]
            ax.scatter([cx], [cy], marker="D", s=60, color="#2ca02c", edgecolor="black", zorder=4, label=CALIBRATED)
        ax.margins(x=0.12, y=0.08)        # room for the labels of the outermost points
        x0, x1 = ax.get_xlim()
        y0, y1 = ax.get_ylim()
        ax.fill_between([x0, ax_], y0, ay_, color="#ff7f0e", alpha=0.08, zorder=0,
                        label="would dominate adaptive-risk")
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_xlabel("interactive force while departing (N)")
        ax.set_ylabel("human effort while agreeing (N)")
        ax.set_title(title, fontsize=10)
        ax.scatter([], [], s=36, color="#555555", label="fixed risk on the front")
        ax.scatter([], [], s=36, color="white", edgecolor="#555555", label="fixed risk, dominated")
        ax.legend(fontsize=7, loc="lower right")
    fig.suptitle("adaptive-risk against fixed risks (fractions of the admissible bound)"
                 + (f"; mean over {people}" if people else ""), fontsize=10)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.13, top=0.86, wspace=0.28)
    return fig


def plans_figure(points: dict[str, tuple[float, float, float, float]], on_front, xlabel: str, ylabel: str,
                 title: str = "") -> Figure:
    """A study's plans on two costs, the front filled and joined in order of x, the dominated plans hollow.

    Parameters
    ----------
    points : dict
        label -> ``(x, x half-width, y, y half-width)``, display units; a NaN half-width draws no bar
        (``title`` says what the bars are).
    on_front : collection of str
        The labels on the front (:func:`assistlab.trials.analysis.pareto.front`: decided on paired data,
        not on these points' means).
    xlabel, ylabel, title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = Figure(figsize=(8.0, 5.6))
    ax = fig.add_subplot(1, 1, 1)
    on_front = [k for k in points if k in set(on_front)]
    line = sorted((points[k][0], points[k][2]) for k in on_front)
    ax.plot([p[0] for p in line], [p[1] for p in line], "-", color="#9e9e9e", lw=1, zorder=1)
    by_x = sorted(points, key=lambda k: points[k][0])
    for label, (x, hx, y, hy) in points.items():
        filled = label in on_front
        ax.errorbar([x], [y], xerr=None if hx != hx else [hx], yerr=None if hy != hy else [hy], fmt="o", ms=6,
                    color="#1f77b4", mfc="#1f77b4" if filled else "white", elinewidth=0.8, capsize=2, zorder=3)
        # neighbours in x take turns above and below, so that close plans' labels do not overlap
        above = by_x.index(label) % 2 == 0
        ax.annotate(label, (x, y), textcoords="offset points", xytext=(5, 5 if above else -11), fontsize=8)
    ax.scatter([], [], s=36, color="#1f77b4", label="on the front")
    ax.scatter([], [], s=36, color="white", edgecolor="#1f77b4", label="dominated")
    ax.margins(x=0.15, y=0.1)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title(title or "plans on two costs", fontsize=9)
    fig.subplots_adjust(left=0.1, right=0.97, bottom=0.1, top=0.92)
    return fig
