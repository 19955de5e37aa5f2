"""GMR on phase (models/task_model.py, "Phase"): time-normalised demonstrations against known time warps.

The demonstrations follow ONE path ``p(s)``, ``s in [0, 1]``, each with its own
time warp ``s = w_d(t)`` (durations 8-14 s, different shapes): every spread
between them at the same time is timing, none is spatial.  So, independently of
the alignment code, the position variance by phase must come down to what the
same model reports for demonstrations with NO timing difference (the same
trajectory four times: the floor of 20 piecewise-linear states on this curve
plus ``min_covar``), while by time they are centimetres apart.
Measured (20 states): identical timing 2.9 mm max / 1.1 mm median; warped, by
time 68.6 / 25.4 mm, by phase 3.4 / 1.7 mm; the mean path by phase within
1.5 mm of the true curve; the GMR of the warped velocities within 6 % (RMS, of
the peak; bound 10 %) of the analytic derivative of the position mean (the time
GMR of the issue's demo: 10 %).  The fits take ~10 s on a loaded machine: slow.
"""

import copy

import numpy as np
import pytest

from assistlab.models import fit_task_model, load_task_model
from assistlab.models.basics.errors import InputError
from assistlab.models.demonstrations import Demonstration
from assistlab.models.reference import Reference
from assistlab.models.task_model import PHASE_SPAN_SD

pytestmark = pytest.mark.slow


def _path(s):
    """A curved 2-D path and its derivative in s (m), inside the workspace (a reference file outside it is refused)."""
    p = np.column_stack([0.05 + 0.1 * np.cos(np.pi * s), 0.1 + 0.06 * np.sin(2 * np.pi * s)])
    dp = np.column_stack([-0.1 * np.pi * np.sin(np.pi * s), 0.12 * np.pi * np.cos(2 * np.pi * s)])
    return p, dp


def _warped_demos(dt=0.01):
    demos = []
    for i, (D, g) in enumerate(((8.0, 1.0), (10.0, 0.8), (12.0, 1.25), (14.0, 0.9))):
        t = np.arange(int(round(D / dt)) + 1) * dt
        u = (t / D) ** g                                           # a different shape of warp per demonstration
        du = g * (t / D) ** (g - 1) / D if g >= 1 else np.r_[0.0, g * (t[1:] / D) ** (g - 1) / D]
        s = 10 * u**3 - 15 * u**4 + 6 * u**5                        # min-jerk progress along the path
        ds = (30 * u**2 - 60 * u**3 + 30 * u**4) * du
        p, dp = _path(s)
        v = dp * ds[:, None]
        demos.append(Demonstration(t=t, pos=p, vel=v, force=2.0 * v + 0.01 * np.sin(t)[:, None], source=f"warp{i}"))
    return demos


@pytest.fixture(scope="module")
def warped_model():
    return fit_task_model(_warped_demos(), n_states=20, seed=0, n_iter=40)


def _identical_demos(dt=0.01, D=11.0):
    """The warped demonstrations' path at one timing, four times (1 um apart: distinct files, no spread)."""
    t = np.arange(int(round(D / dt)) + 1) * dt
    u = t / D
    s, ds = 10 * u**3 - 15 * u**4 + 6 * u**5, (30 * u**2 - 60 * u**3 + 30 * u**4) / D
    p, dp = _path(s)
    v = dp * ds[:, None]
    return [Demonstration(t=t, pos=p + 1e-6 * i, vel=v, force=2.0 * v + 0.01 * np.sin(t)[:, None]) for i in range(4)]


def _pos_std(cov):
    return np.sqrt(np.linalg.eigvalsh(cov[:, :2, :2])[:, -1])


