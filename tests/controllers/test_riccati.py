"""The (risk-sensitive) Riccati recursion, eq. (8)-(9) and (12)-(13), against second derivations."""

import re

import numpy as np
import pytest
import reference_builders as refs
import scipy.linalg

from assistlab import controllers
from assistlab.controllers import weights
from assistlab.controllers.recursion_axes import axis_blocks, riccati_axes
from assistlab.controllers.riccati import RiccatiBreakdown, format_bound, guaranteed_theta

A, B = refs.plant()


def literal_recursion(A, B, Q, R, Su, theta, terminal=None):
    """Eq. (12)-(13) as printed, with explicit inverses (the code never inverts Pi).

    Returns K (T-1, 2, 4), Pi (T, 4, 4) and the breakdown step (or None), found
    from the eigenvalues of Pi^-1 + W.  ``terminal`` is Pi[T-1] (default Q[T-1]).
    """
    T = Q.shape[0]
    Rinv = np.linalg.inv(R)
    Pi = np.empty((T, 4, 4))
    K = np.empty((T - 1, 2, 4))
    Pi[-1] = Q[-1] if terminal is None else terminal
    for k in range(T - 2, -1, -1):
        S = np.linalg.inv(Pi[k + 1]) + B @ Rinv @ B.T + theta * Su[k]
        if np.linalg.eigvalsh(0.5 * (S + S.T))[0] <= 0:
            return K, Pi, k
        X = np.linalg.inv(S)
        K[k] = Rinv @ B.T @ X @ A
        Pi[k] = Q[k] + A.T @ X @ A
    return K, Pi, None


def full_Q(c):
    return c.weights_ if c.weights_.ndim == 3 else np.einsum("ti,ij->tij", c.weights_, np.eye(4))


def rel_steps(a, b):
    axes = tuple(range(1, a.ndim))
    return np.max(np.sqrt(((a - b) ** 2).sum(axes)) / np.sqrt((b ** 2).sum(axes)))


def scipy_terminal(Q_end, sigma_eps_end, theta):
    """The stationary Pi of eq. (13) by scipy's DARE: W = B (R^-1 + theta Sigma_eps) B' = B R_eff^-1 B'."""
    R_eff = np.linalg.inv(np.eye(2) + theta * sigma_eps_end)
    return scipy.linalg.solve_discrete_are(A, B, Q_end, R_eff)


@pytest.mark.parametrize("terminal", ["dare", "paper"])
@pytest.mark.parametrize("theta", [0.0, -2e-3, 2e-3])
@pytest.mark.parametrize("full", [False, True])
def test_plan_matches_the_printed_equations(theta, full, terminal):
    ref = refs.random_reference(400, seed=1, correlation=0.4 if full else 0.0, force_correlation=0.3 if full else 0.0)
    name = "risk-neutral" if theta == 0 else ("risk-averse" if theta < 0 else "risk-seeking")
    c = controllers.get(name, theta=None if theta == 0 else theta, full_covariance=full,
                        terminal=terminal).plan(A, B, refs.DT, ref)
    sigma_eps = ref.force_cov if full else np.einsum("tii->ti", ref.force_cov)[:, :, None] * np.eye(2)
    Su = B @ sigma_eps @ B.T                      # Sigma_u = B Sigma_eps B'
    Q = full_Q(c)
    P_end = scipy_terminal(Q[-1], sigma_eps[-1], theta)
    K, Pi, step = literal_recursion(A, B, Q, np.eye(2), Su, theta, P_end if terminal == "dare" else None)
    assert step is None
    assert c.solver_ == ("direct" if full else "axes")
    assert rel_steps(c.K_, K) < 1e-9
    assert rel_steps(c.Pi_, Pi) < 1e-9
    # past the horizon: the stationary gain of eq. (12) at the last weights, from scipy's Pi
    W_end = B @ B.T + theta * Su[-1]
    K_end = B.T @ np.linalg.inv(np.linalg.inv(P_end) + W_end) @ A
    assert rel_steps(c.K_hold_[None], K_end[None]) < 1e-9


