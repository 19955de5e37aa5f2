"""The python-control cross-checks (the same as `assistlab verify`), and `assistlab gains`."""

import re

import numpy as np
import pytest
import reference_builders as refs

from assistlab import controllers
from assistlab.controllers import checks
from assistlab.models.fileio import load_npz
from assistlab.models.reference import Reference
from assistlab.trials.cli.main import main
from assistlab.trials.figures.output import png_bytes

A, B = refs.plant()
A20, B20 = refs.plant(dt=checks.OCP_DT)


@pytest.mark.parametrize("name", ["lqr", "risk-neutral"])
def test_long_horizon_gain_equals_dlqr(name):
    c = checks.check_dlqr(A, B, refs.DT, name)
    assert c.ok, (c.name, c.error)


@pytest.mark.parametrize("name", ["risk-averse", "risk-seeking"])
def test_steady_state_equals_augmented_dare(name):
    out = checks.check_dare(A, B, refs.DT, name)
    assert all(c.ok for c in out), [(c.name, c.error) for c in out]
    # the risk-averse case really exercises an indefinite R~
    ctrl = controllers.get(name)
    _, Rt = checks.augmented_input(B, np.eye(2), -1e-3 if name == "risk-averse" else 1e-3, 100.0 * np.eye(2))
    assert (np.linalg.eigvalsh(Rt)[0] < 0) == (ctrl.risk_sign < 0)


@pytest.mark.parametrize("name", [
    "lqr",
    pytest.param("risk-neutral", marks=pytest.mark.slow),
    pytest.param("risk-averse", marks=pytest.mark.slow),
    pytest.param("risk-seeking", marks=pytest.mark.slow),
])
def test_fifty_steps_equal_solve_ocp(name):
    c = checks.check_solve_ocp(A20, B20, checks.OCP_DT, name)
    assert c.ok, (c.name, c.error)


@pytest.mark.parametrize("name", ["lqr", "risk-neutral", "risk-averse", "risk-seeking"])
def test_closed_loop_cost_equals_z0_pi0_z0(name):
    c = checks.check_cost(A, B, refs.DT, name)
    assert c.ok, (c.name, c.error)


def test_fast_path_and_feedforward_checks():
    for c in (checks.check_fast_vs_direct(A, B, refs.DT, "risk-averse"),
              checks.check_feedforward(A, B, refs.DT, "risk-seeking")):
        assert c.ok, (c.name, c.error)


@pytest.mark.slow
def test_verify_command_exits_0(capsys):
    assert main(["verify"]) == 0
    out = capsys.readouterr().out
    assert "18/18 checks agree" in out
    assert "indefinite" in out and "solve_ocp" in out and "dlqr" in out


# -- assistlab gains ---------------------------------------------------------------
@pytest.fixture(scope="module")
def ref_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("gains") / "ref.npz"
    refs.random_reference(3000, seed=11, force_peak=15.0, correlation=0.3).save(path)
    return path


def test_gains_writes_the_documented_file(ref_path, tmp_path, capsys):
    out = tmp_path / "g.npz"
    assert main(["gains", "--reference", str(ref_path), "--controller", "c", "--out", str(out)]) == 0
    data = load_npz(out)
    assert data["K"].shape == (2999, 2, 4)
    # the default risk = 0.5 of the bisected admissible bound of this plan
    assert float(data["theta"]) == pytest.approx(0.5 * float(data["admissible_theta"]), rel=1e-12)
    assert str(data["controller"]) == "risk-averse"
    assert data["mean"].shape == (3000, 4) and data["t"].shape == (3000,)
    assert data["ff"].shape == (2999, 2) and data["Pi"].shape == (3000, 4, 4)
    s_max = np.einsum("tii->ti", Reference.load(ref_path).force_cov).max()
    assert float(data["admissible_theta"]) < -1.0 / s_max       # beyond the closed-form sufficient bound
    planned = controllers.get("c").plan(A, B, refs.DT, Reference.load(ref_path))
    np.testing.assert_array_equal(data["K"], planned.K_)
    assert "risk-averse" in capsys.readouterr().out


def test_gains_theta_full_covariance_and_plot(ref_path, tmp_path):
    out, fig = tmp_path / "g.npz", tmp_path / "fig7.png"
    assert main(["gains", "--reference", str(ref_path), "--controller", "risk-seeking", "--theta", "0.002",
                 "--full-covariance", "--out", str(out), "--plot", str(fig)]) == 0
    data = load_npz(out)
    assert float(data["theta"]) == 0.002
    diag = controllers.get("d", theta=0.002).plan(A, B, refs.DT, Reference.load(ref_path))
    assert np.abs(data["K"] - diag.K_).max() > 1e-3 * np.abs(diag.K_).max()   # position-velocity correlation used
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_gains_breakdown_exits_2_with_one_line_and_writes_nothing(ref_path, tmp_path, capsys):
    out, fig = tmp_path / "g.npz", tmp_path / "f.png"
    code = main(["gains", "--reference", str(ref_path), "--controller", "c", "--theta", "-0.5",
                 "--out", str(out), "--plot", str(fig)])
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert re.fullmatch(r"assistlab gains: theta=-0\.5 breaks down at step \d+; admissible theta > -[0-9.e-]+\n", err)
    assert not out.exists() and not fig.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv, match", [
    (["--controller", "none"], "has no gains"),
    (["--controller", "a", "--full-covariance"], "Euclidean"),
    (["--controller", "b", "--theta", "0.1"], "theta = 0"),
    (["--controller", "zz"], "unknown controller"),
    (["--controller", "c", "--relative"], "--relative needs --plot"),
])
def test_gains_bad_input_exits_2(ref_path, tmp_path, capsys, argv, match):
    out = tmp_path / "g.npz"
    assert main(["gains", "--reference", str(ref_path), "--out", str(out), *argv]) == 2
    assert match in capsys.readouterr().err
    assert not out.exists()


def test_fig7_layout(ref_path):
    from assistlab.trials.figures import fig7

    ref = Reference.load(ref_path)
    planned = controllers.plan_paper_set(A, B, refs.DT, ref)
    f = fig7.draw(ref, planned)
    axes = f.get_axes()
    assert len(axes) == 10
    assert [ax.get_ylabel() for ax in axes[::2]] == [r[0] for r in fig7.ROWS]
    assert len(axes[0].get_lines()) == 4 and len(axes[1].get_lines()) == 4     # gains: (a)-(d)
    assert len(axes[2].get_lines()) == 1                                        # variance: black
    styles = [line.get_linestyle() for line in axes[0].get_lines()]
    assert styles == [":", "-.", "--", "-"]
    assert png_bytes(f)[:4] == b"\x89PNG"
    f = fig7.draw(ref, planned, relative=True)
    axes = f.get_axes()
    assert len(axes) == 12 and axes[10].get_ylabel() == "position gain / (b)"
    ratios = [line.get_ydata() for line in axes[10].get_lines()[:2]]          # (c), (d)
    assert np.nanmin(ratios[0]) >= 1 - 1e-12 and np.nanmax(ratios[1]) <= 1 + 1e-12
