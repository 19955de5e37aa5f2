"""ScriptedPeople: the batched scripted law equals each person's own ``force``, ticks shared or each its own.

The vector environment's episodes run at their own ticks and take a new person at an
autoreset (``replace``); the members not replaced must carry on as if nothing happened,
including when the new person's delay is longer than the ring held.
"""

from __future__ import annotations

import numpy as np

from assistlab.app.track import Track
from assistlab.trials.humans import make_human
from assistlab.trials.humans.batch import ScriptedPeople

N_STEPS = 400
TRACK = Track()


def person(seed, n_steps=N_STEPS, **overrides):
    return make_human("typical", TRACK, n_steps, seed, **overrides)


def states(rng, m):
    """Handle states near the track's start (m, m/s), (m, 4)."""
    return np.hstack([np.array(TRACK.start) + rng.normal(0, 0.01, (m, 2)), rng.normal(0, 0.05, (m, 2))])


def test_shared_tick_force_equals_each_persons_force():
    people = [person(s, delay=d) for s, d in [(1, 0.0), (2, 0.05), (3, 0.12)]]
    batch, rng = ScriptedPeople(people), np.random.default_rng(0)
    for k in range(N_STEPS + 1):
        xs = states(rng, 3)
        got = batch.force(k, xs)
        want = np.array([p.force(k, *x) for p, x in zip(people, xs.tolist())])
        np.testing.assert_array_equal(got, want)


def test_own_ticks_and_replacements_equal_each_persons_force():
    # three members at staggered ticks; members are replaced at their ends by people of other delays
    # (one longer than any before: the ring grows) and the others never notice
    delays = iter([0.0, 0.1, 0.01, 0.15, 0.0, 0.05, 0.12, 0.02, 0.2])
    seeds = iter(range(100, 200))
    ends = [150, 220, 90]
    people = [person(next(seeds), delay=next(delays)) for _ in range(3)]
    refs = list(people)                       # each member's own person, stepped with its own force
    k = np.array([0, 37, 5])
    batch, rng = ScriptedPeople(people), np.random.default_rng(1)
    for p, kk in zip(refs, k.tolist()):       # members that start later: their earlier ticks already seen
        for t in range(kk):
            p.force(t, *TRACK.start, 0.0, 0.0)
    # the batch's members at ticks 37 and 5 must have seen those ticks too
    for t in range(int(k.max())):
        seen = np.flatnonzero(k > t)
        if len(seen):
            batch.force_at(np.full(len(seen), t), np.tile([*TRACK.start, 0.0, 0.0], (len(seen), 1)), seen)
    replaced = 0
    for _ in range(900):
        members = np.arange(3)
        xs = states(rng, 3)
        got = batch.force_at(k, xs, members)
        want = np.array([p.force(int(kk), *x) for p, kk, x in zip(refs, k.tolist(), xs.tolist())])
        np.testing.assert_array_equal(got, want)
        k = k + 1
        done = np.flatnonzero(k >= np.array(ends))
        if len(done):
            # tables of other lengths too (a longer one than the slots hold: they widen)
            new = [person(next(seeds), N_STEPS + 60 * (replaced % 3), delay=next(delays, 0.0)) for _ in done]
            k[done] = 0
            batch.replace(done, new, k)
            for i, p in zip(done.tolist(), new):
                refs[i] = p
            replaced += len(done)
    assert replaced >= 6 and batch._ring.shape[0] > 1 + int(round(0.1 / 0.001))    # it grew past the first delays
    assert batch._width > N_STEPS                                                    # and the slots widened
