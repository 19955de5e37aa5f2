"""``assistlab trial --phase``, ``--feedforward`` and ``--human-param KEY=VALUE``."""

import numpy as np
import pytest
import reference_builders as refs

from assistlab.models.reference import Reference
from assistlab.trials.cli.main import main


def test_trial_by_phase_with_human_parameters(tmp_path):
    base = refs.random_reference(3000, seed=2)
    dpos = np.column_stack([np.full(base.T, 0.02), np.zeros(base.T)])
    pos = np.column_stack([0.1 + 0.02 * base.t, np.full(base.T, 0.1)])
    Reference(t=base.t, dt=base.dt, mean=np.column_stack([pos, dpos]), cov=base.cov, force_mean=base.force_mean,
              force_cov=base.force_cov, dpos=dpos).save(tmp_path / "ref.npz")
    out = tmp_path / "out"
    assert main(["trial", "--controller", "b", "--reference", str(tmp_path / "ref.npz"), "--phase", "path",
                 "--feedforward", "--human-param", "duration=9", "--time-limit", "1", "--no-record",
                 "--out", str(out)]) == 0
    log = np.load(out / "trial.npz")
    assert {"phase", "phase_rate", "true_phase"} <= set(log.files)
    # a person intending 9 s is at 12/9 of the nominal (12 s) phase at every moment (no pauses)
    np.testing.assert_allclose(log["true_phase"], log["t"] * 12.0 / 9.0, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("arg, words", [("duration", "KEY=VALUE"), ("speed=2", "unknown parameter(s) speed")])
def test_bad_human_param_exits_2_with_one_line(tmp_path, capsys, arg, words):
    assert main(["trial", "--human-param", arg, "--no-record", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err
    assert not (tmp_path / "o").exists()
