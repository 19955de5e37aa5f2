"""A physiological arm: the muscles' own impedance, a stretch reflex and a voluntary loop with its feed-forward.

Three loops act on the error to the intended trajectory ``e = p_d - x`` (per axis; the
intended trajectory is the arm's equilibrium trajectory, Mussa-Ivaldi, Hogan and Bizzi 1985,
J. Neurosci. 5(10):2732-2743):

    u_i[k] = K_i e[k] + B_i de[k]                                  intrinsic: muscle visco-elasticity, no delay
    u_r[k] = K_r e[k - d_r] + B_r de[k - d_r]                      short-latency stretch reflex
    u_v[k] = phi (M^ a_d[k] + D^ v_d[k]) + K_v e[k - d_v] + B_v de[k - d_v]    voluntary: feed-forward and feedback
    u_h[k] = u_i[k] + u_r[k] + u_v[k] + n[k] (sigma_0 + c |u_v[k]|)            motor noise on the voluntary force

``n`` is unit-variance low-pass noise per axis (as the scripted people's), ``sigma_0`` its
constant floor and ``c`` its signal-dependent part (Harris and Wolpert 1998, Nature 394:780-784;
Jones, Hamilton and Wolpert 2002, J. Neurophysiol. 88:1533-1544).  The voluntary loop is the
scripted impedance person's law (:mod:`assistlab.trials.humans.scripted`, the profile's
``stiffness``, ``damping``, ``delay`` and ``feedforward``); :class:`Arm` adds the two faster
loops.  Published ranges (docs/explanation/humans.md#the-physiological-arm-physiological):

* intrinsic stiffness 100-300 N/m of a relaxed-to-moderate grip (Mussa-Ivaldi et al. 1985;
  Burdet et al. 2001, Nature 414:446-449; Perreault et al. 2004, Exp. Brain Res. 157:507-517;
  Franklin et al. 2008, J. Neurosci. 28:11165-11173), damping 5-20 Ns/m (Tsuji et al. 1995,
  Biol. Cybern. 72:475-485; Perreault et al. 2004);
* the short-latency reflex 20-45 ms after a stretch, the long-latency 50-100 ms (Kurtzer,
  Pruszynski and Scott 2008, Curr. Biol. 18:449-453): a reflex delay of 30-60 ms;
* voluntary, visually guided corrections after 150-250 ms (Franklin and Wolpert 2011, Neuron
  72:425-442; Kurtzer et al. 2008: voluntary responses after 100 ms and more).

Per tick the arm reads its tables and the errors it has seen in plain Python floats
(:meth:`PhysiologicalHuman.force`; a NumPy call costs about a microsecond, a float operation
some 30 ns).  ``tests/trials/humans/test_adaptive_arm.py`` holds a second implementation, the
equations over a whole trial's ticks at once in NumPy, and checks the two bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from assistlab.app.track import Track
from assistlab.models.basics.errors import InputError
from assistlab.models.plant import DT
from assistlab.trials.humans.intent import Intent
from assistlab.trials.humans.scripted import HumanParams, ScriptedHuman
from assistlab.trials.humans.stability import ticks


@dataclass(frozen=True)
class Arm:
    """The physiological arm's two fast loops (SI units); the voluntary loop is the profile's HumanParams.

    Attributes
    ----------
    intrinsic_stiffness, intrinsic_damping : float
        ``K_i`` N/m and ``B_i`` Ns/m: the muscles' visco-elasticity, in the same tick.
    reflex_stiffness, reflex_damping : float
        ``K_r`` N/m and ``B_r`` Ns/m of the stretch reflex.
    reflex_delay : float
        ``d_r``, s.
    """

    intrinsic_stiffness: float = 200.0
    intrinsic_damping: float = 10.0
    reflex_stiffness: float = 100.0
    reflex_damping: float = 5.0
    reflex_delay: float = 0.04

    def check(self, who: str = "arm") -> Arm:
        """Self, or InputError (one line, starting with ``who``) naming the first bad value."""
        for key, value in asdict(self).items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise InputError(f"{who}: {key} must be a finite number >= 0, got {value!r}")
        if self.reflex_delay > 1.0:
            raise InputError(f"{who}: reflex_delay must be at most 1 s, got {self.reflex_delay}")
        return self


def arm_loops(params: HumanParams, arm: Arm, dt: float = DT) -> tuple:
    """The arm's loops ``((K, B, d), ...)`` (N/m, Ns/m, ticks): intrinsic, reflex, voluntary
    (:func:`assistlab.trials.humans.stability.loop_matrix`)."""
    return ((arm.intrinsic_stiffness, arm.intrinsic_damping, 0),
            (arm.reflex_stiffness, arm.reflex_damping, ticks(arm.reflex_delay, dt)),
            (params.stiffness, params.damping, ticks(params.delay, dt)))


class PhysiologicalHuman(ScriptedHuman):
    """One trial of the physiological arm (module docstring).

    Parameters
    ----------
    params : HumanParams
        The voluntary loop (``stiffness``, ``damping``, ``delay``), the feed-forward, the noise,
        the intended trajectory.
    track : Track
    n_steps : int
    seed : int or numpy.random.SeedSequence
        Seeds the motor noise (the same draws as a scripted person's of that seed).
    arm : Arm, optional
    dt : float
    intent : Intent, optional

    Attributes
    ----------
    arm : Arm
    reflex_steps : int
        The reflex delay ``d_r`` in ticks (``delay_steps`` is the voluntary loop's ``d_v``).
    """

    def __init__(self, params: HumanParams, track: Track, n_steps: int, seed, arm: Arm | None = None,
                 dt: float = DT, intent: Intent | None = None):
        super().__init__(params, track, n_steps, seed, dt, intent)
        self.arm = (arm or Arm()).check("human 'physiological'")
        a = self.arm
        self.reflex_steps = ticks(a.reflex_delay, dt)
        p = self.params
        # the gains as plain floats
        self._intrinsic = (float(a.intrinsic_stiffness),) * 2 + (float(a.intrinsic_damping),) * 2
        self._float_gains = (float(a.reflex_stiffness), float(a.reflex_damping), float(p.stiffness),
                             float(p.damping), float(p.noise_floor), float(p.noise_gain))

    def force(self, k: int, x: float, y: float, vx: float, vy: float) -> tuple[float, float]:
        """Force on the handle at tick ``k`` given the handle state, N (the module docstring's ``u_h[k]``)."""
        i = k if k < self._n else self._n - 1
        return self._arm_force(k, i, x, y, vx, vy, *self._intrinsic)

    def _arm_force(self, k: int, i: int, x: float, y: float, vx: float, vy: float,
                   kix: float, kiy: float, bix: float, biy: float) -> tuple[float, float]:
        """The arm's law at tick ``k`` (table row ``i``) with the intrinsic gains ``K_i``, ``B_i`` per axis of this tick."""
        px, py, pvx, pvy, fx, fy, nx, ny = self._cols
        dx, dy, dvx, dvy = self._err
        ex, ey, evx, evy = px[i] - x, py[i] - y, pvx[i] - vx, pvy[i] - vy
        dx[k], dy[k], dvx[k], dvy[k] = ex, ey, evx, evy
        kr, kv = k - self.reflex_steps, k - self.delay_steps
        # before a loop's first delay has passed it has seen no error
        rx, ry, rvx, rvy = (dx[kr], dy[kr], dvx[kr], dvy[kr]) if kr >= 0 else (0.0, 0.0, 0.0, 0.0)
        sx, sy, svx, svy = (dx[kv], dy[kv], dvx[kv], dvy[kv]) if kv >= 0 else (0.0, 0.0, 0.0, 0.0)
        krf, brf, kvl, bvl, s0, c = self._float_gains
        uvx = (fx[i] + kvl * sx) + bvl * svx                              # voluntary
        uvy = (fy[i] + kvl * sy) + bvl * svy
        ux = ((kix * ex + krf * rx) + (bix * evx + brf * rvx)) + uvx      # intrinsic + reflex + voluntary
        uy = ((kiy * ey + krf * ry) + (biy * evy + brf * rvy)) + uvy
        return (ux + nx[i] * (s0 + c * abs(uvx)),                         # + n (sigma_0 + c |u_v|)
                uy + ny[i] * (s0 + c * abs(uvy)))