@pytest.mark.parametrize("theta", [0.0, -3e-3, 3e-3])
def test_axis_decoupled_equals_direct(theta):
    ref = refs.random_reference(3000, seed=2)
    name = "risk-neutral" if theta == 0 else ("risk-averse" if theta < 0 else "risk-seeking")
    kw = {} if theta == 0 else {"theta": theta}
    fast = controllers.get(name, **kw).plan(A, B, refs.DT, ref)
    direct = controllers.get(name, solver="direct", **kw).plan(A, B, refs.DT, ref)
    assert (fast.solver_, direct.solver_) == ("axes", "direct")
    assert rel_steps(fast.K_, direct.K_) < 1e-9
    assert rel_steps(fast.Pi_, direct.Pi_) < 1e-9
    # feed-forward: the general per-axis loop against the direct affine recursion
    fast = controllers.get(name, feedforward=True, **kw).plan(A, B, refs.DT, ref)
    direct = controllers.get(name, feedforward=True, solver="direct", **kw).plan(A, B, refs.DT, ref)
    assert rel_steps(fast.K_, direct.K_) < 1e-9
    assert np.abs(fast.ff_ - direct.ff_).max() <= 1e-9 * np.abs(direct.ff_).max()


@pytest.mark.parametrize("solver", ["axes", "direct"])
def test_pi_symmetric_positive_definite(solver):
    ref = refs.random_reference(2000, seed=3)
    c = controllers.get("risk-averse", solver=solver, theta=-2e-3).plan(A, B, refs.DT, ref)   # 0.45 of the closed form
    Pi = c.Pi_
    assert np.array_equal(Pi, np.swapaxes(Pi, 1, 2))
    assert np.linalg.eigvalsh(Pi)[:, 0].min() > 0


def test_mahalanobis_weights_diagonal_default():
    ref = refs.random_reference(50, seed=4, correlation=0.5)
    c = controllers.get("b").plan(A, B, refs.DT, ref)
    var = np.array([[ref.cov[k, i, i] for i in range(4)] for k in range(ref.T)])
    np.testing.assert_allclose(c.weights_, np.array([1e-2, 1e-2, 1e-3, 1e-3]) / var, rtol=1e-14)
    lqr = controllers.get("a").plan(A, B, refs.DT, ref)
    np.testing.assert_array_equal(lqr.weights_, np.tile([1e5, 1e5, 1e4, 1e4], (ref.T, 1)))


def test_mahalanobis_full_covariance_is_symmetric_inverse_sqrt():
    ref = refs.random_reference(30, seed=5, correlation=0.6)
    c = controllers.get("b", full_covariance=True).plan(A, B, refs.DT, ref)
    Q = np.diag([1e-2, 1e-2, 1e-3, 1e-3])
    for k in (0, 13, 29):
        Si = np.real(scipy.linalg.sqrtm(np.linalg.inv(ref.cov[k])))
        np.testing.assert_allclose(c.weights_[k], Si @ Q @ Si, rtol=1e-8, atol=1e-8 * np.abs(Si @ Q @ Si).max())
    # with uncorrelated covariances, the full path gives the diagonal plan
    ref = refs.random_reference(1500, seed=6)
    full = controllers.get("c", full_covariance=True, theta=-2e-3).plan(A, B, refs.DT, ref)
    diag = controllers.get("c", theta=-2e-3).plan(A, B, refs.DT, ref)
    assert rel_steps(full.K_, diag.K_) < 1e-9


