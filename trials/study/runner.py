"""The trial manager: runs a study's acquisition and evaluation, resumably, in parallel.

Per participant (paper Sec. IV and V.A):

1. acquisition run 1, unassisted, with the participant's profile -> model_1;
2. acquisition run 2, risk-neutral tracking model_1, while the human provokes
   disagreements (the profile with disagreement segments);
3. the final task model from both runs, saved with its reference;

then practice (optional) and evaluation trials, conditions x repetitions in the
study's order.  Every trial's folder holds ``trial.npz``, ``metrics.json`` and
``trial.rrd``; ``trials.csv`` gets one row per finished trial, appended and
fsynced.  Re-running the same command resumes: finished trials (those with a
row) are skipped, the rest rerun with the same seeds, so results equal an
uninterrupted run.
"""

from __future__ import annotations

import hashlib
import json
import platform
import shutil
import sys
import time
from dataclasses import asdict
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np

from assistlab.app.track import Track
from assistlab.controllers.phase_plan import make_estimator
from assistlab.models.basics.errors import InputError
from assistlab.models.basics.fileio import atomic_savez, atomic_write_text, ensure_writable_dir, load_npz
from assistlab.models.demonstrations import Demonstration
from assistlab.models.plant import DT
from assistlab.models.task_model import TaskModel, fit_task_model
from assistlab.trials.batch import run_trials
from assistlab.trials.humans import DISAGREEMENT, arm_params, intent_params, own_params, profile_params
from assistlab.trials.humans.adaptive import AdaptiveLearner
from assistlab.trials.loop import EXTRA_TIME, run_trial
from assistlab.trials.recording.layout import record_mode
from assistlab.trials.study import disk
from assistlab.trials.study.calibration import calibrate_participant, calibrated, participant_calibration
from assistlab.trials.study.plans import load_reference, one_blas_thread, planned_controller, reference_key
from assistlab.trials.study.progress import Progress
from assistlab.trials.study.results import PARAM_COLUMNS, ResultsFile
from assistlab.trials.study.schedule import TrialSpec, batches, condition_order, trial_seed
from assistlab.trials.study.spec import Condition, Study
from assistlab.trials.study.workers import StopRequest, WorkerPool, drain

MANIFEST = "manifest.json"
#: the profile whose person learns across a participant's trials, and the file its state is kept in
ADAPTIVE = "adaptive"
LEARNER = "learner.npz"
#: s of learner tables beyond the intended duration and EXTRA_TIME (intended pauses)
LEARNER_SPARE = 5.0
RESULTS = "trials.csv"
#: what a study (and its report and export) writes into its folder: ``--force`` removes these
OUTPUTS = (MANIFEST, RESULTS, "participants", "questionnaires.csv", "events.csv", "report.md", "report.csv",
           "statistics.csv", "paired.png", "intervals.png", "fig7*.png", "export")
_PACKAGES = ("assistlab", "numpy", "scipy", "pymunk", "hmmlearn", "control", "rerun-sdk", "pygame-ce",
             "matplotlib")


def participant_dir(out: Path, pid: str) -> Path:
    return out / "participants" / pid


def plan_acquisition(study: Study, index: int) -> list[TrialSpec]:
    """The two acquisition trials of participant ``index``."""
    p = study.participants[index]
    specs = []
    for run, (ctrl, human) in enumerate([("none", p.human), ("risk-neutral", p.human)]):
        specs.append(TrialSpec(
            stage="acquisition", participant=p.id, participant_index=index, human=human,
            condition=f"run{run + 1}", controller=ctrl, theta=0.0 if run else None, repetition=0,
            order=run, seed=trial_seed(study.seed, index, "acquisition", run),
            path=f"participants/{p.id}/acquisition/run{run + 1}", group=p.group))
    return specs


def plan_evaluation(study: Study, index: int) -> list[TrialSpec]:
    """Practice and evaluation trials of participant ``index``, in the order they run."""
    p = study.participants[index]
    seq = condition_order(len(study.conditions), study.repetitions, study.order, study.seed, index)
    specs = []
    for j in range(study.practice):
        c = study.conditions[seq[j % len(seq)][0]]
        specs.append(TrialSpec("practice", p.id, index, p.human, c.name, c.controller, c.theta, 0, j,
                               trial_seed(study.seed, index, "practice", j),
                               f"participants/{p.id}/practice/{j:03d}-{c.name}", p.group, c.intent))
    for j, (ci, rep) in enumerate(seq):
        c = study.conditions[ci]
        specs.append(TrialSpec("evaluation", p.id, index, p.human, c.name, c.controller, c.theta, rep, j,
                               trial_seed(study.seed, index, "evaluation", j),
                               f"participants/{p.id}/evaluation/{j:03d}-{c.name}-r{rep}", p.group, c.intent))
    return specs


