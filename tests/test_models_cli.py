"""``assistlab model fit`` through ``trials.cli.main``: outputs, summary, and exit 2 on bad input."""

import numpy as np
import pytest

from models.reference import Reference
from models.task_model import TaskModel
from trials.cli import main


def _write_demo(path, n=600, dt=0.01, shift=0.0, **override):
    t = np.arange(n) * dt
    pos = np.column_stack([0.05 * np.sin(t) + shift, 0.02 * t])
    vel = np.column_stack([0.05 * np.cos(t), np.full(n, 0.02)])
    log = dict(t=t, pos=pos, vel=vel, force_human=90 * vel, force_robot=np.zeros((n, 2)))
    log.update(override)
    np.savez(path, **{k: v for k, v in log.items() if v is not None})
    return path


def test_fit_writes_model_reference_and_plot(tmp_path, capsys):
    a = _write_demo(tmp_path / "a.npz")
    b = _write_demo(tmp_path / "b.npz", shift=0.005)
    out, ref, fig = tmp_path / "m.npz", tmp_path / "r.npz", tmp_path / "fit.png"
    rc = main(["model", "fit", str(a), str(b), "--states", "12", "--out", str(out),
               "--reference", str(ref), "--plot", str(fig), "--seed", "1"])
    text = capsys.readouterr().out
    assert rc == 0
    for word in ("log-likelihood", "EM iterations", "converged", "seconds"):
        assert word in text
    model = TaskModel.load(out)
    assert model.states == 12 and model.seed == 1
    r = Reference.load(ref)
    assert r.T == 5991 and r.dt == 1e-3  # 5.99 s of demonstration at 1 kHz
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _bad(tmp_path, kind):
    p = tmp_path / "bad.npz"
    if kind == "nan":
        _write_demo(p, pos=np.full((600, 2), np.nan))
    elif kind == "inf":
        _write_demo(p, force_human=np.full((600, 2), np.inf))
    elif kind == "mismatch":
        _write_demo(p, vel=np.zeros((599, 2)))
    elif kind == "missing":
        _write_demo(p, vel=None)
    elif kind == "few":
        _write_demo(p, n=30)
    elif kind == "time":
        _write_demo(p, t=np.r_[np.arange(300), np.arange(300)] * 0.01)
    elif kind == "unreadable":
        p.write_bytes(b"this is not a zip archive")
    elif kind == "absent":
        pass
    elif kind == "suffix":
        p = tmp_path / "bad.json"
        p.write_text("{}")
    return p


@pytest.mark.parametrize("kind", ["nan", "inf", "mismatch", "missing", "few", "time", "unreadable",
                                  "absent", "suffix"])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, kind):
    good = _write_demo(tmp_path / "good.npz")
    bad = _bad(tmp_path, kind)
    out, ref, fig = tmp_path / "m.npz", tmp_path / "r.npz", tmp_path / "f.png"
    rc = main(["model", "fit", str(good), str(bad), "--states", "40", "--out", str(out),
               "--reference", str(ref), "--plot", str(fig)])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and "bad." in err and "Traceback" not in err
    assert not out.exists() and not ref.exists() and not fig.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted({"good.npz", bad.name} - ({"bad.npz"} if kind == "absent" else set()))


@pytest.mark.parametrize("args", [["--states", "1"], ["--seed", "-1"], ["--fit-rate", "-5"], ["--dt", "0"]])
def test_bad_options_exit_2(tmp_path, capsys, args):
    good = _write_demo(tmp_path / "good.npz")
    rc = main(["model", "fit", str(good), "--out", str(tmp_path / "m.npz"), *args])
    assert rc == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert not (tmp_path / "m.npz").exists()
