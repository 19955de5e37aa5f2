"""adaptive-risk calibrated inside a study: each scripted participant's own practice, before its trials.

A condition with ``calibrate = true`` gives each scripted participant the baseline and alarm
level of adaptive-risk's disagreement statistic that
:func:`assistlab.trials.practice.practice_calibration` finds for it (two rounds of two practice
trials, the participant as demonstrated, on its own task model, under the condition's plan;
docs/explanation/phase.md#calibrated-on-the-person).  It is made right after the participant's
acquisition, in the job that fitted its model (:func:`calibrate_participant`, before any of its
evaluation trials can start), and kept in ``participants/ID/calibration/KEY.json`` (``KEY``: a
digest of the plan's parameters; conditions that differ only in intent share one), which every
evaluation trial and resumed run reads.  A run stopped between the fit and the practice makes the
practice when it resumes, in the acquisition's job (:func:`calibrated` counts as part of being
acquired); a trial that still finds no file makes it itself.  The seeds are a pure function of the study
seed and the participant (:func:`~assistlab.trials.study.schedule.trial_seed`, stage
``"calibration"``), so the file is the same whichever process makes it.

The practice trials are not rows of ``trials.csv``: the file records their seeds, rounds and the
result.  An adaptive participant practises as its profile starts: its learning across the study's
trials is not applied to the practice, nor the practice to its learning.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from assistlab.models.basics.errors import InputError
from assistlab.models.basics.fileio import atomic_write_text
from assistlab.models.reference import Reference
from assistlab.trials.practice import practice_calibration
from assistlab.trials.study.schedule import trial_seed
from assistlab.trials.study.spec import Condition, Study

#: practice trials per round and rounds (trials.practice's defaults, measured in the docs)
TRIALS, ROUNDS = 2, 2


def calibration_path(out, pid: str, params: dict) -> Path:
    """``out/participants/PID/calibration/KEY.json`` of the plan ``params`` (adaptive-risk's, uncalibrated)."""
    key = hashlib.sha256(json.dumps(params, sort_keys=True, default=str).encode()).hexdigest()[:16]
    return Path(out) / "participants" / pid / "calibration" / f"{key}.json"


def participant_calibration(study: Study, index: int, cond: Condition, reference: Reference, out) -> dict:
    """``{"baseline": ..., "alarm_level": ...}`` of participant ``index`` under condition ``cond`` (module docstring).

    Read from its file when made already (checked against the plan and the task model it was made
    for), else made from the participant's practice and written atomically.
    """
    p = study.participants[index]
    params = cond.controller_params(p)
    path = calibration_path(out, p.id, params)
    seed = trial_seed(study.seed, index, "calibration", 0)
    # every calibrated condition with this plan, in file order: the same list whichever of them comes first
    sharing = [c.name for c in study.conditions if c.calibrate and c.controller_params(p) == params]
    if path.exists():
        try:
            made = json.loads(path.read_text())
            if made["params"] != json.loads(json.dumps(params, default=str)) or made["reference_sha256"] != \
                    reference.sha256 or made["seed"] != seed:
                raise ValueError("made for another plan, model or seed")
            return {"baseline": float(made["baseline"]), "alarm_level": float(made["alarm_level"])}
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise InputError(f"{path}: not this participant's calibration ({exc}); remove it to make it again") from None
    try:
        cal = practice_calibration(p.human, reference, params, human_params=dict(p.params), trials=TRIALS,
                                   rounds=ROUNDS, seed=seed, time_limit=study.time_limit)
    except InputError as exc:
        raise InputError(f"{study.source}: {', '.join(sharing)}: calibrating on participant {p.id}'s practice: "
                         f"{exc}") from None
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps({
        "participant": p.id, "conditions": sharing, "params": params, "reference_sha256": reference.sha256,
        "seed": seed, "rounds": ROUNDS, "trials": TRIALS,
        "practice_seeds": [seed + 100 * r + j for r in range(ROUNDS) for j in range(TRIALS)],
        "baseline": cal.baseline, "alarm_level": cal.alarm_level, "alarm": cal.alarm, "samples": cal.samples,
    }, indent=2, default=str) + "\n")
    return {"baseline": cal.baseline, "alarm_level": cal.alarm_level}


def calibrate_participant(study: Study, index: int, reference: Reference, out) -> None:
    """Make participant ``index``'s calibration of every calibrated condition (once per plan), if it is scripted."""
    if not study.participants[index].scripted:
        return
    for cond in study.conditions:
        if cond.calibrate:
            participant_calibration(study, index, cond, reference, out)


def calibrated(study: Study, index: int, out) -> bool:
    """Whether participant ``index`` has the file of every calibrated condition (True without one, or for an operator)."""
    p = study.participants[index]
    return not p.scripted or all(calibration_path(out, p.id, c.controller_params(p)).exists()
                                 for c in study.conditions if c.calibrate)
