"""Bad input and partial writes: one line, exit 2, and nothing written (or lost) when input is bad."""

import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

import reference_builders as refs

from assistlab.app.track import Track
from assistlab.app.world import DT
from assistlab.models.errors import InputError
from assistlab.models.fileio import atomic_savez, atomic_write_bytes, atomic_write_text, check_writable_file
from assistlab.trials.cli.main import main
from assistlab.trials.humans import ScriptedHuman, profile_params
from assistlab.trials.loop import EXTRA_TIME, run_trial
from assistlab.trials.recording.reader import read_recording
from assistlab.trials.recording.writer import Recorder

ROOT = Path(__file__).resolve().parents[3]     # the repository (tests/trials/cli/this file)
UNWRITABLE = Path("/proc")     # exists, and nobody (root included) can create files in it


def one_line(err: str) -> str:
    assert err.count("\n") == 1 and "Traceback" not in err and "internal error" not in err, err
    return err


@pytest.fixture(scope="module")
def ref_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("ref") / "ref.npz"
    refs.random_reference(3000, seed=11, force_peak=15.0).save(path)
    return path


def _demo(path, n=600, dt=0.01, shift=0.0):
    t = np.arange(n) * dt
    vel = np.column_stack([0.05 * np.cos(t), np.full(n, 0.02)])
    np.savez(path, t=t, pos=np.column_stack([0.05 * np.sin(t) + shift, 0.02 * t]), vel=vel,
             force_human=90 * vel, force_robot=np.zeros((n, 2)))
    return path


# -- 1. every output is checked before anything is computed or written -----------------
def test_check_writable_file_creates_nothing(tmp_path):
    assert check_writable_file(tmp_path / "a" / "b" / "x.npz") == tmp_path / "a" / "b" / "x.npz"
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(InputError, match="is a folder"):
        check_writable_file(tmp_path)
    (tmp_path / "f").write_text("x")
    with pytest.raises(InputError, match="is not a folder"):
        check_writable_file(tmp_path / "f" / "x.npz")
    with pytest.raises(InputError, match="/proc is not writable"):
        check_writable_file(UNWRITABLE / "x" / "y.npz")


def test_gains_with_an_unwritable_plot_writes_no_gains(ref_path, tmp_path, capsys):
    out = tmp_path / "GAINS.npz"
    assert main(["gains", "--reference", str(ref_path), "--controller", "b", "--out", str(out),
                 "--plot", str(UNWRITABLE / "f.png")]) == 2
    err = one_line(capsys.readouterr().err)
    assert err == "assistlab gains: /proc/f.png: cannot write there: folder /proc is not writable " \
                  "(No such file or directory)\n"
    assert list(tmp_path.iterdir()) == []


def test_gains_refuses_to_overwrite_its_reference(ref_path, capsys):
    before = ref_path.read_bytes()
    assert main(["gains", "--reference", str(ref_path), "--controller", "b", "--out", str(ref_path)]) == 2
    assert "overwrite the input reference" in one_line(capsys.readouterr().err)
    assert ref_path.read_bytes() == before


@pytest.mark.parametrize("flag, path", [("--reference", UNWRITABLE / "x" / "ref.npz"),
                                        ("--plot", UNWRITABLE / "fig.png")])
def test_model_fit_with_an_unwritable_output_writes_no_model(tmp_path, capsys, flag, path):
    demo = _demo(tmp_path / "a.npz")
    out = tmp_path / "MODEL.npz"
    assert main(["model", "fit", str(demo), "--states", "8", "--out", str(out), flag, str(path)]) == 2
    err = one_line(capsys.readouterr().err)
    assert str(path) in err and "not writable" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npz"]


# -- 2. `assistlab trial` / `play` leave no empty --out folder on bad input ----------
@pytest.mark.parametrize("argv, words", [
    (["--controller", "c", "--theta", "-0.5"], "breaks down"),
    (["--controller", "c", "--theta", "0.01"], "theta"),
    (["--controller", "b", "--time-limit", "-1"], "--time-limit"),
    (["--controller", "b", "--time-limit", "nan"], "--time-limit"),
])
def test_trial_bad_input_leaves_no_out_folder(ref_path, tmp_path, capsys, argv, words):
    out = tmp_path / "new" / "trial-out"
    assert main(["trial", "--reference", str(ref_path), "--out", str(out), *argv]) == 2
    assert words in one_line(capsys.readouterr().err)
    assert list(tmp_path.iterdir()) == []


