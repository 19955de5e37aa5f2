"""The trial-log schema (assistlab.trials.schema): packing and unpacking against explicit entries."""

import numpy as np

from assistlab.trials import schema


def test_gain_signals_hold_the_fig7_gains_first_then_the_cross_terms():
    """gain/pos = [K00, K11, K01, K10], gain/vel = [K02, K13, K03, K12] (u_r = -K (xi - mean), eq. 7)."""
    K = np.random.default_rng(1).normal(size=(5, 2, 4))
    pos = schema.SIGNALS["/signals/gain/pos"].take(K)
    vel = schema.SIGNALS["/signals/gain/vel"].take(K)
    np.testing.assert_array_equal(pos, np.stack([K[:, 0, 0], K[:, 1, 1], K[:, 0, 1], K[:, 1, 0]], axis=1))
    np.testing.assert_array_equal(vel, np.stack([K[:, 0, 2], K[:, 1, 3], K[:, 0, 3], K[:, 1, 2]], axis=1))


def test_unpack_inverts_take_for_every_trial_array():
    rng = np.random.default_rng(2)
    n = 7
    for key, array in schema.TRIAL_ARRAYS.items():
        signals = schema.signals_of(key)
        if key == "t":
            assert not signals   # from the ticks: t = k dt
            continue
        value = rng.normal(size=(n, *array.shape))
        values = {s.entity: s.take(value) for s in signals}
        assert all(v.shape == (n, len(s.names)) for s, v in zip(signals, values.values())), key
        back = schema.unpack(key, values, n)
        assert back.shape == value.shape and np.array_equal(back, value), key
        # one signal missing, or too short: not rebuilt
        first = signals[0].entity
        assert schema.unpack(key, {**values, first: values[first][:n - 1]}, n) is None
        assert schema.unpack(key, {e: v for e, v in values.items() if e != first}, n) is None


def test_held_repeats_the_last_planned_row():
    plan = np.arange(12.0).reshape(4, 3)
    np.testing.assert_array_equal(schema.held(plan, 2, 6), plan[[2, 3, 3, 3]])
    np.testing.assert_array_equal(schema.held(plan, 0, 3), plan[:3])


def test_buffer_columns_make_the_required_arrays():
    assert set(schema.BUFFER_ARRAYS) == set(schema.REQUIRED)
    cols = sorted(c for v in schema.BUFFER_ARRAYS.values()
                  for c in ([v] if isinstance(v, int) else range(v.start, v.stop)))
    assert cols == list(range(len(schema.LOG_COLUMNS)))
    assert schema.MEASURED == ("/signals/pos", "/signals/vel", "/signals/force/human", "/signals/force/robot")
