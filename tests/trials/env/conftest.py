"""Fixtures of the Gymnasium environment tests: a small task model along the track."""

from __future__ import annotations

import numpy as np
import pytest
import reference_builders as refs

from assistlab.app.track import Track


@pytest.fixture(scope="session")
def track_reference():
    """A Reference along the track's nominal 12 s minimum-jerk trajectory, 13 s long.

    Position std 2-5 mm and force std 3-13 N, both peaking in the bowl (t = 6 s):
    the plugins plan non-trivial, time-varying gains on it.
    """
    T = 13000
    t = np.arange(T) * refs.DT
    pos, vel, _ = Track().nominal_trajectory(t)
    peak = refs.bump(t, 6.0, 1.5)
    return refs.reference(T, 2e-3 + 3e-3 * peak, 3.0 + 10.0 * peak, mean=np.hstack([pos, vel]))
