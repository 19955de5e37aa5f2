"""The recursion of :mod:`assistlab.controllers.recursion` for a plant whose x and y axes decouple.

When A, B, R, Q[k] and Sigma_eps[k] are all block diagonal over the x and y
axes (the paper's setting, diagonal covariances), the 4x4 recursion of eq.
(12)-(13) is two independent 2x2 recursions whose ``W = w b b'`` is rank one
(``w = 1/r + theta s[k]``), written here in scalar closed form.  The pass is
sequential in k, so it is compiled (:func:`compiled_pass`: numba, ``cache=True``, compiled once
per installation, then loaded): some 40x faster than the same loop over Python floats, and
bit for bit the same numbers (IEEE doubles, no fast-math;
``tests/controllers/test_recursion_axes.py`` runs the same source interpreted).  Equal
to :func:`~assistlab.controllers.recursion.riccati_direct` to rounding (``assistlab verify``).
"""

from __future__ import annotations

import functools
import warnings

import numpy as np

from assistlab.controllers.breakdown import RiccatiBreakdown
from assistlab.controllers.recursion import RiccatiSolution

#: the x and y axes in the state [x, y, vx, vy] and in the input [ux, uy]
AXIS_STATES = ((0, 2), (1, 3))


def axis_blocks(A, B, R) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Per-axis blocks ``(A2 (2,2,2), b2 (2,2), r (2,))`` if A, B, R decouple x from y, else None."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    R = np.asarray(R, dtype=float)
    if A.shape != (4, 4) or B.shape != (4, 2) or R.shape != (2, 2):
        return None
    if R[0, 1] != 0.0 or R[1, 0] != 0.0:
        return None
    A2 = np.empty((2, 2, 2))
    b2 = np.empty((2, 2))
    for ax, idx in enumerate(AXIS_STATES):
        other = AXIS_STATES[1 - ax]
        if np.any(A[np.ix_(idx, other)] != 0.0) or np.any(B[list(idx), 1 - ax] != 0.0):
            return None
        A2[ax] = A[np.ix_(idx, idx)]
        b2[ax] = B[list(idx), ax]
    return A2, b2, np.diag(R).copy()


def axis_pass(a, b, r, qp, qv, s, theta, c, end, gains, cost, ff, lin):
    """One axis: the 2x2 recursion with the rank-one ``W = (1/r + theta s[k]) b b'``, eq. (12)-(13).

    Parameters
    ----------
    a : ndarray, shape (2, 2)
        The axis's state matrix on ``[pos, vel]``.
    b : ndarray, shape (2,)
        Its input vector.
    r : float
        Its input weight.
    qp, qv, s : ndarray, shape (T,)
        Position weight, velocity weight, force variance (N^2).
    theta : float
        N^-2.
    c : ndarray, shape (T-1, 2) or (0, 2)
        The affine drift ``[pos, vel]`` (no rows: none, and ``ff, lin`` are not written).
    end : ndarray, shape (3,)
        The terminal ``(p11, p12, p22)``.
    gains : ndarray, shape (T-1, 2)
        Out: ``K[k] = (k_pos, k_vel)``.
    cost : ndarray, shape (T, 3)
        Out: ``Pi[k] = (p11, p12, p22)``.
    ff : ndarray, shape (T-1,)
        Out (affine): the feed-forward ``f[k]``, N.
    lin : ndarray, shape (T, 2)
        Out (affine): the linear cost-to-go ``s[k]``.

    Returns
    -------
    int
        -1, or the step ``k`` where ``1 + w b' Pi[k+1] b`` is not positive (the breakdown).
    """
    rinv = 1.0 / r
    T = qp.shape[0]
    a11, a12, a21, a22 = a[0, 0], a[0, 1], a[1, 0], a[1, 1]
    b1, b2 = b[0], b[1]
    affine = c.shape[0] > 0
    p11, p12, p22 = end[0], end[1], end[2]
    cost[T - 1, 0], cost[T - 1, 1], cost[T - 1, 2] = p11, p12, p22
    s1 = s2 = 0.0
    if affine:
        lin[T - 1, 0] = lin[T - 1, 1] = 0.0
    for k in range(T - 2, -1, -1):
        w = rinv + theta * s[k] if theta != 0.0 else rinv
        u1 = p11 * b1 + p12 * b2            # Pi b
        u2 = p12 * b1 + p22 * b2
        d = 1.0 + w * (b1 * u1 + b2 * u2)   # 1 + w b'Pi b: Pi^-1 + W > 0 iff d > 0
        if not d > 0.0:
            return k
        g = w / d
        m11 = p11 - g * u1 * u1             # M = Pi - w/d (Pi b)(Pi b)'
        m12 = p12 - g * u1 * u2
        m22 = p22 - g * u2 * u2
        rd = rinv / d                       # K = R^-1 b'M A = (Pi b)' A / (r d)
        gains[k, 0] = rd * (u1 * a11 + u2 * a21)
        gains[k, 1] = rd * (u1 * a12 + u2 * a22)
        n11 = m11 * a11 + m12 * a21
        n12 = m11 * a12 + m12 * a22
        n21 = m12 * a11 + m22 * a21
        n22 = m12 * a12 + m22 * a22
        if affine:
            g1 = p11 * c[k, 0] + p12 * c[k, 1] + s1   # Pi c + s
            g2 = p12 * c[k, 0] + p22 * c[k, 1] + s2
            bg = b1 * g1 + b2 * g2
            h1 = g1 - g * u1 * bg             # (I + Pi W)^-1 (Pi c + s), Sherman-Morrison
            h2 = g2 - g * u2 * bg
            ff[k] = rd * bg
            s1 = lin[k, 0] = a11 * h1 + a21 * h2
            s2 = lin[k, 1] = a12 * h1 + a22 * h2
        p11 = cost[k, 0] = qp[k] + a11 * n11 + a21 * n21
        p12 = cost[k, 1] = a11 * n12 + a21 * n22
        p22 = cost[k, 2] = qv[k] + a12 * n12 + a22 * n22
    return -1


