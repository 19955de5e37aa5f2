"""How much disk a study will take: printed before its first trial (``assistlab study``).

Per trial, the bytes per second of trial time, measured on 10.7 s trials of the leader
profile (rerun-sdk 0.41, LZ4; the fixed part of a file, its properties, scene and
blueprint, ~0.1 MB, is spread over those 10.7 s):

========================  ===========  =========  ==========
per second of a trial     full         decimated  trial.npz
========================  ===========  =========  ==========
unassisted (7 signals)    225 kB       41 kB      97 kB
assisted (13 signals)     488 kB       73 kB      193 kB
========================  ===========  =========  ==========

Operator trials add the window's frames (``/window/frame``, JPEG, 640 px at 10 Hz) to
either recording: :data:`FRAME_BYTES_PER_S`.  A trial's length is the scripted person's
intended duration (its own pace) plus its pauses and hesitations, drawn from the trial's seed as
the trial draws them; a person at the window is taken at :data:`OPERATOR_SECONDS`.  The power
assist without feed-forward logs no reference and no gains: its trials count as unassisted.  The
estimate is within about a quarter of what a study writes (``tests/trials/study/test_disk_estimate.py`` runs one and compares).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from assistlab import controllers
from assistlab.trials.humans import intended_duration
from assistlab.trials.study.spec import Study

#: recording bytes per second of trial time, by (record mode, assisted)
RECORDING_BYTES_PER_S = {("full", False): 225e3, ("full", True): 488e3,
                         ("decimated", False): 41e3, ("decimated", True): 73e3}
#: trial.npz bytes per second (96 B a row unassisted; ref_mean and gains double it)
TRIAL_FILE_BYTES_PER_S = {False: 97e3, True: 193e3}
#: the operator window's JPEG frames, bytes per second (10 frames of ~25 kB)
FRAME_BYTES_PER_S = 250e3
#: s, the assumed length of an operator trial (the leader profile's pace)
OPERATOR_SECONDS = 12.0


@dataclass(frozen=True)
class DiskEstimate:
    """Bytes a study's trials will write, and the trial time they are estimated from."""

    trials: int
    seconds: float
    recordings: dict      # record mode -> bytes ("none": 0)
    trial_files: float

    def line(self, mode: str | None) -> str:
        """One line for the terminal: the chosen mode's size and the others'."""
        chosen = mode or "none"
        others = ", ".join(f"{m} {_size(b)}" for m, b in self.recordings.items() if m != chosen)
        return (f"disk: about {_size(self.recordings[chosen] + self.trial_files)} for {self.trials} trials "
                f"(~{self.seconds / max(self.trials, 1):.0f} s each): recordings {_size(self.recordings[chosen])} "
                f"with --record {chosen} ({others}), trial files {_size(self.trial_files)}")


def _size(b: float) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if b >= scale:
            return f"{b / scale:.1f} {unit}"
    return f"{b:.0f} B"


def trial_seconds(study: Study, spec, params: dict) -> float:
    """The estimated length of one trial, s: the person's intended duration (its own pace, if it has one)
    and the time its pauses and hesitations lose, within the time limit.

    ``params`` are the scripted person's parameters in this trial
    (:func:`assistlab.trials.study.runner.human_params`); the trial's events are drawn from its seed,
    as the trial draws them.
    """
    if spec.human == "operator":
        seconds = OPERATOR_SECONDS
    else:
        seconds = intended_duration(spec.human, np.random.SeedSequence(spec.seed), **params)
    return min(seconds, study.time_limit) if study.time_limit else seconds


def logs_plan(study: Study, spec) -> bool:
    """Whether the trial's controller logs a reference and gains (``ref_mean``, ``gains``): the plugins
    that plan on a reference; ``none`` and the amplifier without feed-forward log neither."""
    if spec.controller == "none":
        return False
    cond = next((c for c in study.conditions if c.name == spec.condition), None)
    params = cond.controller_params(study.participants[spec.participant_index]) \
        if cond is not None and spec.stage != "acquisition" else {}
    return controllers.get(spec.controller, **params).needs_reference


def estimate(study: Study, specs, human_params) -> DiskEstimate:
    """The disk the trials ``specs`` of ``study`` will take, in each record mode.

    ``human_params(study, spec)`` gives a trial's person parameters
    (:func:`assistlab.trials.study.runner.human_params`).
    """
    totals = {"full": 0.0, "decimated": 0.0, "none": 0.0}
    files = seconds = 0.0
    for spec in specs:
        s = trial_seconds(study, spec, {} if spec.human == "operator" else human_params(study, spec))
        assisted = logs_plan(study, spec)
        frames = FRAME_BYTES_PER_S * s if spec.human == "operator" else 0.0
        for mode in ("full", "decimated"):
            totals[mode] += RECORDING_BYTES_PER_S[(mode, assisted)] * s + frames
        files += TRIAL_FILE_BYTES_PER_S[assisted] * s
        seconds += s
    return DiskEstimate(len(specs), seconds, totals, files)