def _condition(study: Study, spec: TrialSpec) -> Condition | None:
    """The condition of a practice or evaluation trial (None in acquisition)."""
    if spec.stage == "acquisition":
        return None
    return next((c for c in study.conditions if c.name == spec.condition), None)


def human_params(study: Study, spec: TrialSpec) -> dict:
    """The scripted person's parameters: acquisition run 2 disagrees; evaluation follows the intent.

    ``"as-demonstrated"``: the participant's own way (run 1's); ``"alternative"``: run 2's
    disagreement segments instead; ``"novel"``: the participant's own segments plus the
    condition's deviation, which no demonstration showed.
    """
    p = study.participants[spec.participant_index]
    params = dict(p.params)
    disagreement = [dict(s) for s in (p.disagreement if p.disagreement is not None else DISAGREEMENT)]
    cond = _condition(study, spec)
    intent = cond.intent if cond is not None else None
    if (spec.stage == "acquisition" and spec.order == 1) or intent == "alternative":
        params["segments"] = disagreement
    elif intent == "novel":
        own = profile_params(p.human, **params).segments
        params["segments"] = [dict(s) for s in own] + cond.deviation_segments()
    return params


def controller_params(study: Study, spec: TrialSpec) -> dict:
    """The plugin parameters of the trial's condition, the participant's own over them (none in acquisition)."""
    cond = _condition(study, spec)
    return cond.controller_params(study.participants[spec.participant_index]) if cond is not None else {}


def fresh_folder(out, spec: TrialSpec) -> Path:
    """The trial's folder, emptied: an unfinished earlier attempt starts afresh."""
    folder = Path(out) / spec.path
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    return folder


def trial_info(study: Study, spec: TrialSpec) -> dict:
    """The trial properties stored with its log and recording."""
    cond = _condition(study, spec)
    return {"study": study.name, "participant": spec.participant, "condition": spec.condition,
            "stage": spec.stage, "repetition": spec.repetition, "trial_index": spec.order,
            "intent": cond.intent if cond is not None else "acquisition"}


def trial_row(spec: TrialSpec, result) -> dict:
    """The ``trials.csv`` row of a finished trial."""
    row = {k: v for k, v in asdict(spec).items() if k != "participant_index"}
    row["theta"] = result.info["theta"]
    row.update(result.metrics)
    person = result.info.get("human_params") or {}
    row.update({c: person.get(c[len("param_"):]) for c in PARAM_COLUMNS})
    return row


def _trial_call(study: Study, spec: TrialSpec, out: str, reference_path: str | None, record: str | None):
    """A scripted trial made ready: its emptied folder, its :func:`~assistlab.trials.loop.run_trial`
    keyword arguments and its adaptive learner (None for any other person)."""
    folder = fresh_folder(out, spec)
    reference = load_reference(reference_path) if reference_path else None
    info = trial_info(study, spec)
    recorder = None
    if record:
        from assistlab.trials.recording.layout import app_id_for, recording_id_for
        from assistlab.trials.recording.writer import Recorder  # imports rerun: only when recording
        recorder = Recorder(folder / "trial.rrd", app_id=app_id_for(study.name),
                            recording_id=recording_id_for(study.name, spec.path), properties=info, mode=record)
    person, learner = spec.human, None
    if spec.human == ADAPTIVE and spec.stage != "acquisition":
        learner = _learner_before(study, spec, out)
        person = learner.person(np.random.SeedSequence(spec.seed), profile_params(spec.human, **human_params(study, spec)))
    ctrl = spec.controller
    params = controller_params(study, spec)
    cond = _condition(study, spec)
    if cond is not None and cond.calibrate and reference is not None:
        # the participant's own baseline and alarm level, from its practice (made once, then read from its file)
        params.update(participant_calibration(study, spec.participant_index, cond, reference, out))
    if reference is not None and spec.stage != "acquisition":
        ctrl = planned_controller(spec.controller, params, reference, reference_key(reference_path))
    call = {"controller": ctrl, "human": person, "reference": reference, "seed": spec.seed, "record": recorder,
            "controller_params": params,
            # the adaptive person was made with them already
            "human_params": human_params(study, spec) if learner is None else None,
            "time_limit": study.time_limit, "info": info}
    return folder, call, learner