@pytest.mark.slow
def test_breakdown_names_the_step_of_the_printed_equations():
    """The paper's terminal cost: the printed recursion from Pi[T-1] = Q[T-1]."""
    ref = refs.random_reference(1000, seed=7, force_peak=25.0)   # breaks down at step 266
    bound = controllers.admissible_theta(A, B, refs.DT, ref, terminal="paper")
    theta = 1.5 * bound
    c = controllers.get("c", theta=theta, terminal="paper")
    with pytest.raises(RiccatiBreakdown) as info:
        c.plan(A, B, refs.DT, ref)
    Q = weights.mahalanobis_diag(ref, 1e-2, 1e-3)
    Su = B @ (np.einsum("tii->ti", ref.force_cov)[:, :, None] * np.eye(2)) @ B.T
    _, _, step = literal_recursion(A, B, np.einsum("ti,ij->tij", Q, np.eye(4)), np.eye(2), Su, theta)
    assert info.value.step == step
    msg = str(info.value)
    m = re.fullmatch(r"theta=(-[0-9.e+-]+) breaks down at step (\d+); admissible theta > (-[0-9.e+-]+)", msg)
    assert m, msg
    assert float(m.group(1)) == pytest.approx(theta, rel=1e-5)
    assert int(m.group(2)) == step
    assert bound <= float(m.group(3)) <= bound * (1 - 1e-3)   # 4 digits, rounded toward zero
    # the direct 4x4 path (Cholesky test) names the same step
    with pytest.raises(RiccatiBreakdown) as info:
        controllers.get("c", theta=theta, solver="direct", terminal="paper").plan(A, B, refs.DT, ref)
    assert info.value.step == step


def test_admissible_bound_brackets_breakdown():
    ref = refs.random_reference(4000, seed=8, force_peak=20.0)
    bound = controllers.admissible_theta(A, B, refs.DT, ref)
    sigma = weights.force_covariance(ref, False)
    assert bound <= guaranteed_theta(np.eye(2), sigma) < 0
    controllers.get("c", theta=bound * (1 - 1e-5)).plan(A, B, refs.DT, ref)
    with pytest.raises(RiccatiBreakdown):
        controllers.get("c", theta=bound * (1 + 1e-4)).plan(A, B, refs.DT, ref)


def test_bound_tends_to_the_closed_form_on_long_horizons():
    """Constant force variance s: R^-1 + theta s > 0 is the infinite-horizon condition."""
    s = 150.0
    assert guaranteed_theta(np.eye(2), np.tile(np.eye(2) * s, (3, 1, 1))) == pytest.approx(-1 / s, rel=1e-14)
    ratios = []
    for T in (2000, 6000, 20000):
        ref = refs.reference(T, 3e-3, np.sqrt(s))
        ratios.append(controllers.admissible_theta(A, B, refs.DT, ref, terminal="paper") * s)
    # the DARE terminal cost is the infinite horizon already: its bound is the closed form (its edge is the
    # terminal's, whatever the horizon: tests/controllers/test_bound.py)
    ref = refs.reference(2000, 3e-3, np.sqrt(s))
    assert controllers.admissible_theta(A, B, refs.DT, ref) * s == pytest.approx(-1.0, rel=1e-6)
    assert all(r < -1 for r in ratios)       # the paper's finite horizons admit more
    assert ratios[0] < ratios[1] < ratios[2] < -1 / 1.1
    # the horizon argument truncates the reference: a shorter horizon admits more
    ref = refs.reference(6000, 3e-3, np.sqrt(s))
    assert controllers.admissible_theta(A, B, refs.DT, ref, horizon=2000, terminal="paper") == \
        pytest.approx(ratios[0] / s, rel=1e-5)


def test_no_force_variance_has_no_bound():
    ref = refs.reference(500, 3e-3, 0.0)
    assert controllers.admissible_theta(A, B, refs.DT, ref) == -np.inf
    c = controllers.get("c", theta=-10.0).plan(A, B, refs.DT, ref)
    b = controllers.get("b").plan(A, B, refs.DT, ref)
    np.testing.assert_array_equal(c.K_, b.K_)


def test_format_bound_rounds_toward_zero():
    assert format_bound(-0.0057093811) == "-0.005709"
    assert format_bound(-1.23456e-7) == "-1.234e-07"
    assert float(format_bound(-0.99999)) >= -0.99999


def test_guaranteed_theta_with_full_R_and_correlated_force():
    R = np.array([[2.0, 0.5], [0.5, 1.0]])
    sig = np.array([[[100.0, 30.0], [30.0, 50.0]], [[10.0, 0.0], [0.0, 10.0]]])
    lam = max(np.linalg.eigvals(R @ s).real.max() for s in sig)   # eig(R S) = eig(R^1/2 S R^1/2)
    assert guaranteed_theta(R, sig) == pytest.approx(-1 / lam, rel=1e-12)


