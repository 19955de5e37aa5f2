"""The letter-'p' track: centre line, arc length, corridor, progress, lateral error.

The centre line is drawn as a lowercase 'p' is written with one stroke from
the foot of the stem, in three pieces joined with a continuous tangent:

1. the stem, a straight line up from ``start = (0, 0)`` to ``(0, h)``;
2. the bowl, a clockwise arc of radius ``r`` about ``(r, h)`` from its
   leftmost point over the top, round the right and to the bottom ``(r, h-r)``
   (3/4 of a turn);
3. the tail, a straight line from the bottom of the bowl back towards the
   stem, ending at the ``goal`` ``(r - tail, h - r)``.

With the defaults (h = 0.15 m, r = 0.05 m, tail = 0.02 m) the letter is 0.2 m
tall, the bowl 0.1 m across, the length ``L = h + 3 pi r / 2 + tail`` about
0.406 m, and the goal stays 3 cm (more than one corridor width) from the stem,
so the nearest centre-line point of any point inside the corridor is unique.

All lengths in m.  Arc length ``s`` runs from 0 at the start to ``L`` at the
goal.  The signed lateral error is positive to the left of the direction of
travel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

GOAL_RADIUS = 0.005   #: m, a quarter of the corridor width: a trial ends within it of the goal...
GOAL_SPEED = 0.01     #: m/s ...and slower than this


def at_goal(x: float, y: float, vx: float, vy: float, goal) -> bool:
    """Whether the state ``(x, y, vx, vy)`` (m, m/s) ends a trial at ``goal (2,)``, m.

    Within ``GOAL_RADIUS`` of the goal and slower than ``GOAL_SPEED``: the one goal
    test of the headless loop, the window, the batch and the emulated device.
    """
    return (x - goal[0]) ** 2 + (y - goal[1]) ** 2 < GOAL_RADIUS**2 and vx * vx + vy * vy < GOAL_SPEED**2


def minimum_jerk(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk profile and its first two derivatives in normalised time.

    ``p(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5`` for ``tau`` in [0, 1] (clipped
    outside), with ``dp/dtau`` and ``d2p/dtau2``.
    """
    tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    p = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    dp = 30.0 * tau**2 * (1.0 - tau) ** 2
    ddp = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    return p, dp, ddp