def _finish(spec: TrialSpec, folder: Path, result, learner: AdaptiveLearner | None) -> dict:
    """Write a finished trial's folder; returns its ``trials.csv`` row."""
    result.save(folder)
    if learner is not None:   # before the row: a finished trial always leaves the state the next one starts from
        atomic_savez(folder / LEARNER, **learner.update(result.log).state())
    return trial_row(spec, result)


@one_blas_thread
def execute_trial(study: Study, spec: TrialSpec, out: str, reference_path: str | None, record: str | None) -> dict:
    """Run one scripted trial and write its folder; returns its ``trials.csv`` row.

    A top-level function of plain arguments, so that worker processes and Dask
    workers can run it; the folder is written before the row is returned.
    Assisted trials share their participant's plans (:func:`planned_controller`).
    """
    folder, call, learner = _trial_call(study, spec, out, reference_path, record)
    return _finish(spec, folder, run_trial(**call), learner)


@one_blas_thread
def execute_batch(study: Study, specs: list[TrialSpec], out: str, reference_paths: list[str | None],
                  record: str | None) -> list[dict]:
    """Scripted trials that do not depend on each other as one batch (:func:`~assistlab.trials.batch.run_trials`).

    ``reference_paths[i]`` is ``specs[i]``'s (its participant's task model).  Each trial's folder and
    row equal its own :func:`execute_trial`'s, bit for bit; the folders are written, in order, once
    the whole batch has run, and the rows returned in ``specs``' order.  An adaptive person's
    practice and evaluation trials depend on the one before: they are refused here
    (:func:`execute_chain` runs them).
    """
    if any(s.human == ADAPTIVE and s.stage != "acquisition" for s in specs):
        raise ValueError("an adaptive person's trials run one after another (execute_chain), not in a batch")
    if len(specs) == 1:
        return [execute_trial(study, specs[0], out, reference_paths[0], record)]
    made = [_trial_call(study, s, out, r, record) for s, r in zip(specs, reference_paths)]
    results = run_trials([call for _, call, _ in made])
    return [_finish(s, folder, result, learner) for s, (folder, _, learner), result in zip(specs, made, results)]


@one_blas_thread
def execute_chain(study: Study, specs: list[TrialSpec], out: str, reference_path: str | None, record: str | None) -> list[dict]:
    """:func:`execute_trial` on ``specs`` one after another (an adaptive participant's trials, in order)."""
    return [execute_trial(study, spec, out, reference_path, record) for spec in specs]


def _learner_before(study: Study, spec: TrialSpec, out: str) -> AdaptiveLearner:
    """The adaptive participant as it left the trial before ``spec`` (fresh before its first).

    The person learns across its practice and evaluation trials in their order
    (:mod:`assistlab.trials.humans.adaptive`); each trial folder keeps the
    learner's state after it in ``learner.npz``, so a resumed study goes on
    from the last finished trial.
    """
    p = study.participants[spec.participant_index]
    params = profile_params(p.human, **p.params)
    limit = study.time_limit if study.time_limit is not None else params.duration + EXTRA_TIME + LEARNER_SPARE
    # the participant's own learning parameters (Adaptation keys of its params), its arm and its intent
    learner = AdaptiveLearner(params, Track(), int(round(limit / DT)) + 1, own_params(p.human, **p.params), DT,
                              intent_params(p.human, **p.params), arm_params(p.human, **p.params))
    order = [s.path for s in plan_evaluation(study, spec.participant_index)]
    i = order.index(spec.path)
    if i:
        prev = Path(out) / order[i - 1] / LEARNER
        if not prev.is_file():
            raise InputError(f"{prev}: missing; an adaptive participant's trials run in order, "
                             "and this one needs the state the trial before it left")
        learner.set_state(load_npz(prev), str(prev))
    return learner


def _fit(study: Study, trial_dirs: list[Path], seed: int) -> TaskModel:
    demos = [Demonstration.from_trial_log(load_npz(d / "trial.npz"), source=str(d / "trial.npz"))
             for d in trial_dirs]
    return fit_task_model(demos, n_states=study.n_states, seed=seed)


