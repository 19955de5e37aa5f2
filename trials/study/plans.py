"""Plans and references shared by a study's trials within one worker process.

A study's assisted trials reuse a few task models and a few controllers per
participant; loading a reference (validation: an eigendecomposition per step)
and planning a controller (a Riccati pass) once per process rather than per
trial saves about a tenth of a study.  Worker functions also run with BLAS on
one thread (:func:`one_blas_thread`).
"""

from __future__ import annotations

import copy
import functools
import json
from pathlib import Path

from threadpoolctl import threadpool_limits

from assistlab import controllers
from assistlab.models.plant import discrete_model
from assistlab.models.reference import Reference

#: references loaded in this process: (path, mtime ns, size) -> Reference
_REFERENCES: dict = {}


def reference_key(path) -> tuple:
    """A reference file's version: (resolved path, mtime ns, size)."""
    path = Path(path)
    st = path.stat()
    return (str(path.resolve()), st.st_mtime_ns, st.st_size)


def load_reference(path) -> Reference:
    """``Reference.load``, once per file version in a process: a study's evaluation trials share a few
    references, and validating one (an eigendecomposition per step) cost ~0.1 s a trial, ~10 %
    of a study (assistlab bench --only study)."""
    key = reference_key(path)
    if key not in _REFERENCES:
        if len(_REFERENCES) >= 16:
            _REFERENCES.pop(next(iter(_REFERENCES)))
        _REFERENCES[key] = Reference.load(Path(path))
    return _REFERENCES[key]


def one_blas_thread(fn):
    """Run ``fn`` with BLAS on one thread (threadpoolctl; the setting is restored after).

    A trial's linear algebra is on 4x4 matrices (the plans' Riccati passes, the
    optimal-control person's best responses), where OpenBLAS's threads only
    cost: a 4x4 DARE took 11 ms with 2 threads against 1.7 ms with one, and in a
    study every core already runs a worker, whose BLAS threads then contend (an
    optimal-control person's trial: 2.2 CPU-s against 0.9 at load 6,
    2026-12-16).  Every function a worker runs is wrapped, so that local
    processes, forked or spawned, and Dask workers all get it.
    """
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with threadpool_limits(limits=1, user_api="blas"):
            return fn(*args, **kwargs)
    return wrapper


#: planned controllers in this process, least recently used first: (reference key, controller, its parameters
#: as JSON) -> Controller
_PLANS: dict = {}
#: plans kept: a participant's time-indexed conditions (10 in the built-in study) for the two participants a
#: worker may alternate between, with room to spare; a plan of a 15 s reference holds ~1-3 MB
PLAN_CACHE = 32


def planned_controller(name: str, params: dict, reference: Reference, reference_key):
    """The controller ``name`` with ``params`` planned on ``reference``, once per process and reference.

    A plan depends only on the controller, its parameters, the plant and the
    reference (the participant's task model), not on the trial: each of a
    participant's 36 assisted trials planned it again (~0.1 CPU-s, a tenth of
    a trial).  The cached instance is planned for the trial loop's plant and
    this reference (:meth:`~assistlab.controllers.base.Controller.planned_for`),
    so ``run_trial`` uses its plan as it is.  A phase-aware plan carries its
    phase estimator and is planned afresh for each trial; a law with state of
    its own between ticks (no :meth:`~assistlab.controllers.base.Controller.time_law`:
    adaptive-risk) is kept, and each caller gets a copy of it (~0.08 s against
    ~0.7 s for its plan), so that two trials in one process (a Dask worker's
    threads) never share a running law.
    """
    if name == "none":
        return name
    key = (reference_key, name, json.dumps(params, sort_keys=True, default=str))
    ctrl = _PLANS.pop(key, None)
    if ctrl is not None:
        _PLANS[key] = ctrl                  # now the most recently used
    else:
        A, B = discrete_model(dt=reference.dt)
        ctrl = controllers.get(name, **params).plan(A, B, reference.dt, reference)
        if ctrl.phase_force_ is not None:
            return ctrl
        if len(_PLANS) >= PLAN_CACHE:
            _PLANS.pop(next(iter(_PLANS)))
        _PLANS[key] = ctrl
    return ctrl if ctrl.time_law() is not None else copy.deepcopy(ctrl)
