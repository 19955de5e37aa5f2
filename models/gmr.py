"""Gaussian mixture regression on a scalar input (time), Calinon-style moment matching.

Given a mixture of K joint Gaussians over ``[s, o]`` (a scalar input ``s``, here
time, and an output ``o`` of dimension O) with weights ``pi_k``, the conditional
``p(o | s)`` is a mixture of the conditionals of the components:

``h_k(s) = pi_k N(s | mu_s,k, S_ss,k) / sum_j pi_j N(s | mu_s,j, S_ss,j)``

``m_k(s) = mu_o,k + S_os,k / S_ss,k (s - mu_s,k)``,
``C_k = S_oo,k - S_os,k S_so,k / S_ss,k``

and we match its first two moments (law of total covariance):

``mean(s) = sum_k h_k m_k(s)``,
``cov(s)  = sum_k h_k C_k + sum_k h_k (m_k - mean)(m_k - mean)'``.

Both terms are symmetric positive semi-definite (a Schur complement of a positive
definite matrix, and a weighted sum of outer products), so ``cov`` is too; we
form the second term from the deviations rather than as ``E[m m'] - mean mean'``
so that rounding cannot make it indefinite.  The paper cites this retrieval for
its "smooth generalized trajectory and heteroscedastic variances" (Sec. IV, [20]).
"""

from __future__ import annotations

import numpy as np
from scipy.special import logsumexp


def condition_on_input(priors, means, covars, s, *, chunk: int = 2048):
    """Moments of ``p(o | s)`` of a Gaussian mixture over ``[s, o]`` at many inputs.

    Parameters
    ----------
    priors : ndarray (K,)
        Component weights (any positive scale; normalised here).
    means : ndarray (K, 1 + O)
        Component means, input first.
    covars : ndarray (K, 1 + O, 1 + O)
        Component covariances, symmetric positive definite.
    s : ndarray (T,)
        Inputs to condition on.
    chunk : int
        Inputs processed at once (bounds the (chunk, K, O) temporaries).

    Returns
    -------
    mean : ndarray (T, O)
    cov : ndarray (T, O, O)
        Symmetric positive semi-definite.
    """
    priors = np.asarray(priors, dtype=float)
    means = np.asarray(means, dtype=float)
    covars = np.asarray(covars, dtype=float)
    s = np.atleast_1d(np.asarray(s, dtype=float))
    K, D = means.shape
    O = D - 1
    mu_s, var_s = means[:, 0], covars[:, 0, 0]
    mu_o, c_os, c_oo = means[:, 1:], covars[:, 1:, 0], covars[:, 1:, 1:]
    slope = c_os / var_s[:, None]                                         # (K, O)
    c_cond = c_oo - c_os[:, :, None] * c_os[:, None, :] / var_s[:, None, None]
    c_cond = 0.5 * (c_cond + np.swapaxes(c_cond, 1, 2))
    c_cond_flat = c_cond.reshape(K, O * O)
    with np.errstate(divide="ignore"):
        log_prior = np.log(priors / priors.sum())
    log_norm = log_prior - 0.5 * np.log(2.0 * np.pi * var_s)              # (K,)

    T = s.shape[0]
    mean = np.empty((T, O))
    cov = np.empty((T, O, O))
    for start in range(0, T, chunk):
        ds = s[start:start + chunk, None] - mu_s[None, :]                 # (t, K)
        log_h = log_norm[None, :] - 0.5 * ds**2 / var_s[None, :]
        h = np.exp(log_h - logsumexp(log_h, axis=1, keepdims=True))       # (t, K)
        m_k = mu_o[None, :, :] + slope[None, :, :] * ds[:, :, None]       # (t, K, O)
        m = np.einsum("tk,tko->to", h, m_k)
        dev = m_k - m[:, None, :]
        between = np.matmul(np.swapaxes(h[:, :, None] * dev, 1, 2), dev)  # (t, O, O)
        c = (h @ c_cond_flat).reshape(-1, O, O) + between
        mean[start:start + chunk] = m
        cov[start:start + chunk] = 0.5 * (c + np.swapaxes(c, 1, 2))
    return mean, cov