@one_blas_thread
def acquire(study: Study, index: int, out: str, finished: set[str], record: bool, on_row=None,
            runner=None) -> list[dict]:
    """Acquisition of participant ``index``: two runs and the final model (paper Sec. IV).

    Trials already in ``finished`` are not rerun; their files are read back.
    Returns the rows of the trials it ran (``on_row`` gets each one at once).
    ``runner(spec, reference_path) -> row`` runs a trial: by default a scripted
    one (:func:`execute_trial`); operator participants pass the window's.
    """
    return acquire_group(study, [index], out, finished, record, on_row=on_row, runner=runner)


@one_blas_thread
def acquire_group(study: Study, indices: list[int], out: str, finished: set[str], record: bool, on_row=None,
                  runner=None, between=None) -> list[dict]:
    """:func:`acquire` for several participants, whose runs do not depend on each other's.

    Run 1 of every participant as one batch (:func:`execute_batch`), each one's model_1, run 2
    of every participant as one batch, each one's final model: each participant's files equal
    those of its own :func:`acquire`.  ``between()``, if given, is called after each run's rows
    have been handed to ``on_row`` (a stop request's checkpoint).  With a ``runner`` (operator
    participants) the trials run one by one.
    """
    out_p = Path(out)
    plans = [plan_acquisition(study, i) for i in indices]
    pdirs = [participant_dir(out_p, study.participants[i].id) for i in indices]
    model1_refs = [d / "model_1" / "reference.npz" for d in pdirs]
    rows, ran = [], [False] * len(indices)

    def run(stage):
        todo = [(j, plans[j][stage], None if stage == 0 else str(model1_refs[j])) for j in range(len(indices))
                if plans[j][stage].path not in finished]
        if not todo:
            return
        if runner:
            got = []
            for _, spec, ref in todo:
                got.append(runner(spec, ref))
                rows.append(got[-1])
                if on_row:
                    on_row(got[-1])
        else:
            got = execute_batch(study, [spec for _, spec, _ in todo], out, [ref for _, _, ref in todo], record)
            rows.extend(got)
            for row in got:
                if on_row:
                    on_row(row)
        for j, _, _ in todo:
            ran[j] = True
        if between:
            between()

    run(0)
    for (run1, run2), ref in zip(plans, model1_refs):
        if run2.path not in finished:
            model1 = _fit(study, [out_p / run1.path], seed=run1.seed % 2**32)
            model1.save(ref.parent / "model.npz")
            model1.reference().save(ref)
    run(1)
    for (run1, run2), pdir, ran_now in zip(plans, pdirs, ran):
        final_ref = pdir / "reference.npz"
        if not (final_ref.exists() and (pdir / "model.npz").exists() and not ran_now):
            model = _fit(study, [out_p / run1.path, out_p / run2.path], seed=run2.seed % 2**32)
            model.save(pdir / "model.npz")
            model.reference().save(final_ref)
    # the calibrated conditions' practice, on each final model, before any evaluation trial can start
    if any(c.calibrate for c in study.conditions):
        for i, pdir in zip(indices, pdirs):
            calibrate_participant(study, i, load_reference(pdir / "reference.npz"), out)
    return rows


def _versions() -> dict:
    out = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def acquisition_sha256(study: Study) -> str:
    """A hash of what the acquisition depends on: the seed, the participants, the states."""
    doc = {"seed": study.seed, "states": study.n_states,
           "participants": [[p.id, p.human, p.params, p.disagreement] for p in study.participants]}
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=list).encode()).hexdigest()


def _has_evaluation_rows(out: Path) -> bool:
    results = out / RESULTS
    return results.exists() and any(r["stage"] != "acquisition" for r in ResultsFile(results).rows())


