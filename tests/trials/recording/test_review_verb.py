"""The recording on the command line: `assistlab trial` writes trial.rrd, `assistlab review`."""

import shlex

import numpy as np
import pytest
import rerun as rr

from assistlab.trials.benchmarks import recording
from assistlab.trials.cli.main import main
from assistlab.trials.loop import run_trial
from assistlab.trials.recording.layout import app_id_for, viewer_listening
from assistlab.trials.recording.reader import read_recording
from assistlab.trials.recording.writer import Recorder


@pytest.fixture(autouse=True)
def strict():
    rr.set_strict_mode(True)
    yield


@pytest.fixture
def no_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("study")
    for seed in (1, 2):
        assert main(["trial", "--seed", str(seed), "--out", str(root / f"t{seed}")]) == 0
    return root


def test_trial_records_by_default_and_matches_npz(study_dir):
    rrd = study_dir / "t1" / "trial.rrd"
    assert rrd.is_file()
    with np.load(study_dir / "t1" / "trial.npz") as f:
        npz = {k: f[k] for k in f.files if k != "info"}
    back = read_recording(rrd).trial_log()
    assert sorted(back) == sorted(npz)
    assert all(np.array_equal(back[k], npz[k]) for k in npz)


def test_no_record_writes_no_rrd(tmp_path):
    assert main(["trial", "--seed", "1", "--out", str(tmp_path), "--no-record"]) == 0
    assert (tmp_path / "trial.npz").is_file() and not (tmp_path / "trial.rrd").exists()


def test_live_without_display_is_refused_before_writing(tmp_path, no_display, viewer_port, capsys):
    out = tmp_path / "live"
    if viewer_listening():
        pytest.skip("a Rerun viewer listens on port 9876 here: --live would stream to it")
    assert main(["trial", "--out", str(out), "--live"]) == 2
    assert "--live needs a Rerun viewer" in capsys.readouterr().err
    assert not out.exists()


def test_review_summary(study_dir, capsys):
    assert main(["review", "--summary", str(study_dir / "t2" / "trial.rrd")]) == 0
    out = capsys.readouterr().out
    assert "status      complete" in out
    assert "controller=none" in out and "seed=2" in out
    assert "/signals/pos" in out and "/world/track" in out
    assert main(["review", "--summary", str(study_dir)]) == 0
    out = capsys.readouterr().out
    assert "2 recording(s): 2 complete, 0 incomplete, 0 unreadable" in out


def test_review_without_display_says_so_in_one_line(study_dir, no_display, capsys):
    assert main(["review", str(study_dir / "t1" / "trial.rrd")]) == 2
    err = capsys.readouterr().err.strip()
    assert "no display" in err and "\n" not in err


def test_review_folder_opens_every_recording(study_dir, capsys):
    assert main(["review", str(study_dir), "--print-command"]) == 0
    command = shlex.split(capsys.readouterr().out.strip())
    assert command[1:3] == ["-m", "rerun_cli"]
    assert command[3:] == [str(study_dir / "t1" / "trial.rrd"), str(study_dir / "t2" / "trial.rrd")]


@pytest.mark.parametrize("name, message", [("missing.rrd", "no such file"), ("trial.npz", "not a Rerun recording")])
def test_review_bad_target(tmp_path, capsys, name, message):
    (tmp_path / "trial.npz").write_bytes(b"x")
    assert main(["review", str(tmp_path / name)]) == 2
    assert message in capsys.readouterr().err


def test_review_empty_folder(tmp_path, capsys):
    assert main(["review", str(tmp_path)]) == 2
    assert "no .rrd recordings" in capsys.readouterr().err


@pytest.mark.slow
def test_bench_recording_quick():
    rows = recording.run(quick=True)
    assert any(r.target for r in rows)
    assert all(np.isfinite(r.value) for r in rows)


def test_review_notes_mixed_application_ids(tmp_path, capsys):
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        run_trial("none", seed=1, record=Recorder(tmp_path / name / "trial.rrd", app_id=app_id_for(name)))
    assert main(["review", str(tmp_path), "--print-command"]) == 0
    assert "2 application ids (assistlab-a, assistlab-b)" in capsys.readouterr().err