def test_phase_removes_the_timing_spread_that_time_conditioning_turns_into_variance(warped_model):
    ref = warped_model.reference(dt=0.01)
    by_time, by_phase = _pos_std(ref.cov), _pos_std(ref.by_phase.cov)
    floor = _pos_std(fit_task_model(_identical_demos(), n_states=20, seed=0, n_iter=40).reference(dt=0.01).cov)
    assert by_time.max() > 10 * floor.max() and np.median(by_time) > 10 * np.median(floor)
    assert by_phase.max() < 1.5 * floor.max() and np.median(by_phase) < 2.0 * np.median(floor)
    # the mean path by phase lies on the true curve (distance to a dense sampling of it)
    curve, _ = _path(np.linspace(0, 1, 20001))
    d = np.sqrt(((ref.by_phase.mean[:, None, :2] - curve[None, ::10]) ** 2).sum(-1)).min(axis=1)
    assert d.max() < 2e-3
    # the time-indexed reference (the paper's) is the plain GMR on time, untouched
    mean_t, cov_t = warped_model.predict(ref.t)
    np.testing.assert_array_equal(ref.mean, mean_t[:, :4])
    np.testing.assert_array_equal(ref.cov, cov_t[:, :4, :4])


def test_velocity_by_phase_agrees_with_the_derivative_of_the_position_mean(warped_model):
    """The warped velocities (v / tau'(t)) and the analytic d mean_pos / d tau are two routes to one quantity."""
    ref = warped_model.reference(dt=0.01)
    mean, _ = warped_model.predict_phase(ref.t)
    dpos = warped_model.phase_derivative(ref.t)
    np.testing.assert_array_equal(ref.by_phase.mean[:, 2:], dpos)
    np.testing.assert_array_equal(ref.by_phase.dpos, dpos)
    inside = slice(50, -50)                              # away from the ends, where the GMR holds still
    rms = np.sqrt(np.mean((mean[inside, 2:4] - dpos[inside]) ** 2))
    assert rms < 0.1 * np.abs(dpos).max()
    # and the analytic derivative is the derivative (central differences of the position mean)
    h = 1e-5
    fd = (warped_model.predict_phase(ref.t + h)[0][:, :2] - warped_model.predict_phase(ref.t - h)[0][:, :2]) / (2 * h)
    assert np.abs(fd[inside] - dpos[inside]).max() < 1e-6 * np.abs(dpos).max()


def test_phase_fields_round_trip_and_older_files_still_load(warped_model, tmp_path):
    warped_model.save(tmp_path / "model.npz")
    back = load_task_model(tmp_path / "model.npz")
    np.testing.assert_array_equal(back.phase_means_, warped_model.phase_means_)
    np.testing.assert_array_equal(back.reference(dt=0.01).by_phase.cov, warped_model.reference(dt=0.01).by_phase.cov)
    # a model file from before the phase fields: regresses on time only
    data = dict(np.load(tmp_path / "model.npz"))
    old = {k: v for k, v in data.items() if not k.startswith("phase_")}
    np.savez(tmp_path / "old.npz", **old)
    legacy = load_task_model(tmp_path / "old.npz")
    assert not legacy.has_phase
    ref = legacy.reference(dt=0.01)
    assert ref.by_phase is None and ref.for_phase() is ref
    # the phase fields come together
    np.savez(tmp_path / "half.npz", **dict(old, phase_means=data["phase_means"]))
    with pytest.raises(Exception, match="phase_covars missing"):
        load_task_model(tmp_path / "half.npz")


@pytest.mark.parametrize("key", ["covars", "phase_covars"])
def test_a_corrupt_covariance_in_a_model_file_is_one_line_naming_the_field(warped_model, tmp_path, key):
    warped_model.save(tmp_path / "model.npz")
    data = dict(np.load(tmp_path / "model.npz"))
    for name, bad, says in [("nan", np.nan, "contains NaN or inf"), ("indefinite", -1.0, "not all positive definite")]:
        cov = data[key].copy()
        cov[3, 0, 0] = bad                      # one state's variance: NaN, or negative (not positive definite)
        np.savez(tmp_path / f"{name}.npz", **dict(data, **{key: cov}))
        with pytest.raises(InputError, match=f"{name}.npz: {key} .*{says}") as info:
            load_task_model(tmp_path / f"{name}.npz")
        assert "\n" not in str(info.value)
    cut = dict(data, **{key: data[key][:-1]})
    np.savez(tmp_path / "short.npz", **cut)
    with pytest.raises(InputError, match=f"short.npz: {key} has shape"):
        load_task_model(tmp_path / "short.npz")


