"""The layout of the paper's Fig. 7: gain schedules of (a)-(d) beside the variances they follow.

Rows (as in the paper): position gain, position variance, velocity gain,
velocity variance, force variance; columns: x and y.  ``relative=True`` adds
a row of position gains relative to (b).  Controllers are
overlaid with the paper's line styles ((a) dotted cyan, (b) dash-dotted red,
(c) dashed green, (d) solid blue); variances are black.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from assistlab.trials.figures.output import save_png
from assistlab.trials.figures.style import CONTROLLER_COLORS, CONTROLLER_STYLES

_LETTER = {"lqr": "a", "risk-neutral": "b", "risk-averse": "c", "risk-seeking": "d"}
#: (row label, kind, index per column)  kind: gain (K[:, i, j]) / cov / force
ROWS = (
    ("position gain (N/m)", "gain", ((0, 0), (1, 1))),
    ("position variance (m$^2$)", "cov", ((0, 0), (1, 1))),
    ("velocity gain (Ns/m)", "gain", ((0, 2), (1, 3))),
    ("velocity variance (m$^2$/s$^2$)", "cov", ((2, 2), (3, 3))),
    ("force variance (N$^2$)", "force", ((0, 0), (1, 1))),
)


def _label(name: str, ctrl) -> str:
    letter = _LETTER.get(name)
    theta = getattr(ctrl, "theta_", 0.0)
    head = f"({letter}) {name}" if letter else name
    return f"{head}, θ={theta:.3g}" if theta else head


def draw(reference, planned: Mapping[str, object], *, title: str | None = None, max_points: int = 4000,
         relative: bool = False) -> Figure:
    """Build the figure (not saved).

    Parameters
    ----------
    reference : assistlab.models.reference.Reference
        Gives the variances (rows 2, 4, 5) and the time axis.
    planned : mapping name -> planned Controller
        Controllers with ``K_`` (T-1, 2, 4); names from the registry select the
        paper's styles, others get matplotlib's defaults.
    title : str, optional
    max_points : int
        Curves are decimated to about this many points (plots only).
    relative : bool
        Beyond the paper: add a sixth row, each controller's position gain
        divided by that of (b) risk-neutral, where the risk-sensitive spread
        shows even when (a)'s larger gains set the scale of row 1.
    """
    rows = list(ROWS)
    base = planned.get("risk-neutral") if relative else None
    if base is not None:
        rows.append(("position gain / (b)", "ratio", ((0, 0), (1, 1))))
    fig = Figure(figsize=(11, 11 + 2 * (len(rows) - len(ROWS))), layout="constrained")
    axes = fig.subplots(len(rows), 2, sharex=True, squeeze=False)
    t = reference.t
    step = max(1, reference.T // max_points)
    for r, (label, kind, idx) in enumerate(rows):
        for col in range(2):
            ax = axes[r, col]
            i, j = idx[col]
            if kind == "ratio":
                Kb = np.asarray(base.K_)[:, i, j]
                ok = np.abs(Kb) > 1e-9 * np.abs(Kb).max()
                for name, ctrl in planned.items():
                    if name in ("lqr", "risk-neutral") or np.asarray(ctrl.K_).shape[0] != Kb.shape[0]:
                        continue
                    ratio = np.where(ok, np.asarray(ctrl.K_)[:, i, j] / np.where(ok, Kb, 1.0), np.nan)
                    ax.plot(t[:Kb.shape[0]:step], ratio[::step], CONTROLLER_STYLES.get(name, "-"),
                            color=CONTROLLER_COLORS.get(name), lw=1.4)
                ax.axhline(1.0, color=CONTROLLER_COLORS["risk-neutral"], ls="-.", lw=1.0)
            elif kind == "gain":
                for name, ctrl in planned.items():
                    K = np.asarray(ctrl.K_)
                    if K.shape[0] == 0:
                        continue
                    ax.plot(t[:K.shape[0]:step], K[::step, i, j], CONTROLLER_STYLES.get(name, "-"),
                            color=CONTROLLER_COLORS.get(name), lw=1.4, label=_label(name, ctrl))
            else:
                values = reference.cov[:, i, j] if kind == "cov" else reference.force_cov[:, i, j]
                ax.plot(t[::step], values[::step], color="black", lw=1.0)
            if col == 0:
                ax.set_ylabel(label)
            if r == 0:
                ax.set_title("x" if col == 0 else "y")
            ax.grid(True, alpha=0.3)
    for col in range(2):
        axes[-1, col].set_xlabel("t (s)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncol=min(4, len(handles)), frameon=False)
    if title:
        fig.suptitle(title)
    return fig


def save(reference, planned: Mapping[str, object], path, *, title: str | None = None,
         relative: bool = False) -> Path:
    """Draw and write the figure as PNG, atomically."""
    return save_png(draw(reference, planned, title=title, relative=relative), path)
