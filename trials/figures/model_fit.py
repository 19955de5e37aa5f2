"""Figure of a task-model fit: demonstrations, mean and 2-sigma tube, variances over time."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure

from assistlab.trials.figures.output import save_png

_TUBE_SIGMAS = 2.0


def _ellipses(mean_xy: np.ndarray, cov_xy: np.ndarray, n_sigma: float, n_points: int = 24) -> np.ndarray:
    """Polygons (M, n_points, 2) of the n-sigma ellipses of 2-D Gaussians."""
    lam, vec = np.linalg.eigh(cov_xy)                       # (M, 2), (M, 2, 2)
    radii = n_sigma * np.sqrt(np.maximum(lam, 0.0))
    angle = np.linspace(0.0, 2.0 * np.pi, n_points, endpoint=False)
    circle = np.stack([np.cos(angle), np.sin(angle)], axis=1)  # (n_points, 2)
    return mean_xy[:, None, :] + np.einsum("mij,pj->mpi", vec * radii[:, None, :], circle)


def draw(demos, reference, *, title: str = "task model") -> Figure:
    """Build the figure (not saved).

    Parameters
    ----------
    demos : list of assistlab.models.demonstrations.Demonstration
    reference : assistlab.models.reference.Reference
    """
    fig = Figure(figsize=(12, 6.5), layout="constrained")
    grid = fig.add_gridspec(3, 2, width_ratios=(1.1, 1.0))
    plane = fig.add_subplot(grid[:, 0])
    step = max(1, reference.T // 300)
    polys = _ellipses(reference.mean[::step, :2], reference.cov[::step, :2, :2], _TUBE_SIGMAS)
    # one opaque colour: the union of the ellipses is the tube, without alpha build-up
    plane.add_collection(PolyCollection(polys, facecolors="#c6dbef", edgecolors="none", zorder=1,
                                        label=f"{_TUBE_SIGMAS:g}-sigma tube"))
    for i, demo in enumerate(demos):
        plane.plot(demo.pos[:, 0], demo.pos[:, 1], color="0.45", lw=0.7, zorder=2,
                   label="demonstrations" if i == 0 else None)
    plane.plot(reference.mean[:, 0], reference.mean[:, 1], color="#08519c", lw=1.8, zorder=3, label="GMR mean")
    plane.plot(*reference.mean[0, :2], "o", color="#08519c", zorder=4)
    plane.set_aspect("equal", adjustable="datalim")
    plane.autoscale_view()
    plane.set_xlabel("x (m)")
    plane.set_ylabel("y (m)")
    plane.set_title(title)
    plane.legend(loc="best", fontsize="small")

    t = reference.t
    panels = [
        ("position variance (m$^2$)", reference.cov[:, 0, 0], reference.cov[:, 1, 1]),
        ("velocity variance (m$^2$/s$^2$)", reference.cov[:, 2, 2], reference.cov[:, 3, 3]),
        ("force variance (N$^2$)", reference.force_cov[:, 0, 0], reference.force_cov[:, 1, 1]),
    ]
    for row, (label, vx, vy) in enumerate(panels):
        ax = fig.add_subplot(grid[row, 1])
        ax.semilogy(t, vx, label="x", color="#d95f02")
        ax.semilogy(t, vy, label="y", color="#1b9e77")
        ax.set_ylabel(label, fontsize="small")
        ax.grid(True, which="major", alpha=0.3)
        if row == 0:
            ax.legend(loc="best", fontsize="small")
        if row == len(panels) - 1:
            ax.set_xlabel("t (s)")
    return fig


#: resolution of the written figure, dots per inch
DPI = 110


def save(demos, reference, path, *, title: str = "task model") -> Path:
    """Draw and write the figure as PNG, atomically."""
    return save_png(draw(demos, reference, title=title), path, dpi=DPI)