def test_guaranteed_theta_closed_form_equals_eigvalsh():
    """The 2x2 closed form against LAPACK on random SPD R and force covariances (and a 3x3 R)."""
    rng = np.random.default_rng(11)
    for _ in range(5):
        G = rng.normal(size=(2, 2))
        R = G @ G.T + 0.1 * np.eye(2)
        F = rng.normal(scale=10.0, size=(200, 2, 2))
        sig = F @ np.swapaxes(F, 1, 2)
        lam, V = np.linalg.eigh(R)
        Rh = (V * np.sqrt(lam)) @ V.T
        lmax = np.linalg.eigvalsh(Rh @ sig @ Rh)[:, -1].max()
        assert guaranteed_theta(R, sig) == pytest.approx(-1 / lmax, rel=1e-12)
    R3 = np.diag([1.0, 2.0, 4.0])
    sig3 = np.tile(np.diag([3.0, 1.0, 2.0]), (4, 1, 1))
    assert guaranteed_theta(R3, sig3) == pytest.approx(-1 / 8.0, rel=1e-14)


def test_a_general_per_axis_plant_plans_on_the_axes_as_the_direct_recursion_does():
    """A plant with b1 != 0 and a21 != 0 (a spring, zero-order hold) still decouples x and y."""
    dt, M, D, k = refs.DT, 40.0, 90.0, 200.0
    Ac = np.array([[0.0, 1.0], [-k / M, -D / M]])
    Bc = np.array([[0.0], [1.0 / M]])
    E = scipy.linalg.expm(np.block([[Ac, Bc], [np.zeros((1, 3))]]) * dt)
    Ad, bd = E[:2, :2], E[:2, 2]
    A4 = np.zeros((4, 4))
    B4 = np.zeros((4, 2))
    for ax, (ip, iv) in enumerate(((0, 2), (1, 3))):
        A4[np.ix_([ip, iv], [ip, iv])] = Ad
        B4[[ip, iv], ax] = bd
    assert bd[0] != 0 and Ad[1, 0] != 0
    ref = refs.random_reference(1500, seed=9)
    fast = controllers.get("c", theta=-2e-3).plan(A4, B4, dt, ref)
    direct = controllers.get("c", theta=-2e-3, solver="direct").plan(A4, B4, dt, ref)
    assert fast.solver_ == "axes"
    assert rel_steps(fast.K_, direct.K_) < 1e-9
    assert rel_steps(fast.Pi_, direct.Pi_) < 1e-9


def test_axes_equal_the_printed_recursion_with_a_terminal_cost():
    """Both axes against eq. (12)-(13) with explicit inverses, from a given Pi[T-1] (the 'dare' terminal's path)."""
    T = 400
    rng = np.random.default_rng(11)
    q = np.column_stack([rng.uniform(1e2, 1e3, (T, 2)), rng.uniform(1.0, 5.0, (T, 2))])
    s = rng.uniform(0.1, 2.0, (T, 2))
    theta = -20.0                       # w = 1/r + theta s from 100 - 40 to 100 - 2: risk-averse
    PT = np.diag(q[-1]) * 3.0
    PT[0, 2] = PT[2, 0] = 0.4
    A2, B2, R2 = axis_blocks(A, B, np.eye(2) * 1e-2)
    sol = riccati_axes(A2, B2, R2, q, s, theta, terminal=PT)
    Q = np.einsum("ti,ij->tij", q, np.eye(4))
    Su = B @ (s[:, :, None] * np.eye(2)) @ B.T
    K, Pi, step = literal_recursion(A, B, Q, np.eye(2) * 1e-2, Su, theta, terminal=PT)
    assert step is None
    np.testing.assert_allclose(sol.K, K, rtol=1e-9, atol=1e-12 * np.abs(K).max())
    np.testing.assert_allclose(sol.Pi, Pi, rtol=1e-9, atol=1e-12 * np.abs(Pi).max())