@functools.cache
def compiled_pass():
    """:func:`axis_pass` compiled (numba, no fast-math: the same IEEE doubles) and loaded, once per process.

    numba is imported here, at a process's first pass, not with the module: a process that never
    solves (a report, the recorder, a device emulator) does not pay its ~0.3 s import and the ~0.3 s
    load of the compiled code from numba's on-disk cache, which one pass over two steps does here
    (so that a pool forked after this call inherits the loaded code).

    Returns
    -------
    numba dispatcher
        Called as :func:`axis_pass`.
    """
    import numba  # a third-party library, not a project module (docs/development/architecture.md)

    try:
        fn = numba.njit(cache=True, nogil=True)(axis_pass)
    except RuntimeError as exc:
        # numba found no writable cache directory (a read-only installation and home); the same machine code,
        # compiled in this process (~1 s, at the pass below) instead of loaded
        if "no locator available" not in str(exc):
            raise
        warnings.warn("numba has no writable cache directory for the compiled Riccati pass (set NUMBA_CACHE_DIR): "
                      "it is compiled in every process that plans (~1 s)", RuntimeWarning, stacklevel=2)
        fn = numba.njit(nogil=True)(axis_pass)
    one, two = np.ones(2), np.ones((2, 2))
    fn(np.eye(2), one, 1.0, one, one, one, 0.0, np.empty((0, 2)), np.ones(3), np.empty((1, 2)), np.empty((2, 3)),
       np.empty(1), two)
    return fn


