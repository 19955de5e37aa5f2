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

from assistlab.trials.humans.scripted import (
    DISAGREEMENT,
    NOVEL_DEVIATION,
    PROFILES,
    HumanParams,
    ScriptedHuman,
    intended_trajectory,
    make_human,
    profile_params,
)

__all__ = ["DISAGREEMENT", "NOVEL_DEVIATION", "PROFILES", "HumanParams", "ScriptedHuman", "intended_trajectory",
           "make_human", "profile_params"]