def claim_output(out: Path, force: bool) -> bool:
    """Whether ``out`` is a study folder to resume; refuse any other non-empty folder unless ``force``.

    With ``force`` the study's own outputs (:data:`OUTPUTS`) are removed first, whatever
    study made them, and anything else in the folder is left alone; the study then starts
    afresh (returns False).
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: is a file, expected an output folder")
    if force:
        for path in sorted({p for pattern in OUTPUTS for p in out.glob(pattern)}):
            shutil.rmtree(path) if path.is_dir() else path.unlink()
        return False
    if (out / MANIFEST).exists():
        return True
    entries = sorted(p.name for p in out.iterdir()) if out.is_dir() else []
    if entries:
        more = f" and {len(entries) - 3} more" if len(entries) > 3 else ""
        raise InputError(f"{out}: not empty ({', '.join(entries[:3])}{more}) and not a study folder (no {MANIFEST}); "
                         "use another --out, or --force to replace what a study writes there")
    return False


def prepare_output(study: Study, out: Path, restart: bool) -> None:
    """Create ``out`` and its manifest; refuse a folder made from another study file.

    Two changes are let through without ``--restart``, each recorded in the manifest
    (``amended``): a study file whose acquisition (seed, participants, states) is
    unchanged, when no practice or evaluation trial has run yet, so that fixing a
    condition (say a theta past breakdown, found once the task model exists) keeps the
    acquisition; and a study file that changed only in the ``condition_params`` of
    participants with no practice or evaluation trial yet (a calibration added between
    two participants' sessions, :func:`_only_new_condition_params`).
    """
    manifest = out / MANIFEST
    if manifest.exists():
        try:
            old = json.loads(manifest.read_text())
        except (OSError, ValueError):
            raise InputError(f"{manifest}: unreadable manifest; use --restart to start over") from None
        if restart:
            for name in (RESULTS, MANIFEST):
                (out / name).unlink(missing_ok=True)
            shutil.rmtree(out / "participants", ignore_errors=True)
        elif old.get("study_sha256") != study.sha256:
            if not _only_new_condition_params(study, out, old):
                if old.get("acquisition_sha256") != acquisition_sha256(study) or _has_evaluation_rows(out):
                    raise InputError(f"{out}: made from a different study file (sha256 "
                                     f"{str(old.get('study_sha256', '?'))[:12]} != {study.sha256[:12]}); "
                                     "use --restart to start over")
                print(f"{out}: the study file changed after acquisition only; keeping the acquisition",
                      file=sys.stderr)
            _amend(manifest, old, study)
    elif out.exists() and (out / RESULTS).exists():
        raise InputError(f"{out}: holds a trials.csv but no manifest; use another --out (or --force)")
    ensure_writable_dir(out)
    if not manifest.exists():
        atomic_write_text(manifest, json.dumps({
            "study": study.name, "study_file": study.source, "study_sha256": study.sha256,
            "acquisition_sha256": acquisition_sha256(study),
            "seed": study.seed, "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "command": sys.argv, "versions": _versions(),
            "plan": study.plan.to_json(),
            "design_sha256": study.design_sha256,
            "participants": [{"id": p.id, "human": p.human, "index": i, "group": p.group, "seed": p.seed,
                              "params": p.params, "condition_params": p.condition_params,
                              "drawn": list(p.drawn), "redraws": p.redraws,
                              "acquisition_seeds": [s.seed for s in plan_acquisition(study, i)]}
                             for i, p in enumerate(study.participants)],
        }, indent=2) + "\n")


def _only_new_condition_params(study: Study, out: Path, old: dict) -> bool:
    """Accept a study file that changed only in the ``condition_params`` of participants with no practice or
    evaluation trial yet (a calibration added between two participants' sessions): the manifest records the
    change.  False where the rest of the file changed (or the manifest predates ``design_sha256``); an
    InputError where a participant whose trials have run would change."""
    if not old.get("design_sha256") or old["design_sha256"] != study.design_sha256:
        return False
    before = {p["id"]: p.get("condition_params", {}) for p in old.get("participants", [])}
    changed = [p.id for p in study.participants if before.get(p.id, {}) != p.condition_params]
    if not changed:          # a change in comments or layout only: the rules of any other change apply
        return False
    results = out / RESULTS
    started = {r["participant"] for r in ResultsFile(results).rows() if r["stage"] != "acquisition"} \
        if results.exists() else set()
    ran = [pid for pid in changed if pid in started]
    if ran:
        raise InputError(f"{out}: the study file changes the condition_params of {', '.join(ran)}, whose practice "
                         "or evaluation trials have run; put them back, or use --restart to start over")
    print(f"{out}: the study file changed in the condition_params of {', '.join(changed)} "
          "only, before their trials; keeping every trial", file=sys.stderr)
    return True


def _amend(manifest: Path, old: dict, study: Study) -> None:
    """The manifest ``old`` brought to the amended study file, the time of the amendment added."""
    old["study_sha256"] = study.sha256
    old["design_sha256"] = study.design_sha256
    old["plan"] = study.plan.to_json()
    by_id = {p.id: p for p in study.participants}
    for entry in old.get("participants", []):
        if entry["id"] in by_id:
            entry["condition_params"] = by_id[entry["id"]].condition_params
    old.setdefault("amended", []).append(time.strftime("%Y-%m-%dT%H:%M:%S%z"))
    atomic_write_text(manifest, json.dumps(old, indent=2) + "\n")


@one_blas_thread
def check_conditions(study: Study, index: int, out: Path) -> None:
    """Plan every condition on participant ``index``'s final model, before any evaluation trial.

    A theta past breakdown can only be found once the model exists: say which
    condition and participant, so that the study file can be fixed (the
    acquisition is kept, see :func:`prepare_output`).  Conditions that differ
    only in intent share a plan, planned once (:func:`planned_controller`); a
    condition by phase is checked without its tables (:func:`_check_phase_plan`).
    """
    pid = study.participants[index].id
    path = participant_dir(out, pid) / "reference.npz"
    reference = load_reference(path)
    for i, c in enumerate(study.conditions):
        params = c.controller_params(study.participants[index])
        try:
            if params.get("phase", "time") == "time":
                planned_controller(c.controller, params, reference, reference_key(path))
            else:
                _check_phase_plan(c.controller, params, reference, reference_key(path))
        except InputError as exc:
            own = " with its condition_params" if c.name in study.participants[index].condition_params else ""
            raise InputError(f"{study.source}: conditions[{i}] ({c.name}) on participant {pid}'s model{own}: {exc}; "
                             "fix the study file and run the same command (the acquisition is kept)") from None


def _check_phase_plan(name: str, params: dict, reference, key) -> None:
    """Check a plan by phase without its tables: what can refuse it, at a fraction of its cost.

    A phase-aware plan is its time-indexed plan (where a theta past breakdown is refused), then
    tables over rate and phase, which take no theta past breakdown (each rate falls back to its
    own bound, :func:`assistlab.controllers.phase_tables.rate_plan`), and its estimator.  The
    tables (~2 CPU-s a participant and condition) are built where the trial runs: built here as
    well, they were built twice whenever the evaluation ran in other processes than the check.
    """
    # the time-indexed condition's own parameters (its plan, and its cache entry, are that condition's)
    time_params = {k: v for k, v in params.items() if k not in ("phase", "intent", "person_delay", "person_feedforward")}
    planned_controller(name, time_params, reference, key)
    make_estimator(params["phase"], reference.for_phase())


def run_study(study: Study, out, *, workers: int = 1, scheduler: str | None = None, restart: bool = False,
              record="full", progress: bool = True, operator=None, batch: int = 1) -> dict:
    """Run (or resume) ``study`` into the folder ``out``.

    Scripted participants run first (in ``workers`` processes or on the Dask
    ``scheduler``), then operator participants, one trial after another at one
    window.  The window comes from ``operator``, a factory
    ``operator(study, out, record)`` of a context manager with
    ``run_participant(index, finished, take, left)``, such as
    :class:`assistlab.trials.operator.participant.OperatorSessions`: the study
    package imports no window code.  ``batch``: scripted trials that do not
    depend on each other (different participants' acquisition runs, the
    evaluation trials of people who do not learn) run up to this many at once
    in one process (:func:`execute_batch`); an adaptive person's trials stay in
    order, one by one, and operator participants are never batched.  ``record`` is ``"full"``, ``"decimated"`` or
    ``"none"`` (:data:`assistlab.trials.recording.layout.RECORD_MODES`; True and False
    stand for full and none); with ``progress`` the disk the trials still to run will
    take is printed before the first one.  Local workers are forked on Linux
    unless this process has imported rerun, else spawned (:func:`start_method`): a
    script that calls this with ``workers > 1`` needs the usual
    ``if __name__ == "__main__":`` guard.

    Returns
    -------
    dict
        ``ran`` (trials run now), ``skipped`` (already finished), ``total``.
    """
    out = Path(out)
    record = record_mode(record)
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise InputError(f"batch must be a positive integer, got {batch!r}")
    if any(not p.scripted for p in study.participants):
        if operator is None:
            raise InputError(f"study {study.name}: operator participants need a window (run it with `assistlab study`)")
        if any(not p.scripted and p.device is None for p in study.participants):   # (at a device: no window needed)
            getattr(operator, "check", lambda: None)()
    pool = WorkerPool(workers, scheduler)     # connect first: a bad address writes nothing
    try:
        prepare_output(study, out, restart)
    except BaseException:
        pool.close()
        raise
    results = ResultsFile(out / RESULTS)
    finished = results.finished_paths()
    indices = range(len(study.participants))
    acq = [s for i in indices for s in plan_acquisition(study, i)]
    ev = [s for i in indices for s in plan_evaluation(study, i)]
    total = len(acq) + len(ev)
    skipped = sum(s.path in finished for s in acq + ev)
    if progress and skipped < total:
        print(disk.estimate(study, [s for s in acq + ev if s.path not in finished], human_params).line(record),
              flush=True)
    bar = Progress(total, label=f"study {study.name}", enabled=progress)
    bar.update(skipped)
    ran = 0

    def take(row):
        nonlocal ran
        results.append(row)
        ran += 1
        bar.update(skipped + ran)

    def take_rows(rows):
        for row in rows:
            take(row)

    scripted = [i for i in indices if study.participants[i].scripted]
    operators = [i for i in indices if not study.participants[i].scripted]
    interrupted = False
    try:
        with StopRequest() as stop:
            todo = [i for i in scripted if not _acquired(out, study, i, finished)]
            checked = set()
            if pool.parallel:
                index_of = {study.participants[i].id: i for i in todo}

                def acquired(rows):
                    # check a participant's conditions here while the workers acquire the others: the
                    # checks (a risk bound each, some 3 CPU-s) ran one after another with the workers idle
                    take_rows(rows)
                    for pid in dict.fromkeys(r["participant"] for r in rows):
                        check_conditions(study, index_of[pid], out)
                        checked.add(index_of[pid])

                drain(pool, [pool.submit(acquire_group, study, group, str(out), finished, record)
                             for group in batches(todo, batch, pool.size)], acquired, stop)
            else:
                for group in batches(todo, batch):
                    acquire_group(study, group, str(out), finished, record, on_row=take, between=stop.checkpoint)
            for i in scripted:
                if i not in checked:
                    check_conditions(study, i, out)
            if pool.forks:
                # evaluation workers forked now inherit what the checks computed (the references,
                # the risk bounds of assistlab.controllers.plugins): each would compute them again
                pool.close()
                pool = WorkerPool(workers, scheduler)
            refs = {i: str(participant_dir(out, study.participants[i].id) / "reference.npz") for i in scripted}
            pending = [s for s in ev if s.path not in finished and s.participant_index in refs]
            independent = [s for s in pending if s.human != ADAPTIVE]
            if pool.parallel:
                # an adaptive participant's trials are one job, in order; everyone else's trials run side by
                # side.  The long jobs go first (longest processing time first): single trials then fill the
                # workers up to the end, where a chain submitted last left one worker alone for its length
                chains = {}
                for s in pending:
                    if s.human == ADAPTIVE:
                        chains.setdefault(s.participant_index, []).append(s)
                jobs = [pool.submit(execute_chain, study, specs, str(out), refs[i], record) for i, specs in chains.items()]
                jobs += [pool.submit(execute_batch, study, group, str(out), [refs[s.participant_index] for s in group],
                                     record) for group in batches(independent, batch, pool.size)]
                drain(pool, jobs, take_rows, stop)
            else:
                for group in batches(independent, batch):
                    take_rows(execute_batch(study, group, str(out), [refs[s.participant_index] for s in group], record))
                    stop.checkpoint()
                for s in pending:
                    if s.human == ADAPTIVE:
                        take(execute_trial(study, s, str(out), refs[s.participant_index], record))
                        stop.checkpoint()
            if operators:
                left = total - skipped - ran
                with operator(study, out, record) as session:
                    for i in operators:
                        session.run_participant(i, finished, take, left)
    except KeyboardInterrupt:
        interrupted = True
        print(f"\n{skipped + ran} of {total} trials finished and kept; "
              "run the same command again to resume", file=sys.stderr)
        raise
    finally:
        pool.close(cancel=interrupted)
    return {"ran": ran, "skipped": skipped, "total": total}


def _acquired(out: Path, study: Study, index: int, finished: set[str]) -> bool:
    """Whether participant ``index``'s acquisition is done: both runs, its model and its calibrations (if any)."""
    pdir = participant_dir(out, study.participants[index].id)
    return (all(s.path in finished for s in plan_acquisition(study, index))
            and (pdir / "model.npz").exists() and (pdir / "reference.npz").exists()
            and calibrated(study, index, out))
