"""The simulated people of a trial (DESIGN.md sec. 1: ``trials/humans``).

- :mod:`~assistlab.trials.humans.scripted`: impedance people who intend a trajectory and push
  towards it (the profiles ``leader``, ``disagreeing``, ``delayed`` and the physiologically
  plausible ``typical``), and the segments by which they disagree;
- :mod:`~assistlab.trials.humans.adaptive`: a person who adapts feed-forward and impedance
  across and within trials (Franklin, Burdet et al. 2008): slacks when helped, co-contracts
  when opposed;
- :mod:`~assistlab.trials.humans.game`: the coupled Riccati equations of the two-player LQ
  game and an optimal-control person who best-responds to its running estimate of the robot's
  gains (Li et al. 2019).
"""

from assistlab.app.track import Track
from assistlab.app.world import DT
from assistlab.trials.humans.adaptive import AdaptiveLearner
from assistlab.trials.humans.game import OptimalHuman
from assistlab.trials.humans.scripted import (
    DISAGREEMENT,
    NOVEL_DEVIATION,
    PROFILES,
    HumanParams,
    ScriptedHuman,
    intended_trajectory,
    profile_params,
)

__all__ = ["DISAGREEMENT", "NOVEL_DEVIATION", "PROFILES", "HumanParams", "ScriptedHuman", "intended_trajectory",
           "make_human", "profile_params"]


def make_human(profile: str, track: Track, n_steps: int, seed, dt: float = DT, **overrides) -> ScriptedHuman:
    """The person of one trial: profile ``profile`` with parameter ``overrides``.

    ``"optimal"`` is an :class:`~assistlab.trials.humans.game.OptimalHuman` (default
    :class:`~assistlab.trials.humans.game.Player`); ``"adaptive"`` the first trial of an
    :class:`~assistlab.trials.humans.adaptive.AdaptiveLearner` (its initial tables: within
    the trial it stiffens with its error; learning across trials needs the learner itself,
    ``learner.person(seed)`` then ``learner.update(log)``); every other profile a
    :class:`~assistlab.trials.humans.scripted.ScriptedHuman`.
    """
    params = profile_params(profile, **overrides)
    if profile == "optimal":
        return OptimalHuman(params, track, n_steps, seed, dt=dt)
    if profile == "adaptive":
        return AdaptiveLearner(params, track, n_steps, dt=dt).person(seed)
    return ScriptedHuman(params, track, n_steps, seed, dt)
