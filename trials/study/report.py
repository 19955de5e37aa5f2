"""``assistlab report``: a study's results as tables and figures.

The table groups evaluation trials by controller and human profile and gives,
for each metric, the mean and the 95 % confidence interval of the mean
(Student's t with n - 1 degrees of freedom; no interval for n = 1).
"""

from __future__ import annotations

import io
import math
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy import stats

from assistlab.app.world import discrete_model
from assistlab.controllers.plugins import plan_paper_set
from assistlab.models.errors import InputError
from assistlab.models.fileio import atomic_write_text
from assistlab.models.reference import Reference
from assistlab.trials.figures import fig7
from assistlab.trials.figures.output import save_png
from assistlab.trials.study.results import read_rows
from assistlab.trials.table import grid

#: metric -> (column title, unit)
REPORT_METRICS = {
    "human_effort_mean": ("human effort", "N"),
    "robot_effort_mean": ("robot effort", "N"),
    "human_positive_work": ("human work", "J"),
    "interactive_force": ("interactive force", "N"),
    "human_dominance": ("human dominance", "-"),
    "rms_intent_error": ("error to intent", "mm"),
    "rms_lateral_error": ("error to track", "mm"),
    "completion_time": ("completion", "s"),
}
_SCALE = {"rms_lateral_error": 1e3, "rms_intent_error": 1e3}


def mean_ci(values) -> tuple[float, float, int]:
    """Mean, 95 % CI half-width (NaN when n < 2) and n of the finite ``values``."""
    v = np.asarray([x for x in values if x == x], dtype=float)
    n = len(v)
    if n == 0:
        return float("nan"), float("nan"), 0
    if n == 1:
        return float(v[0]), float("nan"), 1
    half = stats.t.ppf(0.975, n - 1) * v.std(ddof=1) / math.sqrt(n)
    return float(v.mean()), float(half), n


def summarise(rows: list[dict]) -> list[dict]:
    """One dict per (condition, controller, human profile) of evaluation trials, plus run 1.

    Conditions keep apart what shares a controller (another theta, the
    feed-forward option); the unassisted acquisition run 1 is the baseline.
    """
    groups = defaultdict(list)
    for r in rows:
        if r["phase"] == "evaluation":
            groups[(r["human"], r["condition"], r["controller"])].append(r)
        elif r["phase"] == "acquisition" and r["condition"] == "run1":
            groups[(r["human"], "unassisted (run 1)", "none")].append(r)
    out = []
    for (human, condition, controller), members in sorted(groups.items(), key=lambda kv: (kv[0][0], kv[0][2] != "none", kv[0][1])):
        entry = {"condition": condition, "controller": controller, "human": human, "n": len(members)}
        for key in REPORT_METRICS:
            m, h, _ = mean_ci(r[key] * _SCALE.get(key, 1.0) for r in members)
            entry[key] = m
            entry[key + "_ci95"] = h
        out.append(entry)
    return out


def _cell(m: float, h: float) -> str:
    if m != m:
        return "n/a"
    return f"{m:.4g}" if h != h else f"{m:.4g} ± {h:.2g}"


def tables(summary: list[dict]) -> tuple[str, str, str]:
    """(terminal text, CSV, Markdown) of the summary."""
    header = ["condition", "controller", "human", "n"] + [f"{t} ({u})" for t, u in REPORT_METRICS.values()]
    cells = [[s["condition"], s["controller"], s["human"], str(s["n"])] +
             [_cell(s[k], s[k + "_ci95"]) for k in REPORT_METRICS] for s in summary]
    text = grid(header, cells)
    csv_cols = ["condition", "controller", "human", "n"] + [c for k in REPORT_METRICS for c in (k, k + "_ci95")]
    buf = io.StringIO()
    buf.write(",".join(csv_cols) + "\n")
    for s in summary:
        buf.write(",".join("" if (isinstance(s[c], float) and s[c] != s[c]) else str(s[c]) for c in csv_cols) + "\n")
    md = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    md += ["| " + " | ".join(c) + " |" for c in cells]
    md.append("")
    md.append("Mean ± half-width of the 95 % confidence interval of the mean (Student's t). "
              "RMS errors in mm; definitions in docs/explanation/metrics.md.")
    return text, buf.getvalue(), "\n".join(md) + "\n"


