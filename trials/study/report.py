"""``assistlab report``: a study's results as tables, tests of its hypotheses, and figures.

``report.md`` holds, in order:

1. the descriptive table: per condition (its name; with groups, also per group and
   condition) and the unassisted run 1, for each metric the mean over the ``n``
   participants of their means over repetitions and the 95 % confidence interval of it
   (Student's t over the participants, n - 1 degrees of freedom; no interval for n = 1);
2. the study's hypotheses (its ``[[hypotheses]]``, from ``manifest.json``), pooled: the
   verdict of each (supported, opposite, different but negligible, equivalent,
   inconclusive) by the rule of :mod:`assistlab.trials.analysis.hypothesis_tests`, with
   the tests, estimates, intervals, SESOI and the participants needed for 80 % power; with
   groups, each verdict per group (the robustness table);
3. per metric the mixed model (:mod:`assistlab.trials.analysis.mixed_model`) and, per
   intent, Friedman's test (all pairs in ``statistics.csv``);
4. the operator questionnaires, where there are any (``questionnaires.csv``);
5. with a ``[pareto]`` in the study file, its plans on the two costs, the front and each
   domination's paired differences (:mod:`assistlab.trials.analysis.pareto`; ``pareto.png``).

``hypotheses.csv`` and ``statistics.csv`` hold the numbers in SI units.  Figures
(:mod:`assistlab.trials.analysis.report_figures`): ``paired.png``, ``intervals.png``,
``hypotheses.png``, ``pareto.png`` (with a ``[pareto]``) and Fig. 7 per participant.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from assistlab.controllers.plugins import plan_paper_set
from assistlab.models.basics.errors import InputError
from assistlab.models.basics.fileio import atomic_write_text
from assistlab.models.plant import discrete_model
from assistlab.models.reference import Reference
from assistlab.trials.analysis import hypothesis_tests as ht
from assistlab.trials.analysis import pareto
from assistlab.trials.analysis import statistics as st
from assistlab.trials.analysis.hypotheses import AnalysisPlan, Pareto
from assistlab.trials.analysis.report_figures import condition_order, draw
from assistlab.trials.analysis.report_inference import (
    REPORT_METRICS,
    SCALE,
    csv_text,
    fit_models,
    hypotheses_csv,
    hypotheses_markdown,
    models_markdown,
)
from assistlab.trials.analysis.statistics import mean_ci
from assistlab.trials.figures import fig7
from assistlab.trials.figures.output import save_png
from assistlab.trials.figures.pareto import plans_figure
from assistlab.trials.study.questionnaires import HELPFULNESS, TLX, read_questionnaires
from assistlab.trials.study.results import read_rows
from assistlab.trials.study.spec import load_study
from assistlab.trials.table import grid

MANIFEST = "manifest.json"


#: the acquisition's unassisted run 1, the baseline row of the table
BASELINE = "unassisted (run 1)"
#: what a table's "m ± h" means (printed under the terminal table; report.md says it too)
PLUS_MINUS = ("m ± h: the mean over the n participants of each one's mean over repetitions, and the half-width "
              "of its 95 % confidence interval (Student's t over those n means, n - 1 degrees of freedom; no ± for "
              "n = 1); errors in mm")


def summarise(rows: list[dict]) -> list[dict]:
    """One dict per condition (its name) over every participant, the unassisted run 1 first; with two or more
    population groups, then per group and condition.

    Each participant counts once: ``n`` is the participants with the condition, each
    metric the mean of their means over repetitions with a Student's t interval over
    those means (a participant without a finite value of a metric, such as a completion
    time never reached, is left out of that metric); ``trials`` is the trials behind them.
    """
    evaluation = [r for r in rows if r["stage"] == "evaluation"]
    groups = sorted({r.get("group") or "" for r in evaluation})
    layers = [""] + (groups if len(groups) > 1 else [])
    order = [BASELINE] + [name for name, _ in condition_order(rows)]
    cells = defaultdict(lambda: defaultdict(list))       # (group, condition, controller) -> participant -> rows
    for r in rows:
        if r["stage"] == "evaluation":
            condition, controller = r["condition"], r["controller"]
        elif r["stage"] == "acquisition" and r["condition"] == "run1":
            condition, controller = BASELINE, "none"
        else:
            continue
        for g in {"", r.get("group") or ""} & set(layers):
            cells[(g, condition, controller)][r["participant"]].append(r)
    out = []
    for (group, condition, controller), people in sorted(
            cells.items(), key=lambda kv: (layers.index(kv[0][0]), order.index(kv[0][1]))):
        entry = {"condition": condition, "controller": controller, "group": group or "all", "n": len(people),
                 "trials": sum(len(v) for v in people.values())}
        for key in REPORT_METRICS:
            means = [np.mean(f) for f in ([r[key] for r in v if r[key] == r[key]] for v in people.values()) if f]
            m, h, _ = mean_ci(x * SCALE.get(key, 1.0) for x in means)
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
    ids = ["condition", "controller", "group", "n", "trials"]
    header = ids[:3] + ["n (participants)", "trials"] + [f"{t} ({u})" for t, u in REPORT_METRICS.values()]
    cells = [[s["condition"], s["controller"], s["group"], str(s["n"]), str(s["trials"])] +
             [_cell(s[k], s[k + "_ci95"]) for k in REPORT_METRICS] for s in summary]
    text = grid(header, cells) + "\n" + PLUS_MINUS
    csv_cols = ids + [c for k in REPORT_METRICS for c in (k, k + "_ci95")]
    csv = csv_text(csv_cols, [[s[c] for c in csv_cols] for s in summary])
    md = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    md += ["| " + " | ".join(c) + " |" for c in cells]
    md.append("")
    md.append(PLUS_MINUS[0].upper() + PLUS_MINUS[1:] + "; definitions in docs/explanation/metrics.md.")
    return text, csv, "\n".join(md) + "\n"


def read_plan(out: Path, study_file=None) -> tuple[AnalysisPlan, str, int]:
    """The analysis plan to test, where it comes from, and the study seed (0 when unknown).

    ``study_file`` (a study file) overrides the plan the study recorded in its manifest;
    a folder without a manifest, or made before plans were recorded, has none.
    """
    manifest = out / MANIFEST
    doc = {}
    if manifest.is_file():
        try:
            doc = json.loads(manifest.read_text("utf-8"))
        except (OSError, ValueError, UnicodeDecodeError) as exc:
            raise InputError(f"{manifest}: not a readable manifest ({exc})") from None
    seed = doc.get("seed", 0) if isinstance(doc.get("seed", 0), int) else 0
    if study_file is not None:
        return load_study(study_file).plan, f"{Path(study_file).name} (given to the report)", seed
    if "plan" in doc:
        return AnalysisPlan.from_json(doc["plan"], str(manifest)), "the study file (manifest.json)", seed
    return AnalysisPlan(), "", seed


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


def questionnaires_markdown(path: Path) -> str:
    """The operator questionnaires section: per condition the mean of each item over its blocks, and the raw TLX."""
    if not path.is_file():
        return ""
    rows = read_questionnaires(path)
    if not rows:
        return ""
    keys = [i.key for i in TLX] + [HELPFULNESS.key]
    by = defaultdict(lambda: defaultdict(list))
    tlx = defaultdict(lambda: defaultdict(list))
    for r in rows:
        by[r["condition"]][r["item"]].append(r["value"])
        if r["item"] in keys[:-1]:
            tlx[r["condition"]][(r["participant"], r["block"])].append(r["value"])
    md = ["", "## Operator questionnaires", "",
          "Mean over the condition's blocks (n blocks). Raw NASA-TLX: the unweighted mean of the six subscales "
          "(0-100; performance 0 = perfect); helpfulness 1-7 (assisted conditions). From questionnaires.csv.", "",
          "| condition | n | raw TLX | " + " | ".join(k.replace("_", " ") for k in keys) + " |",
          "|---|---|---|" + "---|" * len(keys)]
    for cond in sorted(by):
        scores = [np.mean(v) for v in tlx[cond].values() if len(v) == len(TLX)]
        cells = [f"{np.mean(by[cond][k]):.3g}" if by[cond][k] else "" for k in keys]
        raw = f"{np.mean(scores):.3g}" if scores else ""
        md.append(f"| {cond} | {len(tlx[cond]) or len(by[cond][keys[-1]])} | {raw} | " + " | ".join(cells) + " |")
    return "\n".join(md) + "\n"


def pareto_png(path: Path, spec: Pareto, pts: dict, on_front: list[str]) -> Path:
    """``pareto.png``: the plans of ``[pareto]`` on its two costs, in the report's display units.

    ``pts``: :func:`assistlab.trials.analysis.pareto.points`; ``on_front``: its front.  Returns the path written.
    """
    def label(axis):
        title, unit = REPORT_METRICS.get(axis.metric, (axis.metric.replace("_", " "), ""))
        return f"{title}{f' ({unit})' if unit else ''}, intent {axis.intent}"

    sx, sy = SCALE.get(spec.x.metric, 1.0), SCALE.get(spec.y.metric, 1.0)
    # the bars: the paired difference from the first plan, where the participants' own spread cancels
    xy = {k: (p.x * sx, p.x_paired * sx, p.y * sy, p.y_paired * sy) for k, p in pts.items()}
    ns = sorted({p.n for p in pts.values()})
    people = f"{ns[0]}" if len(ns) == 1 else f"{ns[0]}-{ns[-1]}"
    first = next(iter(pts), "")
    return save_png(plans_figure(xy, on_front, label(spec.x), label(spec.y),
                                 f"mean over {people} participants; bars: 95 % interval of the paired difference "
                                 f"from {first}"), path)


def fig7_participants(rows: list[dict]) -> list[str]:
    """Who gets a Fig. 7: every participant written out by id, and the first member of each population group."""
    first: dict = {}
    named = set()
    for r in rows:
        if r.get("group"):
            first[r["group"]] = min(first.get(r["group"], r["participant"]), r["participant"])
        else:
            named.add(r["participant"])
    return sorted(named | set(first.values()))


def report(out, *, figures: bool = True, echo=print, study_file=None) -> dict:
    """Write ``report.csv``, ``report.md``, ``hypotheses.csv``, ``statistics.csv`` and the figures of the study in ``out``.

    Everything is read and checked (rows, manifest, participants' references) before
    anything is written.  ``study_file``: test that file's hypotheses instead of the study's own.
    """
    out = Path(out)
    if not out.is_dir():
        raise InputError(f"{out}: no such folder")
    rows = read_rows(out / "trials.csv")
    if not rows:
        raise InputError(f"{out / 'trials.csv'}: no finished trials yet")
    plan, source, seed = read_plan(out, study_file)
    references = {}
    if figures:
        for pid in fig7_participants(rows):
            ref_path = out / "participants" / pid / "reference.npz"
            if ref_path.exists():
                references[pid] = Reference.load(ref_path)
            else:
                echo(f"note: no fig7-{pid}.png: {ref_path} does not exist (acquisition unfinished)")
    summary = summarise(rows)
    text, csv, md = tables(summary)
    order = condition_order(rows)
    metrics = list(dict.fromkeys([*REPORT_METRICS, *(h.metric for h in plan.hypotheses)]))
    models = fit_models(rows, metrics, [name for name, _ in order])
    tested = ht.test_plan(rows, plan, seed=seed, models=models)
    scripted = any(r["human"] != "operator" for r in rows if r["stage"] == "evaluation")
    intents: dict = {}
    for name, intent in order:
        intents.setdefault(intent, []).append(name)
    model_md, stats_csv = models_markdown(rows, models, intents)
    if not plan.hypotheses:
        hyp_md = ("\n## Hypotheses\n\nNone: the study file declares no [[hypotheses]]"
                  + ("" if source else " (or this folder's manifest predates them: `assistlab report DIR --study FILE` "
                     "tests a study file's)") + ".\n")
    else:
        hyp_md = hypotheses_markdown(tested, scripted, source)
    pareto_md, pts, doms = "", {}, []
    if plan.pareto is not None:
        pts = pareto.points(rows, plan.pareto)
        doms = pareto.dominations(rows, plan.pareto, pts)
        pareto_md = pareto.markdown(plan.pareto, pts, doms, SCALE, {k: unit for k, (_, unit) in REPORT_METRICS.items()},
                                    pareto.group_fronts(rows, plan.pareto))
    atomic_write_text(out / "report.csv", csv)
    atomic_write_text(out / "report.md", md + hyp_md + model_md + questionnaires_markdown(out / "questionnaires.csv")
                      + pareto_md)
    echo(text)
    for c in tested.of(ht.POOLED):
        echo(f"{c.hypothesis.name}: {c.verdict} ({c.reason})")
    written = [out / "report.csv", out / "report.md"]
    if plan.hypotheses:
        atomic_write_text(out / "hypotheses.csv", hypotheses_csv(tested))
        written.append(out / "hypotheses.csv")
    if stats_csv:
        atomic_write_text(out / "statistics.csv", stats_csv)
        written.append(out / "statistics.csv")
    if figures:
        sesoi = {m: st.sesoi(plan.sesoi_of(m), rows, m)[0] for m in REPORT_METRICS}
        written += draw(out, rows, tested, REPORT_METRICS, SCALE, sesoi)
        if pts:
            written.append(pareto_png(out / "pareto.png", plan.pareto, pts, pareto.front(pts, doms)))
        for pid, reference in references.items():
            written.append(participant_fig7(out, pid, out / f"fig7-{pid}.png", reference))
    return {"summary": summary, "written": written, "hypotheses": tested, "models": models}
