"""A Reference's arrays are read-only: a plan taken as planned for "the same object" cannot go stale in place."""

import pickle

import numpy as np
import pytest
import reference_builders as refs

from assistlab import controllers
from assistlab.models.reference import Reference

ARRAYS = ("t", "mean", "cov", "force_mean", "force_cov", "dpos")


def _with_dpos(T=50):
    base = refs.reference(T, 2e-3, 3.0)
    return Reference(t=base.t, dt=base.dt, mean=base.mean, cov=base.cov, force_mean=base.force_mean,
                     force_cov=base.force_cov, dpos=base.mean[:, 2:].copy())


@pytest.mark.parametrize("key", ARRAYS)
def test_every_array_is_read_only(key):
    ref = _with_dpos()
    arr = getattr(ref, key)
    assert not arr.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        arr[0] = 1.0
    with pytest.raises(ValueError, match="read-only"):
        arr += 1.0


def test_the_callers_arrays_stay_writeable_and_by_phase_and_pickles_are_read_only_too():
    mean = np.zeros((20, 4))
    base = refs.reference(20, 2e-3, 3.0)
    ref = Reference(t=base.t, dt=base.dt, mean=mean, cov=base.cov, force_mean=base.force_mean, force_cov=base.force_cov,
                    by_phase=base)
    mean[0, 0] = 1.0                                   # the caller's own array is not frozen under it
    assert not ref.by_phase.mean.flags.writeable
    back = pickle.loads(pickle.dumps(ref))             # a study's worker gets its reference pickled
    np.testing.assert_array_equal(back.cov, ref.cov)
    assert not any(getattr(back, k).flags.writeable for k in ARRAYS[:5])
    assert not back.by_phase.cov.flags.writeable


def test_an_in_place_edit_cannot_slip_past_planned_for():
    A, B = refs.plant()
    ref = refs.random_reference(200, seed=1)
    ctrl = controllers.get("b").plan(A, B, refs.DT, ref)
    with pytest.raises(ValueError):
        ref.force_cov[:, 0, 0] *= 4.0
    assert ctrl.planned_for(A, B, refs.DT, ref)
    # an edited copy is a new Reference, and planned_for compares its arrays
    edited = ref.force_cov.copy()
    edited[:, 0, 0] *= 4.0
    other = Reference(t=ref.t, dt=ref.dt, mean=ref.mean, cov=ref.cov, force_mean=ref.force_mean, force_cov=edited)
    assert not ctrl.planned_for(A, B, refs.DT, other)