def boxplots(rows: list[dict], path: Path) -> Path:
    """Box plots of each report metric by condition (evaluation trials and the unassisted run 1)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from assistlab.trials.figures.style import CONTROLLER_COLORS

    labels = []
    by = defaultdict(list)
    color = {}
    for r in rows:
        if r["phase"] == "evaluation":
            key = f"{r['condition']} ({r['controller']})"
            color[key] = r["controller"]
        elif r["phase"] == "acquisition" and r["condition"] == "run1":
            key = color.setdefault("unassisted", "unassisted")
        else:
            continue
        if key not in labels:
            labels.append(key)
        by[key].append(r)
    labels.sort(key=lambda k: (k != "unassisted", k))
    fig, axes = plt.subplots(1, len(REPORT_METRICS), figsize=(4 * len(REPORT_METRICS), 4), squeeze=False)
    for ax, (key, (title, unit)) in zip(axes[0], REPORT_METRICS.items()):
        data = [[r[key] * _SCALE.get(key, 1.0) for r in by[lab] if r[key] == r[key]] for lab in labels]
        bp = ax.boxplot(data, patch_artist=True, widths=0.6)
        for patch, lab in zip(bp["boxes"], labels):
            patch.set_facecolor(CONTROLLER_COLORS.get(color[lab], "#bbbbbb"))
            patch.set_alpha(0.75)
        for i, d in enumerate(data, start=1):
            ax.plot(np.full(len(d), i) + np.linspace(-0.08, 0.08, len(d)), d, "k.", ms=4, alpha=0.6)
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=30, ha="right")
        ax.set_title(f"{title} ({unit})")
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle("evaluation trials by condition")
    fig.tight_layout()
    save_png(fig, path, dpi=110)
    plt.close(fig)
    return path


def participant_fig7(out: Path, pid: str, path: Path, reference: Reference | None = None) -> Path | None:
    """The paper's Fig. 7 layout of the four controllers planned on participant ``pid``'s reference."""
    if reference is None:
        ref_path = out / "participants" / pid / "reference.npz"
        if not ref_path.exists():
            return None     # an operator participant without acquisition, or acquisition unfinished
        reference = Reference.load(ref_path)
    A, B = discrete_model(dt=reference.dt)
    planned = plan_paper_set(A, B, reference.dt, reference)
    # the sixth row (gains relative to (b)) shows the spread of (c) and (d) that (a)'s scale hides
    return fig7.save(reference, planned, path, relative=True,
                     title=f"participant {pid}: gains of (a)-(d) on the final task model")


def report(out, *, figures: bool = True, echo=print) -> dict:
    """Write ``report.csv``, ``report.md`` and the figures of the study in ``out``.

    Everything is read and checked (rows, participants' references) before
    anything is written.
    """
    out = Path(out)
    if not out.is_dir():
        raise InputError(f"{out}: no such folder")
    rows = read_rows(out / "trials.csv")
    if not rows:
        raise InputError(f"{out / 'trials.csv'}: no finished trials yet")
    references = {}
    if figures:
        for pid in sorted({r["participant"] for r in rows}):
            ref_path = out / "participants" / pid / "reference.npz"
            if ref_path.exists():
                references[pid] = Reference.load(ref_path)
            else:
                echo(f"note: no fig7-{pid}.png: {ref_path} does not exist (acquisition unfinished)")
    summary = summarise(rows)
    text, csv_text, md = tables(summary)
    atomic_write_text(out / "report.csv", csv_text)
    atomic_write_text(out / "report.md", md)
    echo(text)
    written = [out / "report.csv", out / "report.md"]
    if figures:
        written.append(boxplots(rows, out / "boxplots.png"))
        for pid, reference in references.items():
            written.append(participant_fig7(out, pid, out / f"fig7-{pid}.png", reference))
    return {"summary": summary, "written": written}
