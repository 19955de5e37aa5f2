"""The profiles: the old ones unchanged, the physiological ones in range, each kind of person by name."""

import numpy as np
import pytest

from assistlab.app.track import Track
from assistlab.trials.humans import PROFILES, ScriptedHuman, make_human
from assistlab.trials.humans.adaptive import AdaptiveHuman
from assistlab.trials.humans.game import OptimalHuman


def test_existing_profiles_keep_their_parameters():
    leader = PROFILES["leader"]
    assert (leader.stiffness, leader.damping, leader.delay, leader.feedforward) == (800.0, 150.0, 0.0, 0.8)
    assert (PROFILES["delayed"].stiffness, PROFILES["delayed"].damping, PROFILES["delayed"].delay) == (500.0, 200.0, 0.15)
    assert len(PROFILES["disagreeing"].segments) == 3


@pytest.mark.parametrize("name", ["typical", "adaptive", "optimal"])
def test_physiological_profiles_are_in_the_measured_ranges(name):
    p = PROFILES[name]
    assert 100 <= p.stiffness <= 600 and 5 <= p.damping <= 40 and 0.1 <= p.delay <= 0.2
    assert p.noise_gain > 0                      # signal-dependent noise


@pytest.mark.parametrize("name, kind", [("leader", ScriptedHuman), ("typical", ScriptedHuman),
                                        ("adaptive", AdaptiveHuman), ("optimal", OptimalHuman)])
def test_make_human_builds_each_kind(name, kind):
    person = make_human(name, Track(), 500, np.random.SeedSequence(0))
    assert type(person) is kind
    fx, fy = person.force(0, 0.0, 0.0, 0.0, 0.0)
    assert np.isfinite(fx) and np.isfinite(fy)
