"""The scripted humans (assistlab.trials.humans): where they leave the corridor and how late they respond."""

import numpy as np
import pytest

from assistlab.app.track import Track
from assistlab.trials.humans import make_human
from assistlab.trials.loop import run_trial


def test_disagreeing_leaves_the_corridor_where_scripted():
    r = run_trial(human="disagreeing", seed=1)
    assert r.metrics["reached_goal"] == 1.0
    assert r.metrics["time_outside_corridor"] > 0.5
    assert r.metrics["max_lateral_error"] > 0.012
    # on the stem it hesitates, then hurries: it falls behind the leader and catches up
    lead = run_trial(seed=1)
    y_gap = lead.log["pos"][:4000, 1] - r.log["pos"][:4000, 1]
    assert y_gap[3000] > 0.01                      # over 1 cm behind after the hesitation
    assert abs(r.metrics["completion_time"] - lead.metrics["completion_time"]) < 0.5


def test_delayed_human_responds_150_ms_late():
    track = Track()
    quiet = dict(noise_floor=0.0, noise_gain=0.0)
    human = make_human("delayed", track, 2000, seed=0, **quiet)
    base = [human.force(k, *human.intended_pos[k], *human.intended_vel[k]) for k in range(1000)]
    human2 = make_human("delayed", track, 2000, seed=0, **quiet)
    forces = []
    for k in range(1000):
        x, y = human2.intended_pos[k]
        vx, vy = human2.intended_vel[k]
        if k == 300:
            x += 0.001          # a 1 mm jolt at one step
        forces.append(human2.force(k, x, y, vx, vy))
    diff = np.abs(np.array(forces) - np.array(base))[:, 0]
    assert np.flatnonzero(diff > 1e-9).tolist() == [450]
    assert diff[450] == pytest.approx(500.0 * 0.001)   # stiffness of the delayed profile x 1 mm
