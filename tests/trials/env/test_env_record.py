"""record=FOLDER: each episode is a Rerun recording in the usual layout, read back by the project's reader."""

from __future__ import annotations

import numpy as np
import pytest

from assistlab.trials.env import ControllerPolicy, PTrackEnv
from assistlab.trials.recording.reader import read_recording


@pytest.mark.slow
def test_episodes_are_recordings(tmp_path, track_reference):
    env = PTrackEnv(reference=track_reference, record=tmp_path, human="delayed")
    policy = ControllerPolicy(env, "risk-averse")
    obs, _ = env.reset(seed=3)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        done = terminated or truncated
    log = env.trial_log()
    env.reset(seed=4)                      # the second episode is cut short by close()
    for _ in range(25):
        env.step(np.zeros(2))
    env.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episode-00000.rrd", "episode-00001.rrd"]

    rec = read_recording(tmp_path / "episode-00000.rrd")
    assert rec.footer and rec.trial["status"] == "complete" and rec.trial["seed"] == 3
    assert rec.trial["rows"] == len(log["t"])
    back = rec.trial_log()
    for key in ("t", "pos", "vel", "force_human", "force_robot", "intent_pos"):
        np.testing.assert_array_equal(back[key], log[key], err_msg=key)
    for key, value in info["metrics"].items():
        assert rec.properties["metrics"][key] == pytest.approx(value, rel=1e-15, nan_ok=True), key

    cut = read_recording(tmp_path / "episode-00001.rrd")
    assert cut.footer and cut.trial["status"] == "interrupted" and cut.trial["rows"] == 250
