"""The study's per-process plans (trials/study/plans.py): planned once, used by run_trial as they are."""

import numpy as np
from bridge_helpers import leader_reference

from assistlab.trials.loop import run_trial
from assistlab.trials.study import plans


def test_a_cached_plan_is_planned_for_the_trial_and_not_planned_again():
    ref = leader_reference(5.0)
    key = ("leader-5s", 1, 1)
    ctrl = plans.planned_controller("b", {"wp": 2e-2}, ref, key)
    assert plans.planned_controller("b", {"wp": 2e-2}, ref, key) is ctrl
    assert plans.planned_controller("b", {"wp": 3e-2}, ref, key) is not ctrl
    assert "plan" not in vars(ctrl)          # the instance's own method: nothing patched on it
    K = ctrl.K_
    res = run_trial(ctrl, reference=ref, seed=1, time_limit=3.0)
    assert ctrl.K_ is K
    fresh = run_trial("b", reference=ref, seed=1, time_limit=3.0, controller_params={"wp": 2e-2})
    for k in fresh.log:
        np.testing.assert_array_equal(res.log[k], fresh.log[k], err_msg=k)


def test_phase_aware_plans_are_not_cached():
    ref = leader_reference(5.0)
    key = ("leader-5s", 2, 2)
    a = plans.planned_controller("b", {"phase": "path"}, ref, key)
    assert a.phase_force_ is not None
    assert plans.planned_controller("b", {"phase": "path"}, ref, key) is not a


def test_a_law_with_state_of_its_own_is_handed_out_as_a_copy_of_its_plan():
    """adaptive-risk keeps its statistic and theta between ticks: each caller gets its own copy of the one
    plan (two threads of a Dask worker never share a running law), and a copy's trial is the fresh plan's."""
    ref = leader_reference(5.0)
    key = ("leader-5s", 3, 3)
    a = plans.planned_controller("adaptive-risk", {}, ref, key)
    b = plans.planned_controller("adaptive-risk", {}, ref, key)
    assert a is not b and a.time_law() is None
    assert b.K_ is not a.K_ and np.array_equal(b.K_, a.K_)
    run_trial(a, reference=ref, seed=1, time_limit=2.0)                      # a runs: b is not touched
    res = run_trial(b, reference=ref, seed=1, time_limit=2.0)
    fresh = run_trial("adaptive-risk", reference=ref, seed=1, time_limit=2.0)
    for k in fresh.log:
        np.testing.assert_array_equal(res.log[k], fresh.log[k], err_msg=k)
