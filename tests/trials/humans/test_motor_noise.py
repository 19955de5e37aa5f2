"""The scripted person's motor noise: a unit-variance AR(1), against scipy.signal's filter and its own statistics."""

import math

import numpy as np
import pytest
from scipy.signal import lfilter

from assistlab.trials.humans.scripted import ar1


@pytest.mark.parametrize("a", [0.0, 0.5, 0.98, 0.9995])
def test_ar1_is_scipys_filter_bit_for_bit(a):
    rng = np.random.default_rng(7)
    white, y0 = rng.standard_normal((5000, 2)), rng.standard_normal((1, 2))
    expected = lfilter([math.sqrt(1.0 - a * a)], [1.0, -a], white, axis=0, zi=a * y0)[0]
    np.testing.assert_array_equal(ar1(white, a, y0[0]), expected)


def test_ar1_has_unit_variance_and_its_pole_as_lag_one_correlation():
    rng = np.random.default_rng(8)
    a = 0.9
    y = ar1(rng.standard_normal((200_000, 1)), a, rng.standard_normal(1))[:, 0]
    assert y.var() == pytest.approx(1.0, abs=0.03)            # sd of the estimate ~0.01 at this length and pole
    assert np.corrcoef(y[:-1], y[1:])[0, 1] == pytest.approx(a, abs=0.005)