def test_trial_with_a_reference_of_another_dt_leaves_no_out_folder(tmp_path, capsys):
    ref = tmp_path / "ref2ms.npz"
    refs.reference(1500, 0.005, 5.0, dt=2e-3).save(ref)
    out = tmp_path / "o"
    assert main(["trial", "--controller", "a", "--reference", str(ref), "--out", str(out)]) == 2
    assert "dt=0.002" in one_line(capsys.readouterr().err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ref2ms.npz"]


def test_trial_bad_input_keeps_an_existing_out_folder_and_its_files(ref_path, tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(["trial", "--controller", "c", "--theta", "-0.5", "--reference", str(ref_path),
                 "--out", str(out)]) == 2
    one_line(capsys.readouterr().err)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_play_out_without_a_finished_run_leaves_no_folder(tmp_path, capsys):
    out = tmp_path / "runs"
    assert main(["play", "--headless", "--autopilot", "leader", "--frames", "5", "--out", str(out)]) == 0
    assert "runs finished 0" in capsys.readouterr().out
    assert list(tmp_path.iterdir()) == []


# -- 3. the screenshot: atomic, and a bad path is bad input ----------------------------
def test_play_screenshot_in_an_unwritable_folder_exits_2(tmp_path, capsys):
    assert main(["play", "--headless", "--frames", "3", "--screenshot", str(UNWRITABLE / "s.png")]) == 2
    err = one_line(capsys.readouterr().err)
    assert err.startswith("assistlab play: /proc/s.png: cannot write there")


def test_window_save_is_atomic_and_refuses_bad_paths(tmp_path):
    from assistlab.app.window import SceneState, Window

    w = Window(Track(), render_mode="rgb_array", size=(400, 300))
    try:
        w.draw(SceneState(pos=(0.0, 0.0)))
        shot = w.save(tmp_path / "s.png")
        assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert w.save(tmp_path / "s.jpg").read_bytes()[:2] == b"\xff\xd8"
        with pytest.raises(InputError, match="s.png: cannot write"):
            w.save(UNWRITABLE / "s.png")
        with pytest.raises(InputError, match=r"must end in \.png"):
            w.save(tmp_path / "s.gif")
    finally:
        w.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.jpg", "s.png"]    # no temporary left


# -- 4. no display: refuse instead of an invisible window that waits forever ----------
NO_DISPLAY_ERR = "no display available for the window; use --headless --autopilot PROFILE\n"


def _without_display(argv, env, tmp_path):
    """Run ``assistlab argv`` with no X11/Wayland display and SDL left to choose its driver."""
    clean = {k: v for k, v in os.environ.items()
             if k not in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER")}
    clean["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), clean.get("PYTHONPATH")]))
    # the timeout only bounds a regression (an invisible window waiting for keys)
    return subprocess.run([sys.executable, "-m", "assistlab.trials.cli.main", *argv], cwd=tmp_path, env={**clean, **env},
                          capture_output=True, text=True, timeout=90)


@pytest.mark.parametrize("env", [{}, {"DISPLAY": ":424242", "SDL_VIDEODRIVER": "offscreen"}],
                         ids=["no-display", "offscreen-driver"])
def test_play_without_a_display_exits_2_instead_of_hanging(env, tmp_path):
    # with --frames a regression ends (exit 0) instead of hanging; without, it would wait for Esc
    proc = _without_display(["play", "--frames", "30"], env, tmp_path)
    assert (proc.returncode, proc.stderr) == (2, "assistlab play: " + NO_DISPLAY_ERR)


def test_operator_study_without_a_display_exits_2_instead_of_hanging(tmp_path):
    (tmp_path / "op.toml").write_text(
        '[study]\nname = "op"\nseed = 2\n\n[[participants]]\nid = "P"\nhuman = "operator"\n\n'
        '[acquisition]\nstates = 8\n\n[[conditions]]\nname = "c"\ncontroller = "risk-averse"\n\n'
        '[evaluation]\nrepetitions = 1\n')
    proc = _without_display(["study", "op.toml", "--out", "out"], {}, tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.endswith("assistlab study: " + NO_DISPLAY_ERR)


# -- 5. an INCOMPLETE recording is not fitted silently -------------------------------
class FailingHuman(ScriptedHuman):
    """The leader, raising at step ``stop`` (the recording ends ``interrupted``)."""

    def __init__(self, stop):
        params = profile_params("leader")
        n = int(round((params.duration + EXTRA_TIME) / DT)) + 1
        super().__init__(params, Track(), n, np.random.SeedSequence(0), DT)
        self.stop = stop

    def force(self, k, x, y, vx, vy):
        if k == self.stop:
            raise RuntimeError("sensor failure")
        return super().force(k, x, y, vx, vy)


def test_model_fit_refuses_an_incomplete_recording(tmp_path, capsys):
    rrd = tmp_path / "cut.rrd"
    with pytest.raises(RuntimeError):
        run_trial("none", human=FailingHuman(4000), record=Recorder(rrd))
    out = tmp_path / "m.npz"
    assert main(["model", "fit", str(rrd), "--states", "6", "--out", str(out)]) == 2
    err = one_line(capsys.readouterr().err)
    assert err == (f"assistlab model: {rrd}: recording is INCOMPLETE, status interrupted (the trial was "
                   "interrupted (exception or Ctrl-C)); refusing to fit a trial that did not finish "
                   "(--allow-incomplete uses its 4000 rows)\n")
    assert not out.exists()
    assert main(["model", "fit", str(rrd), "--states", "6", "--out", str(out), "--allow-incomplete"]) == 0
    assert out.is_file()


def test_model_fit_help_documents_allow_incomplete(capsys):
    assert main(["model", "fit", "--help"]) == 0
    assert "--allow-incomplete" in capsys.readouterr().out


# -- 6. the recording id is a function of the trial ------------------------------------
def test_recording_id_is_deterministic(tmp_path):
    def rid(name, seed, **kw):
        path = tmp_path / f"{name}.rrd"
        rec = Recorder(path, **kw)
        assert rec.recording_id == kw.get("recording_id")
        run_trial("none", seed=seed, record=rec, time_limit=0.5)
        assert read_recording(path).recording_id == rec.recording_id
        return rec.recording_id

    first = rid("a", 3)
    assert rid("b", 3) == first and len(first) == 32
    assert rid("c", 4) != first
    assert rid("d", 3, app_id="assistlab-other") != first
    assert rid("e", 3, recording_id="mine") == "mine"


def test_recording_id_tells_controller_parameters_apart(tmp_path):
    from assistlab import controllers
    from assistlab.app.world import discrete_model
    from assistlab.trials.recording.layout import default_recording_id

    ref = refs.random_reference(500, seed=2)
    A, B = discrete_model(dt=ref.dt)
    plain = controllers.get("lqr").plan(A, B, ref.dt, ref)
    ff = controllers.get("lqr", feedforward=True).plan(A, B, ref.dt, ref)
    info = {"controller": "lqr", "seed": 0}
    assert default_recording_id("assistlab", info, Track(), ref, plain) == \
        default_recording_id("assistlab", dict(info), Track(), ref, controllers.get("lqr").plan(A, B, ref.dt, ref))
    assert default_recording_id("assistlab", info, Track(), ref, plain) != \
        default_recording_id("assistlab", info, Track(), ref, ff)


def test_recording_id_sees_the_plan_and_not_memory_addresses():
    """A plugin whose plan depends on a private attribute still gets its own id (the schedule's
    CRC-32 is part of it), and an object-valued parameter does not make the id differ between
    two runs of the same trial (no repr with a memory address)."""
    from assistlab import controllers
    from assistlab.app.world import discrete_model
    from assistlab.trials.recording.layout import default_recording_id

    ref = refs.random_reference(300, seed=4)
    A, B = discrete_model(dt=ref.dt)
    info = {"controller": "lqr", "seed": 0}
    a = controllers.get("lqr").plan(A, B, ref.dt, ref)
    b = controllers.get("lqr").plan(A, B, ref.dt, ref)
    assert default_recording_id("assistlab", info, Track(), ref, a) == \
        default_recording_id("assistlab", info, Track(), ref, b)
    b.K_ = b.K_ * 1.5            # what a hidden parameter would do to the plan
    assert default_recording_id("assistlab", info, Track(), ref, a) != \
        default_recording_id("assistlab", info, Track(), ref, b)
    b.K_ = a.K_.copy()
    a.helper, b.helper = object(), object()   # same kind of value, different addresses
    assert default_recording_id("assistlab", info, Track(), ref, a) == \
        default_recording_id("assistlab", info, Track(), ref, b)


# -- 7. results files get the umask's mode, not mkstemp's 0600 -------------------------
@pytest.mark.parametrize("umask", [0o022, 0o027, 0o002])
def test_atomic_writes_follow_the_umask(tmp_path, umask):
    old = os.umask(umask)
    try:
        atomic_write_text(tmp_path / "a.txt", "x")
        atomic_write_bytes(tmp_path / "b.bin", b"x")
        atomic_savez(tmp_path / "c.npz", x=np.zeros(2))
        assert os.umask(umask) == umask       # left as it was
    finally:
        os.umask(old)
    for name in ("a.txt", "b.bin", "c.npz"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o666 & ~umask, name


# -- 8. a malformed trials.csv is bad input --------------------------------------------
def _results(tmp_path, edit):
    from assistlab.trials.study.results import COLUMNS, ResultsFile

    out = tmp_path / "study"
    out.mkdir()
    results = ResultsFile(out / "trials.csv")
    row = {c: "1" for c in COLUMNS}
    row.update(phase="evaluation", participant="P1", human="leader", condition="a", controller="lqr",
               path="participants/P1/evaluation/001")
    results.append(row)
    results.append(dict(row, **edit))
    return out


@pytest.mark.parametrize("edit, words", [
    ({"rms_lateral_error": "abc"}, "line 3: column rms_lateral_error must be a number, got 'abc'"),
    ({"seed": "1.5"}, "line 3: column seed must be an integer, got '1.5'"),
])
def test_report_on_a_malformed_trials_csv_exits_2(tmp_path, capsys, edit, words):
    out = _results(tmp_path, edit)
    assert main(["report", str(out)]) == 2
    err = one_line(capsys.readouterr().err)
    assert f"{out / 'trials.csv'}: {words}" in err


def test_report_on_a_row_with_extra_cells_exits_2(tmp_path, capsys):
    out = _results(tmp_path, {})
    with open(out / "trials.csv", "a") as fh:
        fh.write("1," * 40 + "1\n")
    assert main(["report", str(out)]) == 2
    assert "line 4: " in one_line(capsys.readouterr().err)


# -- 9. the demo's fig7.png: written atomically, and its absence said ----------------
def _fake_demo(monkeypatch, tmp_path, figure: bool):
    from assistlab.trials.study import demo as demo

    def fake_study(study, out, record=True, **_):
        out.mkdir(parents=True, exist_ok=True)
        if figure:
            (out / "fig7-P1.png").write_bytes(b"\x89PNG fake")
        return {}

    monkeypatch.setattr(demo, "run_study", fake_study)
    monkeypatch.setattr(demo, "report", lambda out, echo=print: {})
    return demo


def test_demo_copies_fig7_atomically(monkeypatch, tmp_path):
    demo = _fake_demo(monkeypatch, tmp_path, figure=True)
    demo.run_demo(tmp_path / "out")
    assert (tmp_path / "out" / "fig7.png").read_bytes() == b"\x89PNG fake"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["fig7-P1.png", "fig7.png"]


def test_demo_without_the_participant_figure_says_so(monkeypatch, tmp_path):
    demo = _fake_demo(monkeypatch, tmp_path, figure=False)
    with pytest.raises(InputError, match=r"fig7-P1.png: missing, so no .*fig7.png") as info:
        demo.run_demo(tmp_path / "out")
    assert "\n" not in str(info.value)
