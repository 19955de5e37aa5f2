"""``assistlab calibrate`` on practice trials written by ``assistlab trial``, and ``--controller-param``."""

import json
import re

import numpy as np
import pytest

from assistlab.models.disagreement import calibrate
from assistlab.trials.cli.main import main


def _trial(tmp_path, name, *extra):
    out = tmp_path / name
    args = ["trial", "--controller", "adaptive-risk", "--human", "typical", "--time-limit", "4", "--no-record",
            "--out", str(out), *extra]
    assert main(args) == 0
    return out


def one_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_the_printed_calibration_is_calibrate_s_on_the_trials_and_a_trial_takes_it_back(tmp_path, capsys):
    practice = [_trial(tmp_path, f"p{s}", "--seed", str(s)) for s in (1001, 1002)]
    capsys.readouterr()
    assert main(["calibrate", *map(str, practice)]) == 0
    text = capsys.readouterr().out
    base, level = (float(v) for v in re.search(r"baseline=(\S+) --controller-param alarm_level=(\S+)", text).groups())
    series = [np.load(p / "trial.npz")["disagreement"] for p in practice]
    expected = calibrate(series, 0.99, dt=0.001, settle=1.5)
    assert base == pytest.approx(expected.baseline, rel=1e-5)
    assert level == pytest.approx(expected.alarm_level, rel=1e-5)
    assert "condition_params = { CONDITION = { baseline = " in text and "uncalibrated (a first round)" in text
    # the printed options give the plan its calibration: the trial's info records them
    held = _trial(tmp_path, "held", "--seed", "3", "--controller-param", f"baseline={base:.6g}",
                  "--controller-param", f"alarm_level={level:.6g}")
    info = json.loads(str(np.load(held / "trial.npz")["info"]))
    assert info["controller_params"]["baseline"] == pytest.approx(base, rel=1e-12)
    assert info["controller_params"]["alarm_level"] == pytest.approx(level, rel=1e-12)


def test_practice_that_cannot_calibrate_is_one_line(tmp_path, capsys):
    plain = tmp_path / "plain"
    assert main(["trial", "--controller", "none", "--time-limit", "3", "--no-record", "--out", str(plain)]) == 0
    ada = _trial(tmp_path, "ada")
    ff = _trial(tmp_path, "ff", "--feedforward")
    capsys.readouterr()
    assert main(["calibrate", str(plain)]) == 2
    assert "no disagreement series: the trial ran 'none', not adaptive-risk" in one_line(capsys)
    assert main(["calibrate", str(ada), str(ff)]) == 2
    assert "its plan's parameters (feedforward) differ from" in one_line(capsys)
    # one round at a time: practice with a calibration is not pooled with practice without
    second = _trial(tmp_path, "second", "--controller-param", "baseline=3", "--controller-param", "alarm_level=6")
    capsys.readouterr()
    assert main(["calibrate", str(ada), str(second)]) == 2
    assert "(alarm_level, baseline) differ from" in one_line(capsys)
    assert main(["calibrate", str(ada), "--settle", "inf"]) == 2
    assert "--settle must be a finite number" in one_line(capsys)
    # a trial.npz whose info is not what assistlab writes, or does not record the plan
    data = dict(np.load(ada / "trial.npz"))
    info = json.loads(str(data["info"]))
    for name, bad in (("garbled", np.array("{not json")), ("old", np.array(json.dumps(
            {k: v for k, v in info.items() if k != "controller_params"})))):
        np.savez(tmp_path / f"{name}.npz", **dict(data, info=bad))
        assert main(["calibrate", str(tmp_path / f"{name}.npz")]) == 2
        assert ("no readable info" if name == "garbled" else "does not record the plan") in one_line(capsys)
    assert main(["calibrate", str(tmp_path / "missing")]) == 2
    assert "no trial.npz there" in one_line(capsys)
    assert main(["trial", "--controller", "b", "--theta", "0", "--controller-param", "theta=1", "--no-record",
                 "--out", str(tmp_path / "x")]) == 2
    assert "repeats a value" in one_line(capsys) and not (tmp_path / "x").exists()
