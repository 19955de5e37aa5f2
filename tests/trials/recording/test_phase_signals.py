"""A phase-aware trial's recording holds what was applied: phase, rate, true phase, reference and gains by phase."""

import numpy as np
import reference_builders as refs

from assistlab.models.reference import Reference
from assistlab.trials.loop import run_trial
from assistlab.trials.recording.reader import read_trial_log
from assistlab.trials.recording.writer import Recorder


def test_phase_aware_trial_round_trips_through_the_recording(tmp_path):
    base = refs.random_reference(3000, seed=2)
    t = base.t
    pos = np.column_stack([0.1 + 0.02 * t, 0.1 + 0.0 * t])
    dpos = np.column_stack([np.full_like(t, 0.02), 0.0 * t])
    ref = Reference(t=t, dt=base.dt, mean=np.column_stack([pos, dpos]), cov=base.cov, force_mean=base.force_mean,
                    force_cov=base.force_cov, source="line", dpos=dpos)
    rec = Recorder(tmp_path / "trial.rrd")
    res = run_trial("b", human="leader", reference=ref, seed=1, record=rec, time_limit=1.5,
                    controller_params={"phase": "path"})
    back = read_trial_log(tmp_path / "trial.rrd")
    for key in ("phase", "phase_rate", "true_phase", "gains", "ref_mean"):
        np.testing.assert_array_equal(back[key], res.log[key], err_msg=key)
    # the logged reference is the one by phase, not the time-indexed schedule
    assert not np.array_equal(res.log["ref_mean"], ref.mean[: len(res.log["t"])])