def test_reference_by_phase_round_trips_and_for_phase_carries_the_hmm(warped_model, tmp_path):
    ref = warped_model.reference(dt=0.01)
    ref.save(tmp_path / "ref.npz")
    back = Reference.load(tmp_path / "ref.npz")
    for key in ("mean", "cov", "force_mean", "force_cov", "dpos"):
        np.testing.assert_array_equal(getattr(back.by_phase, key), getattr(ref.by_phase, key))
    view = back.for_phase()
    assert view.phase_model is not None and view is back.for_phase()
    np.testing.assert_array_equal(view.mean, ref.by_phase.mean)
    # the phase model's time column is the phase of the aligned demonstrations
    np.testing.assert_allclose(view.phase_model.means[:, 0],
                               warped_model.phase_means_[:, 0] * warped_model.scaler_std_[0] + warped_model.scaler_mean_[0])


def test_gmr_on_phase_is_held_outside_the_states_phase_span(warped_model):
    """Far below the first state's phase mean the Gaussian tails, not the nearest states, would decide GMR's
    responsibilities: the prediction is held at the span's ends (two standard deviations out), and its
    derivative is zero there."""
    model = copy.deepcopy(warped_model)
    first = np.argmin(model.phase_means_[:, 0])
    model.phase_covars_[first, 0, 0] /= 100.0          # the first state narrower: the span then starts after tau = 0
    lo, hi = model.phase_span()
    taus = model.phase_means_[:, 0] * model.scaler_std_[0] + model.scaler_mean_[0]
    sds = np.sqrt(model.phase_covars_[:, 0, 0]) * model.scaler_std_[0]
    last = np.argmax(taus)
    assert lo == max(0.0, taus[first] - PHASE_SPAN_SD * sds[first]) and 0.0 < lo < hi
    assert hi == min(model.duration, taus[last] + PHASE_SPAN_SD * sds[last])
    warped_model = model
    before = np.linspace(0.0, lo, 7)
    mean, cov = warped_model.predict_phase(before)
    at_lo, cov_lo = warped_model.predict_phase([lo])
    np.testing.assert_allclose(mean, np.repeat(at_lo, 7, axis=0), rtol=1e-12, atol=0)      # (batched BLAS: last bits)
    np.testing.assert_allclose(cov, np.repeat(cov_lo, 7, axis=0), rtol=1e-12, atol=1e-20)
    assert not warped_model.phase_derivative(before[:-1]).any() and warped_model.phase_derivative([lo]).any()


def test_a_broad_late_state_does_not_pull_the_start_of_the_phase_reference(warped_model):
    """A model whose first state is narrow in phase and whose last is broad: unheld, GMR at tau = 0 is the
    far state's (its tail outweighs the first state's 7 sd away); held two standard deviations before the
    first state, the reference starts near where the first state is, at rest."""
    model = copy.deepcopy(warped_model)
    order = np.argsort(model.phase_means_[:, 0])
    first, last = order[0], order[-1]
    std0 = model.scaler_std_[0]
    model.phase_means_[first, 0] = (0.125 - model.scaler_mean_[0]) / std0        # the first state at 0.125 s
    for k in order[:-1]:                                                          # every state but the last 18 ms wide
        c = model.phase_covars_[k]
        scale = (0.018 / std0) / np.sqrt(c[0, 0])
        c[0, :] *= scale
        c[:, 0] *= scale                                                          # (correlations kept: still a covariance)
    c = model.phase_covars_[last]
    scale = (3.0 / std0) / np.sqrt(c[0, 0])                                       # the last 3 s wide
    c[0, :] *= scale
    c[:, 0] *= scale
    ref = model.reference(dt=0.01).by_phase
    first_pos = model.phase_means_[first, 1:3] * model.scaler_std_[1:3] + model.scaler_mean_[1:3]
    np.testing.assert_allclose(ref.mean[0, :2], first_pos, atol=3e-3)     # m: the first state's own trend over 2 sd
    assert not ref.mean[0, 2:].any()
    unheld = model.phase_span
    model.phase_span = lambda: (0.0, model.duration)
    far = model.reference(dt=0.01).by_phase.mean[0, :2]
    model.phase_span = unheld
    assert np.linalg.norm(far - first_pos) > 0.05      # m: what the hold prevents