@dataclass(frozen=True)
class Track:
    """The 'p' track.

    Parameters
    ----------
    stem : float
        Height ``h`` of the stem up to the bowl's centre line, m.
    radius : float
        Radius ``r`` of the bowl's centre line, m.
    tail : float
        Length of the closing stroke from the bottom of the bowl, m.
    width : float
        Corridor width, m (half on each side of the centre line).
    duration : float
        Nominal end-to-end time of the minimum-jerk profile, s.
    """

    stem: float = 0.15
    radius: float = 0.05
    tail: float = 0.02
    width: float = 0.02
    duration: float = 12.0

    # -- pieces -----------------------------------------------------------------
    @property
    def arc_length(self) -> float:
        return 1.5 * math.pi * self.radius

    @property
    def length(self) -> float:
        """Total centre-line length ``L``, m."""
        return self.stem + self.arc_length + self.tail

    @property
    def start(self) -> np.ndarray:
        return np.array([0.0, 0.0])

    @property
    def goal(self) -> np.ndarray:
        return np.array([self.radius - self.tail, self.stem - self.radius])

    @property
    def centre(self) -> np.ndarray:
        """Centre of the bowl, m."""
        return np.array([self.radius, self.stem])

    def _arc_angle(self, s_arc):
        # clockwise from the leftmost point (angle pi) by s_arc / r
        return math.pi - np.asarray(s_arc) / self.radius

    def point(self, s) -> np.ndarray:
        """Centre-line points at arc lengths ``s`` (shape (...,)) -> (..., 2), m."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        h, r = self.stem, self.radius
        phi = self._arc_angle(np.clip(s - h, 0.0, self.arc_length))
        arc = np.stack([r + r * np.cos(phi), h + r * np.sin(phi)], axis=-1)
        stem = np.stack([np.zeros_like(s), s], axis=-1)
        tail = np.stack([r - (s - h - self.arc_length), np.full_like(s, h - r)], axis=-1)
        out = np.where((s <= h)[..., None], stem, arc)
        return np.where((s > h + self.arc_length)[..., None], tail, out)

    def tangent(self, s) -> np.ndarray:
        """Unit tangent (direction of travel) at ``s`` -> (..., 2)."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        h = self.stem
        phi = self._arc_angle(np.clip(s - h, 0.0, self.arc_length))
        # d/ds of (r + r cos phi, h + r sin phi) with dphi/ds = -1/r
        arc = np.stack([np.sin(phi), -np.cos(phi)], axis=-1)
        stem = np.stack([np.zeros_like(s), np.ones_like(s)], axis=-1)
        tail = np.stack([-np.ones_like(s), np.zeros_like(s)], axis=-1)
        out = np.where((s <= h)[..., None], stem, arc)
        return np.where((s > h + self.arc_length)[..., None], tail, out)

    def normal(self, s) -> np.ndarray:
        """Unit left normal at ``s`` (tangent turned +90 degrees) -> (..., 2)."""
        t = self.tangent(s)
        return np.stack([-t[..., 1], t[..., 0]], axis=-1)

    def curvature(self, s) -> np.ndarray:
        """Signed curvature at ``s``, 1/m (negative: turning right, as the bowl does)."""
        s = np.asarray(s, dtype=float)
        on_arc = (s > self.stem) & (s <= self.stem + self.arc_length)
        return np.where(on_arc, -1.0 / self.radius, 0.0)

    # -- projection -------------------------------------------------------------
    def project(self, p) -> tuple[np.ndarray, np.ndarray]:
        """Closest centre-line point of each ``p``: progress ``s`` and signed lateral error.

        Parameters
        ----------
        p : array_like, shape (..., 2)
            Points, m.

        Returns
        -------
        s : ndarray, shape (...)
            Arc length of the closest centre-line point, m, in [0, L].
        lateral : ndarray, shape (...)
            Signed distance to it, m, positive to the left of travel.
        """
        p = np.asarray(p, dtype=float)
        x, y = p[..., 0], p[..., 1]
        h, r, L_arc = self.stem, self.radius, self.arc_length
        # stem: the segment (0, 0)-(0, h), travel +y, left is -x
        s_stem = np.clip(y, 0.0, h)
        d_stem = np.hypot(x, y - s_stem)
        # bowl: angle clockwise from the leftmost point, clamped to the arc
        cx, cy = r, h
        ang = np.arctan2(y - cy, x - cx)                    # (-pi, pi]
        swept = np.mod(math.pi - ang, 2.0 * math.pi)        # 0 at leftmost, growing clockwise
        # outside the 3/4 turn, clamp to the nearer end of the arc
        s_arc = np.where(swept <= 1.5 * math.pi, swept * r,
                         np.where(swept < 1.75 * math.pi, L_arc, 0.0))
        q = self.point(h + s_arc)
        d_arc = np.hypot(x - q[..., 0], y - q[..., 1])
        # tail: from (r, h - r) travelling -x for `tail`
        u = np.clip(r - x, 0.0, self.tail)
        d_tail = np.hypot(x - (r - u), y - (h - r))
        d = np.stack([d_stem, d_arc, d_tail], axis=-1)
        piece = np.argmin(d, axis=-1)
        s = np.choose(piece, [s_stem, h + s_arc, h + L_arc + u])
        foot = self.point(s)
        lateral = np.sum((p - foot) * self.normal(s), axis=-1)
        return s, lateral

    def polyline(self, spacing: float = 0.002) -> np.ndarray:
        """Centre line sampled every ``spacing`` m of arc length -> (K, 2)."""
        n = max(2, int(math.ceil(self.length / spacing)) + 1)
        return self.point(np.linspace(0.0, self.length, n))

    def corridor(self, spacing: float = 0.002) -> tuple[np.ndarray, np.ndarray]:
        """Left and right corridor edges, each (K, 2), m."""
        s = np.linspace(0.0, self.length, max(2, int(math.ceil(self.length / spacing)) + 1))
        c, n = self.point(s), self.normal(s)
        half = 0.5 * self.width
        return c + half * n, c - half * n

    # -- nominal timing ---------------------------------------------------------
    def nominal_progress(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Minimum-jerk progress in s: ``s(t)``, ``ds/dt``, ``d2s/dt2`` (m, m/s, m/s^2)."""
        T = self.duration
        p, dp, ddp = minimum_jerk(np.asarray(t, dtype=float) / T)
        L = self.length
        return L * p, L * dp / T, L * ddp / T**2

    def trajectory(self, s, sdot, sddot) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration (each (..., 2)) along the centre line.

        ``v = sdot t(s)`` and ``a = sddot t(s) + sdot^2 kappa(s) n(s)``.
        """
        tan = self.tangent(s)
        nrm = np.stack([-tan[..., 1], tan[..., 0]], axis=-1)      # normal(s), without a second tangent
        kappa = self.curvature(s)
        sdot = np.asarray(sdot)[..., None]
        sddot = np.asarray(sddot)[..., None]
        pos = self.point(s)
        vel = sdot * tan
        acc = sddot * tan + (sdot**2) * kappa[..., None] * nrm
        return pos, vel, acc

    def nominal_trajectory(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`trajectory` along the minimum-jerk progress at times ``t`` (s)."""
        return self.trajectory(*self.nominal_progress(t))
