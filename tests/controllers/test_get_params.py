"""Controller.get_params reads every __init__ argument from the attribute of the same name, or says which is missing."""

import inspect

import numpy as np
import pytest
import reference_builders as refs

from assistlab import controllers
from assistlab.controllers.base import Controller

A, B = refs.plant()
DT = refs.DT


def _init_names(cls) -> list[str]:
    return [p.name for p in inspect.signature(cls.__init__).parameters.values()
            if p.name != "self" and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]


@pytest.mark.parametrize("name", controllers.available())
def test_every_registered_plugin_stores_its_arguments_under_their_names(name):
    ctrl = controllers.get(name)
    params = ctrl.get_params()
    assert list(params) == _init_names(type(ctrl))
    for key, value in params.items():
        assert value is getattr(ctrl, key)


@pytest.mark.parametrize("key, value", [("arm_stiffness", 650.0), ("arm_damping", 12.0), ("wp", 2e4)])
def test_a_changed_parameter_makes_the_plan_stale(key, value):
    ref = refs.random_reference(300, seed=2)
    ctrl = controllers.get("b").plan(A, B, DT, ref)
    assert ctrl.planned_for(A, B, DT, ref)
    setattr(ctrl, key, value)
    assert not ctrl.planned_for(A, B, DT, ref)


class Renamed(Controller):
    """Stores its argument ``gain`` as ``_gain``: get_params cannot see a change of it."""

    name = "renamed"

    def __init__(self, gain=7.0):
        self._gain = gain

    def plan(self, A, B, dt, reference):
        K = np.zeros((reference.T - 1, 2, 4))
        K[:, 0, 0] = K[:, 1, 1] = self._gain
        self._set_schedule(K, reference.mean, 0.0)
        self._planned_on(A, B, dt, reference)
        return self


def test_an_argument_stored_under_another_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match=r"renamed.*Renamed.*'gain'"):
        Renamed().get_params()
    with pytest.raises(AttributeError, match="gain"):
        Renamed().plan(A, B, DT, refs.reference(10, 1e-3, 1.0))
