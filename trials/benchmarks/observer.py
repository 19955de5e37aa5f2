"""The intent observer and adaptive-risk: phase error by person, effort over arm stiffness, cost, Pareto.

On the built-in task model (the demo participant's, learned at the 12 s pace), seed 3:

* RMS phase error of ``phase = "hmm"`` under (c), with and without feed-forward, at 8, 12 and
  18 s and 12 s with a 1 s pause, for the people ``leader``, ``typical``, ``delayed`` and
  ``physiological``, the estimator reading the object less the assumed arm (``intent = "arm"``)
  and the person's intent from the measured force (``"observer"``, given the person's true
  delay and feed-forward share).  Target <= 0.10 s.
* (a)+ff and (c)+ff by phase at 12 s against the time-indexed plan, the ``typical`` person with an
  arm of 200-700 N/m (800 N/m with its 150 ms delay is an unstable loop).  Target within 5 %.
* The observer's stiffness 3 s into those trials against the person's own.  Target within 20 %.
* The observer's update and adaptive-risk's update, each per 10 ms update (target <= 0.1 ms
  together) and adaptive-risk's trial time against (c)'s (target <= 2x).
* adaptive-risk against the fixed risks {0, +-0.25, +-0.5, +-0.75} (fractions of the admissible bound,
  signed: negative risk-averse): the interactive force while the person departs (the ``disagreeing``
  segments, worn by the ``leader`` and ``typical``) and the human effort while they agree (as
  demonstrated), each the mean over the two people.  Target: no fixed risk better on both.
  adaptive-risk calibrated on each person's practice trials is a second point.
* The statistic's false-alarm rate on the people as demonstrated, with the model's alarm level
  and calibrated on two rounds of two practice trials (:mod:`assistlab.trials.practice`), and the
  share of a departing trial (the ``disagreeing`` segments) above it.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np

from assistlab.controllers import get as get_controller
from assistlab.models.intent_observer import IntentObserver, ObserverParams
from assistlab.models.plant import DT, discrete_model
from assistlab.trials.benchmarks import Row
from assistlab.trials.figures.output import save_png
from assistlab.trials.figures.pareto import CALIBRATED, pareto_figure
from assistlab.trials.humans import DISAGREEMENT, profile_params
from assistlab.trials.loop import run_trial
from assistlab.trials.practice import practice_calibration
from assistlab.trials.study.default_model import default_reference
from assistlab.trials.table import grid

#: the figure ``--figures DIR`` writes
PARETO_FIGURE = "adaptive-risk-pareto.png"
#: run() takes figures= (assistlab bench --figures DIR)
DRAWS = True
TITLE = "intent observer and adaptive-risk: phase error by person, effort over arm stiffness, cost, Pareto"
SEED = 3
PEOPLE = ("leader", "typical", "delayed", "physiological")
PAUSE = {"duration": 12.0, "segments": [{"kind": "pause", "t": 5.0, "duration": 1.0}]}
#: N/m; 800 N/m with the typical person's 150 ms delay is an unstable loop (the people's stability check refuses it)
STIFFNESSES = (200.0, 300.0, 500.0, 700.0)
RISKS = (-0.75, -0.5, -0.25, 0.0, 0.25, 0.5, 0.75)
#: the people whose false-alarm rate is measured (the scripted profiles but `disagreeing`, which departs on purpose)
ALARM_PEOPLE = ("leader", "typical", "delayed", "physiological", "optimal", "adaptive")
#: held-out seeds of the calibrated false-alarm rate (the practice runs on trials.practice.PRACTICE_SEED and up)
HELD_OUT = (3, 4, 5)
TARGET_PHASE, TARGET_NOMINAL, TARGET_STIFFNESS, TARGET_UPDATE_MS, TARGET_TRIAL = 0.10, 0.05, 0.20, 0.1, 2.0


def _phase_rms(log, end: float) -> float:
    err = log["phase"] - np.minimum(log["true_phase"], end)
    return float(np.sqrt(np.mean(err**2)))


def _observer_params(person: str, hp: dict) -> dict:
    """The person's true delay and feed-forward share, as the observer's parameters."""
    p = profile_params(person, **{k: v for k, v in hp.items() if k != "segments"})
    return {"person_delay": p.delay, "person_feedforward": p.feedforward}


def run(quick: bool = False, figures: Path | None = None) -> list[Row]:
    """The rows; with ``figures`` (a folder) also ``adaptive-risk-pareto.png`` of the Pareto measurement."""
    ref = default_reference()
    rows = _phase_errors(ref, quick)
    rows += _stiffness(ref, quick)
    rows += _costs(ref, quick)
    rows += pareto(ref, quick, figures)
    rows += false_alarms(ref, quick)
    return rows


def _phase_errors(ref, quick: bool) -> list[Row]:
    end = (ref.T - 1) * ref.dt
    scenarios = [("8 s", {"duration": 8.0}), ("12 s + pause", PAUSE)] if quick else \
        [("8 s", {"duration": 8.0}), ("12 s", {"duration": 12.0}), ("18 s", {"duration": 18.0}), ("12 s + pause", PAUSE)]
    people = ("typical",) if quick else PEOPLE
    err = {}
    for person in people:
        for label, hp in scenarios:
            for ff in (False, True):
                for intent in ("arm", "observer"):
                    params = {"phase": "hmm", "feedforward": ff, "intent": intent}
                    if intent == "observer":
                        params.update(_observer_params(person, hp))
                    res = run_trial("c", human=person, reference=ref, seed=SEED, human_params=hp,
                                    controller_params=params)
                    err[person, label, ff, intent] = _phase_rms(res.log, end)
    header = ["person", "feed-forward"] + [f"{s} arm / observer" for s, _ in scenarios]
    table = [[p, "yes" if ff else "no"] + [f"{err[p, s, ff, 'arm']:.3f} / {err[p, s, ff, 'observer']:.3f}"
                                           for s, _ in scenarios] for p in people for ff in (False, True)]
    print("RMS phase error (s), (c) by hmm, the assumed arm / the intent observer:")
    print(grid(header, table))
    out = []
    for p in people:
        worst_arm = max(v for k, v in err.items() if k[0] == p and k[3] == "arm")
        worst = max(v for k, v in err.items() if k[0] == p and k[3] == "observer")
        out.append(Row(f"RMS phase error, {p}, observer, worst (assumed arm: {worst_arm:.3f} s)", worst, "s",
                       f"<= {TARGET_PHASE:g} s", worst <= TARGET_PHASE))
    if "physiological" in people:
        # that arm's intrinsic and reflex impedance act without the voluntary delay the observer is given above:
        # the observer's one impedance with delay 0 instead (the arm's undelayed path)
        undelayed = []
        for _, hp in scenarios:
            for ff in (False, True):
                params = {"phase": "hmm", "feedforward": ff, "intent": "observer",
                          **_observer_params("physiological", hp), "person_delay": 0.0}
                res = run_trial("c", human="physiological", reference=ref, seed=SEED, human_params=hp,
                                controller_params=params)
                undelayed.append(_phase_rms(res.log, end))
        out.append(Row("RMS phase error, physiological, observer with delay 0 (its undelayed path), worst",
                       max(undelayed), "s", f"<= {TARGET_PHASE:g} s", max(undelayed) <= TARGET_PHASE))
    return out


def _stiffness(ref, quick: bool) -> list[Row]:
    stiff = (300.0, 700.0) if quick else STIFFNESSES
    out, table, k3 = [], [], []
    for c in ("a", "c"):
        for K in stiff:
            hp = {"stiffness": K}
            timed = run_trial(c, human="typical", reference=ref, seed=SEED, human_params=hp,
                              controller_params={"feedforward": True}).metrics["human_effort_mean"]
            rel = {}
            for intent in ("arm", "observer"):
                params = {"phase": "hmm", "feedforward": True, "intent": intent}
                if intent == "observer":
                    params.update(_observer_params("typical", hp))
                res = run_trial(c, human="typical", reference=ref, seed=SEED, human_params=hp, controller_params=params)
                rel[intent] = res.metrics["human_effort_mean"] / timed - 1.0
                if intent == "observer":
                    k3.append(res.log["impedance_est"][min(3000, len(res.log["t"]) - 1), 0] / K - 1.0)
            table.append([f"{c}+ff", f"{K:g}", f"{100 * rel['arm']:+.1f} %", f"{100 * rel['observer']:+.1f} %",
                          f"{100 * k3[-1]:+.0f} %"])
            out.append(Row(f"{c}+ff at 12 s, typical at {K:g} N/m, observer against time-indexed "
                           f"(assumed arm: {100 * rel['arm']:+.1f} %)", 100 * rel["observer"], "%",
                           f"within +-{100 * TARGET_NOMINAL:g} %", abs(rel["observer"]) <= TARGET_NOMINAL))
    print("effort by phase against the time-indexed plan at 12 s, the typical person (and the observer's K_h at 3 s):")
    print(grid(["plan", "K_h (N/m)", "assumed arm", "observer", "K_h at 3 s"], table))
    worst = max(abs(v) for v in k3)
    out.append(Row("observer's stiffness at 3 s against the person's, worst |relative error|", 100 * worst, "%",
                   f"<= {100 * TARGET_STIFFNESS:g} %", worst <= TARGET_STIFFNESS))
    return out


def _costs(ref, quick: bool) -> list[Row]:
    A, B = discrete_model()
    log = run_trial("c", human="typical", reference=ref, seed=SEED).log
    obs = IntentObserver(A, B, ObserverParams(delay=0.15))
    ticks = range(0, len(log["t"]), 10)
    args = [(*log["pos"][k], *log["vel"][k], *log["force_human"][k]) for k in ticks]
    t0 = time.perf_counter()
    for a in args:
        obs.update(*a)
    observer_ms = 1e3 * (time.perf_counter() - t0) / len(args)
    adaptive = get_controller("adaptive-risk").plan(A, B, DT, ref)
    fixed = get_controller("c").plan(A, B, DT, ref)
    n = 2 if quick else 5
    t_fixed, t_adaptive = [], []
    for i in range(n):
        for ctrl, acc in ((fixed, t_fixed), (adaptive, t_adaptive)):
            t0 = time.perf_counter()
            run_trial(ctrl, human="typical", reference=ref, seed=100 + i)
            acc.append(time.perf_counter() - t0)
    law = adaptive.loop_force()
    rows = [(k, *log["pos"][k], *log["vel"][k], *log["force_human"][k]) for k in ticks]
    t0 = time.perf_counter()
    for r in rows:
        law(*r)              # one call at each update tick runs the update
    adaptive_ms = 1e3 * (time.perf_counter() - t0) / len(rows)
    ratio = statistics.median(t_adaptive) / statistics.median(t_fixed)
    return [
        Row("intent observer update, mean", observer_ms, "ms"),
        Row("adaptive-risk update (statistic, theta, ten ticks' gains), mean", adaptive_ms, "ms"),
        Row("observer + adaptive-risk update", observer_ms + adaptive_ms, "ms", f"<= {TARGET_UPDATE_MS:g} ms",
            observer_ms + adaptive_ms <= TARGET_UPDATE_MS),
        Row("trial time, adaptive-risk / (c), plans reused, median", ratio, "x", f"<= {TARGET_TRIAL:g}x",
            ratio <= TARGET_TRIAL),
    ]


def pareto(ref, quick: bool = False, figures: Path | None = None) -> list[Row]:
    """adaptive-risk against the fixed risks, without and with feed-forward: the rows; with ``figures`` (a
    folder) also :data:`PARETO_FIGURE` drawn from the same run."""
    people = ("typical",) if quick else ("leader", "typical")
    risks = (-0.5, 0.0, 0.5) if quick else RISKS
    out, panels = [], {}
    for ff in (False, True):
        points, alarms = pareto_points(ref, ff, people, risks, practice=1 if quick else 2)
        panels["with feed-forward" if ff else "without feed-forward"] = points
        out += _pareto_rows(points, alarms, people, ff)
    if figures is not None:
        path = save_png(pareto_figure(panels, " and ".join(people)), Path(figures) / PARETO_FIGURE)
        print(f"wrote {path}")
    return out


def pareto_points(ref, ff: bool, people=("leader", "typical"), risks=RISKS, seed: int = SEED, practice: int = 2):
    """adaptive-risk and the fixed ``risks`` on the two costs a risk trades, mean over ``people``.

    Returns ``points`` ({label: (interactive force while departing N, human effort while
    agreeing N)}, labels ``"adaptive-risk"`` and the signed risks, ``"+0"`` risk-neutral) and
    ``alarms`` (per person: the share of the trial as demonstrated that adaptive-risk's statistic
    spends above its alarm level, i.e. its false-alarm rate there).  The calibrated point practises
    ``practice`` rounds of ``practice`` trials (2: the docs' numbers; 1 for ``--quick``).
    """
    A, B = discrete_model()
    plans = {"adaptive-risk": get_controller("adaptive-risk", feedforward=ff).plan(A, B, DT, ref)}
    for r in risks:
        name = "b" if r == 0 else ("c" if r < 0 else "d")
        plans[f"{r:+g}"] = get_controller(name, feedforward=ff, **({} if r == 0 else {"risk": abs(r)})).plan(A, B, DT, ref)
    # adaptive-risk calibrated on each person's own practice: one plan per person
    calibrated = [_calibrated_plan(ref, ff, p, practice) for p in people]
    points, alarms = {}, []
    for label, ctrl in list(plans.items()) + [(CALIBRATED, None)]:
        ctrls = calibrated if ctrl is None else [ctrl] * len(people)
        runs = [run_trial(c, human=p, reference=ref, seed=seed) for c, p in zip(ctrls, people)]
        agree = [r.metrics["human_effort_mean"] for r in runs]
        if label == "adaptive-risk":   # the person as demonstrated: where the statistic says "departing" is a false alarm
            alarms = [float(np.mean(r.log["disagreement"] > ctrl.alarm_level_)) for r in runs]
        depart = [run_trial(c, human=p, reference=ref, seed=seed, human_params={"segments": list(DISAGREEMENT)})
                  .metrics["interactive_force"] for c, p in zip(ctrls, people)]
        points[label] = (float(np.mean(depart)), float(np.mean(agree)))
    return points, alarms


#: calibrations made in this run, by (reference, feed-forward, person, practice): the Pareto and the false-alarm
#: parts calibrate the same people alike
_CALIBRATIONS: dict = {}


def _calibrated_plan(ref, ff: bool, person: str, practice: int = 2):
    """adaptive-risk planned with the person's calibration (``practice`` rounds of ``practice`` practice trials)."""
    key = (ref.sha256, ff, person, practice)
    if key not in _CALIBRATIONS:
        _CALIBRATIONS[key] = practice_calibration(person, ref, {"feedforward": ff}, trials=practice, rounds=practice)
    cal = _CALIBRATIONS[key]
    A, B = discrete_model()
    return get_controller("adaptive-risk", feedforward=ff, baseline=cal.baseline,
                          alarm_level=cal.alarm_level).plan(A, B, DT, ref)


def false_alarms(ref, quick: bool = False) -> list[Row]:
    """The statistic's share of time above its alarm level, the model's and the calibrated one (module docstring)."""
    people = ("typical",) if quick else ALARM_PEOPLE
    held_out = HELD_OUT[:1] if quick else HELD_OUT
    A, B = discrete_model()
    table, worst = [], {}
    settings = (False,) if quick else (False, True)
    for ff in settings:
        model_plan = get_controller("adaptive-risk", feedforward=ff).plan(A, B, DT, ref)
        for person in people:
            cells = []
            for ctrl in (model_plan, _calibrated_plan(ref, ff, person, 1 if quick else 2)):
                agree = [float(np.mean(run_trial(ctrl, human=person, reference=ref, seed=s).log["disagreement"]
                                       > ctrl.alarm_level_)) for s in held_out]
                depart = float(np.mean(run_trial(ctrl, human=person, reference=ref, seed=held_out[0],
                                                 human_params={"segments": list(DISAGREEMENT)}).log["disagreement"]
                                       > ctrl.alarm_level_))
                cells.append((float(np.mean(agree)), max(agree), depart))
            key = "with" if ff else "without"
            worst[key, "model"] = max(worst.get((key, "model"), 0.0), cells[0][1])
            worst[key, "calibrated"] = max(worst.get((key, "calibrated"), 0.0), cells[1][1])
            table.append([person, "yes" if ff else "no"] + [f"{100 * a:.1f} % / {100 * d:.1f} %" for a, _, d in cells])
    print(f"share of the trial above the alarm level, as demonstrated (mean over seeds {', '.join(map(str, held_out))}) "
          "/ departing (the disagreeing segments), model's alarm level and calibrated on two rounds of practice:")
    print(grid(["person", "feed-forward", "model's level", "calibrated"], table))
    return [Row(f"false-alarm rate {ff} feed-forward, {kind} alarm level, worst trial", 100 * worst[ff, kind], "%")
            for ff in ("without", "with")[:len(settings)] for kind in ("model", "calibrated")]


def _pareto_rows(points, alarms, people, ff: bool) -> list[Row]:
    table = [[k, f"{v[0]:.3f}", f"{v[1]:.3f}"] for k, v in points.items()]
    tag = "with feed-forward" if ff else "without feed-forward"
    print(f"{tag}: interactive force while departing (N) / human effort while agreeing (N), mean over "
          f"{', '.join(people)} (risk: signed fraction of the admissible bound, negative risk-averse):")
    print(grid(["plan", "interactive force, departing", "human effort, agreeing"], table))
    print(f"false alarms on the people as demonstrated ({tag}): " + ", ".join(
        f"{p} {100 * a:.1f} % of the time above the alarm level" for p, a in zip(people, alarms)))
    rows = [Row(f"adaptive-risk {tag}: false-alarm rate on the people as demonstrated, worst", 100 * max(alarms), "%")]
    for label in ("adaptive-risk", CALIBRATED):
        a = points[label]
        dominating = [k for k, v in points.items() if k not in ("adaptive-risk", CALIBRATED)
                      and v[0] <= a[0] and v[1] <= a[1] and (v[0] < a[0] or v[1] < a[1])]
        rows.append(Row(f"{label} {tag}: fixed risks that dominate it (interactive force departing, effort agreeing)",
                        len(dominating), "", "0", not dominating))
        rows += [Row(f"  dominated by {k}: {points[k][0]:.3f} N / {points[k][1]:.3f} N ({label} {a[0]:.3f} / "
                     f"{a[1]:.3f})", 0.0, "") for k in dominating]
    return rows
