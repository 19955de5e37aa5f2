"""Trial schedules: conditions x repetitions in a seeded, counterbalanced order.

Orders
------
``sequential``
    The conditions in file order, once per repetition.
``random``
    A fresh permutation per repetition block, drawn from the study seed and
    the participant's index.
``latin-square``
    A balanced Latin square (Williams design): every condition precedes every
    other equally often across participants, so first-order carry-over effects
    cancel.  For an odd number of conditions the square and its mirror image
    are both used (2n rows).  Participant ``i`` in repetition block ``r`` takes
    row ``(i + r) mod rows``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: the study stages (and the evaluation order's draw) as numbers of the seed sequence
STAGE_CODES = {"acquisition": 0, "practice": 1, "evaluation": 2, "order": 3, "calibration": 4}


def trial_seed(study_seed: int, participant: int, stage: str, index: int) -> int:
    """A trial's seed: a pure function of the study seed and the trial's place in it.

    The same trial gets the same seed whatever runs first, in any worker.
    """
    ss = np.random.SeedSequence([study_seed, participant, STAGE_CODES[stage], index])
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def williams_square(n: int) -> list[list[int]]:
    """Rows of a balanced Latin square for ``n`` conditions (2n rows when n is odd)."""
    if n == 1:
        return [[0]]
    # first row 0, 1, n-1, 2, n-2, ...; row r adds r (mod n)
    first, lo, hi = [0], 1, n - 1
    while len(first) < n:
        first.append(lo)
        lo += 1
        if len(first) < n:
            first.append(hi)
            hi -= 1
    rows = [[(c + r) % n for c in first] for r in range(n)]
    if n % 2:
        rows += [row[::-1] for row in rows]
    return rows


def condition_order(n_conditions: int, repetitions: int, order: str, study_seed: int,
                    participant: int) -> list[tuple[int, int]]:
    """The participant's evaluation sequence as ``(condition index, repetition)`` pairs."""
    seq = []
    if order == "sequential":
        for r in range(repetitions):
            seq += [(c, r) for c in range(n_conditions)]
    elif order == "random":
        rng = np.random.default_rng(np.random.SeedSequence([study_seed, participant, STAGE_CODES["order"]]))
        for r in range(repetitions):
            seq += [(int(c), r) for c in rng.permutation(n_conditions)]
    elif order == "latin-square":
        rows = williams_square(n_conditions)
        for r in range(repetitions):
            seq += [(c, r) for c in rows[(participant + r) % len(rows)]]
    else:
        raise ValueError(f"unknown order {order!r}")
    return seq


@dataclass(frozen=True)
class TrialSpec:
    """One planned trial of a study.

    ``path`` is the trial's folder relative to the study's output directory,
    and also the trial's identity for resuming.
    """

    #: the study stage: ``acquisition``, ``practice`` or ``evaluation``
    stage: str
    participant: str
    participant_index: int
    human: str
    condition: str
    controller: str
    theta: float | None
    repetition: int
    order: int
    seed: int
    path: str
    #: the participant's population entry ("" for one written out by id)
    group: str = ""
    #: what the scripted person intends (:data:`assistlab.trials.study.spec.INTENTS`; "" in acquisition)
    intent: str = ""


def batches(items: list, size: int, workers: int = 1) -> list[list]:
    """``items`` in consecutive groups of at most ``size``, and no larger than an equal share of ``workers``.

    The share keeps every worker busy: a study's 10 trials in batches of 8 on 2 workers are two
    batches of 5, not one of 8 and one of 2.
    """
    if not items:
        return []
    size = max(1, min(size, -(-len(items) // max(1, workers))))
    return [items[i:i + size] for i in range(0, len(items), size)]
