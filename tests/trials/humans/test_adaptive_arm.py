"""The adaptive person learns the muscles' own stiffness: undelayed, on the physiological arm."""

import numpy as np
import pytest

from assistlab.app.track import Track
from assistlab.models.basics.errors import InputError
from assistlab.models.plant import DT
from assistlab.trials.humans import arm_params, make_human, own_params, profile_params
from assistlab.trials.humans.adaptive import Adaptation, AdaptiveLearner, learned_arms
from assistlab.trials.humans.physiological import arm_loops
from assistlab.trials.humans.stability import assisted_radius, is_stable, ticks

TRACK = Track()
N = 1500


def arm_law(person, states: np.ndarray) -> np.ndarray:
    """The physiological arm's force over a whole trial at once (module docstring of
    ``assistlab.trials.humans.physiological``), in NumPy over the ticks: a second implementation of
    ``force``, which steps one tick at a time in plain floats.  ``states (n, 4)``; returns (n, 2), N.

    For the adaptive person the intrinsic stiffness is ``K_i[k] + kappa |eps|~[k]``, the low-pass of
    ``|e + delta de|`` of the error the voluntary loop saw (``adaptive.AdaptiveHuman``)."""
    arm, p = person.arm, person.params
    n = len(states)
    T = person.tables[np.minimum(np.arange(n), len(person.tables) - 1)]
    e = T[:, 0:4] - states                                     # (e_x, e_y, de_x, de_y)[k]

    def delayed(d):                                            # e[k - d], zero before the loop has seen any
        out = np.zeros_like(e)
        out[d:] = e[:n - d]
        return out

    er, ev = delayed(person.reflex_steps), delayed(person.delay_steps)
    if hasattr(person, "stiffness"):                           # the adaptive person's learned intrinsic gains
        ad = person.adaptation
        K = person.stiffness[:n]
        B = arm.intrinsic_damping * np.sqrt(K / max(arm.intrinsic_stiffness, 1e-12))
        a = np.exp(-DT / ad.within_tau)
        seen = np.abs(ev[:, 2:4] * ad.delta + ev[:, 0:2])
        lp = np.zeros((n, 2))                                  # |eps|~ before tick k's update
        for k in range(1, n):
            lp[k] = lp[k - 1] * a + seen[k - 1] * (1.0 - a)
        K = K + lp * ad.kappa
    else:
        K, B = arm.intrinsic_stiffness, arm.intrinsic_damping
    uv = (T[:, 4:6] + p.stiffness * ev[:, 0:2]) + p.damping * ev[:, 2:4]           # voluntary
    u = ((K * e[:, 0:2] + arm.reflex_stiffness * er[:, 0:2])
         + (B * e[:, 2:4] + arm.reflex_damping * er[:, 2:4])) + uv                  # intrinsic + reflex + voluntary
    return u + T[:, 6:8] * (p.noise_floor + p.noise_gain * np.abs(uv))               # + n (sigma_0 + c |u_v|)


@pytest.mark.parametrize("profile", ["physiological", "adaptive"])
def test_the_float_law_is_the_arm_equations_over_the_trial_bit_for_bit(profile):
    """``force`` (one tick at a time, plain floats) against the equations over the whole trial in NumPy."""
    a, b = (make_human(profile, TRACK, N, np.random.SeedSequence(3), path_sd=0.003) for _ in range(2))
    states = np.random.default_rng(0).normal(0.0, 0.01, (N - 1, 4)) + [0.05, 0.1, 0.0, 0.0]
    one = np.array([a.force(k, *s) for k, s in enumerate(states)])
    assert a.reflex_steps > 0 and a.delay_steps > a.reflex_steps
    np.testing.assert_array_equal(one, arm_law(b, states))


def test_an_adaptive_persons_within_trial_stiffening_is_in_both_laws():
    """With a strong within-trial stiffening (kappa) both implementations still agree bit for bit, and
    the stiffening moves the force (so the equality above is not that of a term that stays zero)."""
    def person(kappa):
        return make_human("adaptive", TRACK, N, np.random.SeedSequence(3), kappa=kappa)

    states = np.random.default_rng(1).normal(0.0, 0.01, (N - 1, 4)) + [0.05, 0.1, 0.0, 0.0]
    strong, none = (np.array([p.force(k, *s) for k, s in enumerate(states)]) for p in (person(4000.0), person(0.0)))
    np.testing.assert_array_equal(strong, arm_law(person(4000.0), states))
    assert np.abs(strong - none).max() > 0.1         # N


def test_the_learned_stiffness_acts_in_the_same_tick():
    """A position error moved at tick k moves that tick's force by the learned K_i[k] (kappa = 0; the
    reflex and voluntary loops see it only after their delays)."""
    body, arm = profile_params("adaptive"), arm_params("adaptive")
    learner = AdaptiveLearner(body, TRACK, N, Adaptation(kappa=0.0), arm=arm)
    learner.stiffness_ = np.column_stack([np.linspace(150.0, 550.0, N), np.full(N, 420.0)])
    k, d = 700, 1e-4
    for axis in (0, 1):
        person = learner.person(np.random.SeedSequence(1))
        state = [0.06, 0.12, 0.01, -0.02]
        for j in range(k):                       # the same history up to tick k
            person.force(j, *state)
        f0 = np.array(person.force(k, *state))
        state[axis] += d
        f1 = np.array(person.force(k, *state))
        # e = p_d - x: moving x by +d moves the force by -K_i[k] d on that axis, nothing on the other
        expected = np.zeros(2)
        expected[axis] = -learner.stiffness_[k, axis] * d
        np.testing.assert_allclose(f1 - f0, expected, rtol=1e-9, atol=1e-12)


def test_co_contraction_stabilises_the_arm_and_would_destabilise_a_delayed_impedance():
    """Under a power assist alpha = 1: the arm at its highest learned intrinsic stiffness (600 N/m) is
    stable, and more stable than at its lowest; the same 600 N/m inside typical's 150 ms delayed
    impedance is unstable (its limit 0.46, against 2.40 at 300 N/m)."""
    body = profile_params("adaptive")
    lowest, _, highest = learned_arms(arm_params("adaptive"), own_params("adaptive"))
    assert highest.intrinsic_stiffness == 600.0 and lowest.intrinsic_stiffness == 100.0
    r_high, r_low = (assisted_radius(arm_loops(body, a), 1.0) for a in (highest, lowest))
    assert is_stable(r_high) and is_stable(r_low) and r_high < r_low
    typical = profile_params("typical")
    delayed_600 = ((600.0, typical.damping * np.sqrt(2.0), ticks(typical.delay)),)
    assert not is_stable(assisted_radius(delayed_600, 1.0))


def test_a_learned_stiffness_range_with_an_unstable_loop_is_refused():
    """The check runs at the lowest, initial and highest stiffness the person may learn."""
    with pytest.raises(InputError, match="unstable loop.*stiffness_min=1"):
        profile_params("adaptive", stiffness=700.0, stiffness_min=1.0, intrinsic_stiffness=1.0,
                       reflex_stiffness=0.0)