def riccati_axes(A2, b2, r, q, s=None, theta: float = 0.0, c=None, terminal=None) -> RiccatiSolution:
    """The recursion for a plant whose x and y axes decouple, as two 2x2 recursions.

    Parameters
    ----------
    A2 : ndarray, shape (2, 2, 2)
        Per-axis state matrices (x, then y), acting on ``[pos, vel]``.
    b2 : ndarray, shape (2, 2)
        Per-axis input vectors.
    r : ndarray, shape (2,)
        Per-axis input weights (diagonal of R).
    q : ndarray, shape (T, 4)
        Diagonal state weights ``[qx, qy, qvx, qvy]``.
    s : ndarray, shape (T, 2), optional
        Diagonal force variances ``Sigma_eps[k]``, N^2 (``Sigma_u = B Sigma_eps B'``).
    theta : float
    c : ndarray, shape (T-1, 4), optional
        Affine drift, for the feed-forward.
    terminal : ndarray, shape (4, 4), optional
        Terminal cost ``Pi[T-1]``, block diagonal over the axes (entries
        coupling x and y are ignored); default ``diag(q[T-1])``.

    Returns
    -------
    RiccatiSolution
        With 4x4 ``Pi`` (assembled on first access) and (2, 4) ``K`` from the axes.

    Raises
    ------
    RiccatiBreakdown
        Where ``Pi[k+1]^-1 + W[k]`` is not positive definite on an axis (the first such ``k`` of the
        backward pass, the larger of the two axes'), or the cost-to-go is not finite.
    ValueError
        An array of the wrong shape, or ``T < 2``.
    """
    q = np.asarray(q, dtype=float)
    T = q.shape[0]
    if T < 2:
        raise ValueError("the horizon needs at least 2 steps")
    A2 = np.asarray(A2, dtype=float)
    b2 = np.asarray(b2, dtype=float)
    r = np.asarray(r, dtype=float)
    theta = float(theta)
    if s is None:
        theta = 0.0
        s = np.zeros((T, 2))
    s = np.asarray(s, dtype=float)
    affine = c is not None
    c = np.asarray(c, dtype=float) if affine else None
    PT = None if terminal is None else np.asarray(terminal, dtype=float)
    # the compiled pass reads what it is given without bounds checks: the shapes are checked here
    for name, a, shape in (("A2", A2, (2, 2, 2)), ("b2", b2, (2, 2)), ("r", r, (2,)), ("q", q, (T, 4)),
                           ("s", s, (T, 2)), ("c", c, (T - 1, 4)), ("terminal", PT, (4, 4))):
        if a is not None and a.shape != shape:
            raise ValueError(f"riccati_axes: {name} has shape {a.shape}, expected {shape}")
    K = np.zeros((T - 1, 2, 4))
    costs = np.empty((2, T, 3))
    gains = np.empty((2, T - 1, 2))
    ff, lin = np.empty((2, T - 1)), np.empty((2, T, 2))
    steps = []
    for ax, (ip, iv) in enumerate(AXIS_STATES):
        if PT is None:
            end = np.array([q[T - 1, ip], 0.0, q[T - 1, iv]])
        else:
            end = np.array([PT[ip, ip], 0.5 * (PT[ip, iv] + PT[iv, ip]), PT[iv, iv]])
        drift = np.ascontiguousarray(c[:, [ip, iv]]) if affine else np.empty((0, 2))
        steps.append(compiled_pass()(np.ascontiguousarray(A2[ax]), np.ascontiguousarray(b2[ax]), float(r[ax]),
                                     np.ascontiguousarray(q[:, ip]), np.ascontiguousarray(q[:, iv]),
                                     np.ascontiguousarray(s[:, ax]), theta, drift, end, gains[ax], costs[ax], ff[ax],
                                     lin[ax]))
    if max(steps) >= 0:        # the backward pass meets the larger k first, whichever axis it is on
        raise RiccatiBreakdown(theta, int(max(steps)))
    # a cost that stops being finite at some k > 0 makes d NaN at the next step (a breakdown above): row 0 is enough
    if not np.all(np.isfinite(costs[:, 0])):
        raise RiccatiBreakdown(theta, 0)
    f = ff.T.copy() if affine else None
    s_lin = np.zeros((T, 4)) if affine else None
    for ax, (ip, iv) in enumerate(AXIS_STATES):
        K[:, ax, ip], K[:, ax, iv] = gains[ax, :, 0], gains[ax, :, 1]
        if affine:
            s_lin[:, ip], s_lin[:, iv] = lin[ax, :, 0], lin[ax, :, 1]

    def assemble_pi():
        Pi = np.zeros((T, 4, 4))
        for ax, (ip, iv) in enumerate(AXIS_STATES):
            Pi[:, ip, ip] = costs[ax, :, 0]
            Pi[:, ip, iv] = Pi[:, iv, ip] = costs[ax, :, 1]
            Pi[:, iv, iv] = costs[ax, :, 2]
        return Pi

    return RiccatiSolution(K, assemble_pi, f, s_lin)
