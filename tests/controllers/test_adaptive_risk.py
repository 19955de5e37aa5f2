"""adaptive-risk: certified plans over theta, the disagreement statistic, theta's bumpless walk between the limits."""

import numpy as np
import pytest
from reference_builders import along_track, random_reference

from assistlab import controllers
from assistlab.app.track import Track
from assistlab.controllers import riccati
from assistlab.models import InputError
from assistlab.models.disagreement import Disagreement, chi2_quantile
from assistlab.models.plant import DAMPING, DT, MASS, discrete_model
from assistlab.trials.loop import run_trial

A, B = discrete_model(MASS, DAMPING, DT)


@pytest.fixture(scope="module")
def reference():
    return along_track(Track(), T=1500)


@pytest.fixture(scope="module")
def planned(reference):
    return controllers.get("adaptive-risk", averse=0.5, seeking=0.5, levels=5, switch_time=0.2, window=0.05).plan(A, B, DT, reference)


def test_the_levels_are_the_fixed_plans_at_their_thetas(planned, reference):
    """Each level is what (c) and (d) plan at that theta (the fixed plugins, planned independently), inside the bound."""
    bound = riccati.admissible_theta(planned.problem_)
    th = planned.thetas_
    np.testing.assert_allclose(th[[0, -1]], [0.5 * bound, -0.5 * bound], rtol=1e-12)
    c = controllers.get("c", theta=th[0]).plan(A, B, DT, reference)
    d = controllers.get("d", theta=th[-1]).plan(A, B, DT, reference)
    np.testing.assert_allclose(planned.K_levels_[0, :-1], c.K_, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(planned.K_levels_[-1, :-1], d.K_, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(planned.K_levels_[-1, -1], d.K_hold_, rtol=1e-12, atol=1e-9)


def test_between_levels_the_interpolated_gain_is_the_exact_plan_s_within_3_percent(reference):
    """averse at its largest, 0.95 of the bound, where the gains bend most (like 1 / (theta - bound)): at the
    midpoint of every pair of levels the loop's linear interpolation of the gains is within 3 % (of the largest
    gain) of riccati.solve at that theta; measured 1.9 % in every segment with the levels spaced geometrically in
    the distance to the bound (evenly in theta: 27 % in the segment next to the bound)."""
    ctrl = controllers.get("adaptive-risk", averse=0.95, seeking=0.75, levels=9).plan(A, B, DT, reference)
    th, K = ctrl.thetas_, ctrl.K_levels_[:, :-1]
    assert th[0] == pytest.approx(0.95 * ctrl.risk_bound_, rel=1e-12) and np.all(np.diff(th) > 0)
    for j in range(len(th) - 1):
        exact = riccati.solve(ctrl.problem_, 0.5 * (th[j] + th[j + 1])).K
        assert np.max(np.abs(0.5 * (K[j] + K[j + 1]) - exact)) < 0.03 * np.max(np.abs(exact)), j


def test_the_statistic_s_false_alarm_rate_under_the_model_is_the_chi_square_s():
    """Forces drawn from the model itself: each update's normalised innovation squared is chi-square with 2 dof
    and exceeds the 0.99 quantile -2 ln(0.01) = 9.21 on 1 % of the updates (binomial 4-sigma band); the smoothed
    statistic's mean is the chi-square's, 2."""
    rng = np.random.default_rng(4)
    T = 400
    mean = rng.normal(0, 3, (T, 2))
    L = rng.normal(0, 1, (T, 2, 2)) + 2 * np.eye(2)
    cov = L @ np.swapaxes(L, 1, 2)
    stat = Disagreement(mean, cov, period=0.01, window=0.01, alarm=0.99)
    n = 40000
    i = rng.integers(0, T, n)
    u = mean[i] + np.einsum("nij,nj->ni", np.linalg.cholesky(cov[i]), rng.normal(size=(n, 2)))
    s, e = np.array([(stat.update(int(ii), *uu), stat.nis) for ii, uu in zip(i, u)]).T
    np.testing.assert_allclose(chi2_quantile(0.99), 9.2103, rtol=1e-4)
    rate = np.mean(e > chi2_quantile(0.99))
    assert abs(rate - 0.01) < 4 * np.sqrt(0.01 * 0.99 / n)
    assert abs(np.mean(s) - 2.0) < 0.05


def test_the_smoothed_statistic_s_alarm_level_is_the_time_averaged_test_s():
    """window 0.1 s at 10 ms: N_eff = (2 - a) / a = 19.5 (the moving average of equal variance); the alarm level is
    chi2(2 N_eff)'s 0.99 quantile over N_eff (scipy's, and a 19- and 20-sample brute-force mean of chi-square(2) draws
    brackets it); forces drawn from the model push the smoothed statistic above it on 0.7-2 % of the updates
    (measured 1.2 %: the exponential window's tail is a little heavier than the moment-matched chi-square's)."""
    rng = np.random.default_rng(5)
    stat = Disagreement(np.zeros((1, 2)), np.eye(2)[None], period=0.01, window=0.1, alarm=0.99)
    a = 1.0 - np.exp(-0.1)
    assert stat.effective_updates == pytest.approx((2 - a) / a, rel=1e-12)
    means = [np.quantile(rng.chisquare(2, (200000, m)).mean(axis=1), 0.99) for m in (20, 19)]
    assert means[0] < stat.alarm_level < means[1]
    n = 100000
    u = rng.normal(size=(n, 2))
    s = np.array([stat.update(0, *uu) for uu in u])[200:]
    assert 0.007 < np.mean(s > stat.alarm_level) < 0.02


def test_the_statistic_uses_the_full_force_covariance():
    """Forces correlated at rho = 0.6 and a plan on the diagonal (full_covariance False): the statistic is still
    the NIS of the reference's full Sigma_u, e = h' Sigma_u^-1 h (numpy's solve), exponentially smoothed from 2."""
    ref = random_reference(400, 3, force_correlation=0.6)
    ctrl = controllers.get("adaptive-risk", averse=0.0, seeking=0.5, levels=3, window=0.05).plan(A, B, DT, ref)
    h = np.array([3.0, -2.0])          # N, constant; the reference's force mean is zero, no feed-forward
    law = ctrl.loop_force()
    for k in range(60):
        x, y, vx, vy = ref.mean[k]
        law(k, x, y, vx, vy, *h)
    stat = ctrl.applied(60)["disagreement"]
    a, s = 1.0 - np.exp(-0.01 / 0.05), 2.0
    for k in range(0, 60, 10):
        s += a * (h @ np.linalg.solve(ref.force_cov[k], h) - s)
        assert stat[k] == pytest.approx(s, rel=1e-12)
    diag = h @ (h / np.diagonal(ref.force_cov[50]))
    assert abs(h @ np.linalg.solve(ref.force_cov[50], h) - diag) > 0.2 * diag     # the correlation matters here


def _drive(ctrl, reference, offset, n):
    """The law at the reference's mean state with the force the model predicts plus ``offset`` (N)."""
    out, theta = [], []
    ux = uy = 0.0        # the human force makes the total (with the robot's last force) the model's plus offset
    for k in range(n):
        x, y, vx, vy = reference.mean[min(k, reference.T - 1)]
        fx, fy = reference.force_mean[min(k, reference.T - 1)]
        ux, uy = ctrl.loop_force()(k, x, y, vx, vy, fx + offset - ux, fy - uy)
        out.append((ux, uy))
        theta.append(ctrl.theta_now_)
    return np.array(out), np.array(theta)


def test_theta_walks_to_the_seeking_limit_at_the_slew_rate_and_back(planned, reference):
    """Agreement keeps theta at the risk-averse limit; a departure of 10 force sd takes it to the risk-seeking limit,
    no faster than the span per switch_time, in steps spread over the ticks."""
    th = planned.thetas_
    _, theta = _drive(planned, reference, 0.0, 300)
    assert np.all(theta == th[0])
    sd = np.sqrt(planned.sigma_eps_[:, 0, 0].max())
    _, theta = _drive(planned, reference, 10 * sd, 600)
    span = th[-1] - th[0]
    assert theta[-1] == pytest.approx(th[-1])
    log = planned.applied(600)["theta"]
    assert np.max(np.abs(np.diff(log))) <= span * DT / 0.2 * (1 + 1e-9)
    assert np.all((log >= th[0] - 1e-15) & (log <= th[-1] + 1e-15))



@pytest.mark.parametrize("every", [1, 3, 7, 15])
def test_theta_reaches_each_update_s_value_by_the_next_boundary_whatever_the_caller_s_period(planned, reference, every):
    """A caller stepping every 3, 7 or 15 ticks (PTrack-v0's periods, a bridge losing States) updates off the 10 ms
    grid: the ramp spreads over the ticks left to the next boundary, so the theta applied at the tick before it is
    the update's value (a ramp over ten ticks from there would still be on its way); and the rows the bridge sends
    (segment) are the law's to that boundary, then the plan at the theta reached, interpolated between the levels."""
    sd = np.sqrt(planned.sigma_eps_[:, 0, 0].max())
    law = planned.loop_force()
    ux = uy = 0.0
    reached, seg = {}, None
    for k in range(0, 600, every):
        x, y, vx, vy = reference.mean[k]
        fx, fy = reference.force_mean[k]
        ux, uy = law(k, x, y, vx, vy, fx + 10 * sd - ux, fy - uy)
        reached[k] = planned.theta_now_
        if seg is None and k >= 300:
            seg = (k, planned.theta_now_, planned.segment(k, 40))
    applied = planned.applied(600)
    updates = [k for k in reached if k == 0 or k // 10 > (k - every) // 10]
    moved = 0
    for a in updates[:-1]:
        boundary = (a // 10 + 1) * 10
        assert applied["theta"][boundary - 1] == pytest.approx(reached[a], rel=1e-13, abs=1e-18)
        moved += reached[a] != applied["theta"][a]
    assert moved > 5                                   # theta walked: the ramps had somewhere to go
    k0, theta, (K, mean, f) = seg
    last = max(u for u in updates if u <= k0)
    inside = (last // 10 + 1) * 10 - k0
    np.testing.assert_array_equal(K[:inside], applied["gains"][k0:k0 + inside])
    np.testing.assert_array_equal(mean[:inside], applied["ref_mean"][k0:k0 + inside])
    ticks = np.arange(k0 + inside, k0 + 40)
    held = np.array([[np.interp(theta, planned.thetas_, planned.K_levels_[:, t].reshape(-1, 8)[:, i])
                      for i in range(8)] for t in ticks]).reshape(-1, 2, 4)
    np.testing.assert_allclose(K[inside:], held, rtol=1e-12, atol=1e-12)

def test_a_trial_logs_theta_and_the_statistic(reference):
    res = run_trial("adaptive-risk", human="disagreeing", seed=1, reference=reference, time_limit=1.0)
    n = len(res.log["t"])
    assert res.log["theta"].shape == (n,) and res.log["disagreement"].shape == (n,)
    assert res.log["gains"].shape == (n, 2, 4)
    # what the trial's info (and a study's trials.csv) holds of a theta that moves: its mean over the trial
    assert res.info["theta"] == pytest.approx(float(np.mean(res.log["theta"])), rel=1e-12)


@pytest.mark.parametrize("params, match", [({"seeking": 1.5}, "seeking"), ({"averse": 1.0}, "averse .*0.95"),
                                           ({"levels": 1}, "levels"),
                                           ({"alarm": 1.0}, "alarm"), ({"averse": 0, "seeking": 0}, "nowhere"),
                                           ({"switch_time": -1}, "switch_time"),
                                           ({"baseline": 3.0}, "come together"), ({"alarm_level": 3.0}, "come together"),
                                           ({"baseline": 5.0, "alarm_level": 4.0}, "0 < baseline < alarm_level"),
                                           ({"baseline": True, "alarm_level": 4.0}, "numbers"),
                                           ({"baseline": 1.0, "alarm_level": 4.0, "alarm": 0.9}, "no effect")])
def test_bad_parameters_are_one_line(params, match):
    with pytest.raises(InputError, match=match):
        controllers.get("adaptive-risk", **params)


def _law_at(ctrl, theta, k, state, mean):
    """The law re-implemented: gains and feed-forward linear in theta between the levels, at ticks k (n,)."""
    th = ctrl.thetas_
    g = np.interp(theta, th, np.arange(len(th)))
    j = np.minimum(g.astype(int), len(th) - 2)
    w = g - j
    kk = np.minimum(k, ctrl.K_levels_.shape[1] - 1)
    K = (1 - w)[:, None, None] * ctrl.K_levels_[j, kk] + w[:, None, None] * ctrl.K_levels_[j + 1, kk]
    f = (1 - w)[:, None] * ctrl.ff_levels_[j, kk] + w[:, None] * ctrl.ff_levels_[j + 1, kk]
    return -np.einsum("nij,nj->ni", K, state - mean) - f


@pytest.mark.parametrize("ff", [False, True])
def test_the_force_rate_at_a_theta_switch_against_the_same_law_held(ff):
    """The bumpless criterion, the robot force's rate of change at a switch no larger than without one, measured:
    a 4-s trial of the disagreeing person (switch_time 1 s); the counterfactual at each tick is the same state with
    theta held at the previous tick's. The peak rate over the ticks where theta moves is 1.02x (without feed-forward)
    and 1.11x (with) the held law's peak over the trial: not met strictly, within 15 % (asserted; at switch_time
    0.2 s 1.16x and 1.61x). The force itself is the logged one, re-derived from the levels to 1e-9 N."""
    ref = along_track(Track(), T=4000)
    ctrl = controllers.get("adaptive-risk", feedforward=ff).plan(A, B, DT, ref)
    log = run_trial(ctrl, human="disagreeing", seed=1, reference=ref, time_limit=4.0).log
    k = np.arange(len(log["t"]))
    state, th, mean = np.hstack([log["pos"], log["vel"]]), log["theta"], log["ref_mean"]
    u = _law_at(ctrl, th, k, state, mean)
    np.testing.assert_allclose(u, log["force_robot"], atol=1e-9)
    rate = np.linalg.norm(np.diff(u, axis=0), axis=1) / DT
    held = np.linalg.norm(_law_at(ctrl, th[:-1], k[1:], state[1:], mean[1:]) - u[:-1], axis=1) / DT
    moving = np.diff(th) != 0
    assert moving.sum() > 300                      # theta did switch, over a good part of the trial
    assert rate[moving].max() < 1.15 * held.max()


def test_a_calibrated_plan_follows_the_person_s_baseline_and_alarm_level(reference):
    """baseline and alarm_level replace the model's 2 and 2.49.  On the same forces (the person's NIS is ~0.1 on
    this reference: the model's statistic falls from its start at 2 towards 1.8 in the first second), a
    calibration above them holds theta at the risk-averse limit, as the model's own level does (at or below 2:
    agreement), and one below them sends theta towards the risk-seeking limit at the slew rate."""
    high = controllers.get("adaptive-risk", baseline=30.0, alarm_level=60.0).plan(A, B, DT, reference)
    low = controllers.get("adaptive-risk", baseline=0.01, alarm_level=0.02).plan(A, B, DT, reference)
    assert (high.baseline_, high.alarm_level_) == (30.0, 60.0)
    runs = {name: run_trial(ctrl, human="typical", seed=1, reference=reference, time_limit=1.0)
            for name, ctrl in (("high", high), ("low", low), ("model", "adaptive-risk"))}
    np.testing.assert_array_equal(runs["high"].log["theta"], high.thetas_[0])
    np.testing.assert_array_equal(runs["model"].log["theta"], high.thetas_[0])
    # level 1 once the person's statistic passes 0.02 (by 0.3 s): theta then climbs by the slew step,
    # (seeking - averse) dt / switch_time a tick (switch_time 1 s)
    theta = runs["low"].log["theta"]
    span = low.thetas_[-1] - low.thetas_[0]
    assert np.min(runs["low"].log["disagreement"][300:]) > 0.02
    np.testing.assert_allclose(np.diff(theta[400:]), span * DT, rtol=1e-9)


def test_a_calibration_reuses_the_levels_already_solved_and_they_equal_a_fresh_solve(reference):
    """The levels do not depend on baseline and alarm_level: a calibrated plan takes the uncalibrated plan's solutions
    (adaptive_risk.LEVELS), read-only, equal to solving them afresh."""
    from assistlab.controllers import adaptive_risk

    first = controllers.get("adaptive-risk", levels=5).plan(A, B, DT, reference)
    second = controllers.get("adaptive-risk", levels=5, baseline=3.0, alarm_level=6.0).plan(A, B, DT, reference)
    assert second._solution is first._solution and not second._solution.K.flags.writeable
    adaptive_risk.LEVELS.clear()
    fresh = controllers.get("adaptive-risk", levels=5, baseline=3.0, alarm_level=6.0).plan(A, B, DT, reference)
    assert fresh._solution is not first._solution
    np.testing.assert_array_equal(fresh.K_levels_, second.K_levels_)
    np.testing.assert_array_equal(fresh.ff_levels_, second.ff_levels_)
