"""An adaptive person: feed-forward learning with forgetting (slacking) and co-contraction with a constant decrement.

Two published trial-to-trial rules, per axis j and at each step t of the person's own time,
after trial i, on the tracking error

    eps_i(t) = e_i(t + lead) + delta de_i/dt(t + lead),     e = intent_pos - pos

smoothed over ``smooth`` s (a learning law acts on the movement, not on its motor noise):

* the feed-forward, Emken, Benitez, Sideris, Bobrow and Reinkensmeyer (2007), "Motor
  adaptation as a greedy optimization of error and effort", J. Neurophysiol. 97:3997-4006 -- the
  single-state model ``u_ff[i+1] = f u_ff[i] + g e[i]`` whose forgetting factor ``f < 1`` makes
  a person *slack* when a robot takes up the error (Emken, Benitez and Reinkensmeyer 2007,
  J. NeuroEng. Rehabil. 4:8), here with ``f = 1 - gamma`` and ``g = alpha``:

      m_{i+1}(t) = m_i(t) + alpha eps_i(t) - gamma m_i(t)                                  (N)

* the stiffness, Franklin, Burdet, Tee, Osu, Chew, Milner and Kawato (2008), "CNS learns
  stable, accurate, and efficient movements using a simple algorithm", J. Neurosci.
  28(44):11165-11173: each muscle's activation rises with its stretch error and falls by a
  constant every trial; for an antagonist pair the co-contraction, and with it the stiffness,
  rises with ``|error|`` and falls by a constant ``decrement``:

      K_{i+1}(t) = clip(K_i(t) + beta |eps_i(t)| - decrement, K_min, K_max)              (N/m)

The body is the physiological arm (:mod:`assistlab.trials.humans.physiological`): a voluntary
loop through its delay, a reflex, and the muscles' own visco-elasticity, which acts in the same
tick.  The stiffness learned is that intrinsic one.  Co-contraction stiffens the muscles
themselves: in Franklin et al.'s model the joint stiffness is a function of the muscles'
activation, and the learned activation is a feed-forward command, so the stiffness it buys
resists a disturbance before any feedback (Tee, Franklin, Kawato, Milner and Burdet 2010,
Biol. Cybern. 102:171-188, model the arm's impedance from the muscles' activation the same way).
People co-contract to stabilise an unstable load (Burdet et al. 2001, Nature 414:446-449);
learned inside a delayed impedance instead, more stiffness makes the loop less stable
(docs/explanation/humans.md#the-adaptive-person-adaptive), the opposite.

``m_0 = phi (M^ a_d + D^ v_d)`` (the profile's feed-forward) and ``K_0`` the arm's intrinsic
stiffness.  The intrinsic damping follows the stiffness, ``B = B_0 sqrt(K / K_0)`` (constant
damping ratio of the arm's own mass).  Within a trial the person also stiffens with the error it
has seen (a modelling choice beyond the papers): ``K_eff = K + kappa |eps|~``, ``|eps|~`` the
magnitude of the error the voluntary loop sees (delayed), low-passed over ``within_tau``.

Defaults (``Adaptation``): alpha = 60 N/m, gamma = 0.1 (f = 0.9), beta = 3000 N/m^2,
decrement = 20 N/m, delta = 0.1 s, lead = 0.3 s, smooth = 0.2 s, K between 100 and 600 N/m.
The lead is about the lag of the object behind a force change (``(B + D) / K`` = 0.25 s for the
arm's 500 N/m and 35 Ns/m of its three loops on the 40 kg, 90 Ns/m object): with a lead of 50 ms
the trial-to-trial learning oscillated and diverged (measured), and the smoothing keeps it from
learning the noise.

Consequences, which tests/trials/test_adaptive_human.py checks: a robot that does part of the
work leaves a smaller error, the forgetting term wins, and the person's own force falls from
trial to trial (slacking); a robot that pulls elsewhere leaves a larger error, and force and
stiffness rise (co-contraction); with the robot off the person returns to its own fixed point,
where the error that is left just balances the forgetting, ``alpha eps* = gamma m*``
(docs/explanation/humans.md#the-adaptive-person-adaptive sweeps gamma).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from assistlab.app.track import Track
from assistlab.models.basics.errors import InputError
from assistlab.models.plant import DT
from assistlab.trials.humans.intent import Intent, IntentParams, draw_intent, draw_person
from assistlab.trials.humans.physiological import Arm, PhysiologicalHuman
from assistlab.trials.humans.scripted import HumanParams, ScriptedHuman


@dataclass(frozen=True)
class Adaptation:
    """Learning parameters of :class:`AdaptiveLearner` (SI units, per trial).

    Attributes
    ----------
    alpha : float
        Feed-forward learning rate, N per m of tracking error per trial.
    beta : float
        Co-contraction learning rate, N/m of stiffness per m of |error| per trial.
    gamma : float
        Forgetting of the feed-forward per trial, in [0, 1): Emken's forgetting factor is ``f = 1 - gamma``.
    decrement : float
        Constant fall of the stiffness per trial (Franklin et al. 2008), N/m.
    delta : float
        Velocity weight of the tracking error, s.
    lead : float
        The error at ``t + lead`` updates the command at t (the command acts later), s.
    smooth : float
        Moving-average window of the error before it updates, s.
    stiffness_min, stiffness_max : float
        The range of the learned intrinsic stiffness, N/m.
    kappa : float
        Within-trial stiffening, N/m per m of low-passed |error|.
    within_tau : float
        Time constant of that low-pass, s.
    """

    alpha: float = 60.0
    beta: float = 3000.0
    gamma: float = 0.1
    decrement: float = 20.0
    delta: float = 0.1
    lead: float = 0.3
    smooth: float = 0.2
    stiffness_min: float = 100.0
    stiffness_max: float = 600.0
    kappa: float = 2000.0
    within_tau: float = 0.3

    def check(self, who: str = "adaptation") -> Adaptation:
        """Self, or InputError (one line, starting with ``who``) naming the first bad value."""
        for key, value in vars(self).items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise InputError(f"{who}: {key} must be a finite number >= 0, got {value!r}")
        if not self.gamma < 1:
            raise InputError(f"{who}: gamma must be below 1, got {self.gamma}")
        if not 0 < self.stiffness_min <= self.stiffness_max:
            raise InputError(f"{who}: need 0 < stiffness_min <= stiffness_max, got {self.stiffness_min}, {self.stiffness_max}")
        if not (self.smooth > 0 and self.within_tau > 0):
            raise InputError(f"{who}: smooth and within_tau must be > 0 s, got {self.smooth}, {self.within_tau}")
        return self


class AdaptiveHuman(PhysiologicalHuman):
    """One trial of an adaptive person: the physiological arm with its learned tables.

    The arm's law (:class:`~assistlab.trials.humans.physiological.PhysiologicalHuman`) with the
    feed-forward ``m[k]`` in place of the profile's and the intrinsic, undelayed loop's gains
    learned: ``K_i[k] + kappa |eps|~`` and ``B_i[k]`` per axis, where ``|eps|~`` is the
    magnitude of the error the person has seen (the voluntary loop's, ``d_v`` old), low-passed
    over ``within_tau``.  Reflex and voluntary loops stay the arm's.
    """

    def __init__(self, params: HumanParams, track: Track, n_steps: int, seed, feedforward: np.ndarray,
                 stiffness: np.ndarray, adaptation: Adaptation, arm: Arm | None = None, dt: float = DT,
                 intent: Intent | None = None):
        super().__init__(params, track, n_steps, seed, arm, dt, intent)
        n = self._n
        self.adaptation = adaptation
        self.feedforward = np.asarray(feedforward, float)[:n]
        self.stiffness = np.asarray(stiffness, float)[:n]
        self.tables[:, 4:6] = self.feedforward                 # the learned feed-forward in the tables too
        a = self.arm
        damping = a.intrinsic_damping * np.sqrt(self.stiffness / max(a.intrinsic_stiffness, 1e-12))
        self._a = math.exp(-dt / adaptation.within_tau)
        self._delta = float(adaptation.delta)
        self._kappa = float(adaptation.kappa)
        # the law in plain floats (the tables' lists, with the learned feed-forward, are made at the first force):
        # the learned intrinsic gains (K_x, K_y, B_x, B_y) by tick, the low-passed |eps| the person has seen
        self._learned_cols = (*self.stiffness.T.tolist(), *damping.T.tolist())
        self._lp_f = [0.0, 0.0]

    def force(self, k: int, x: float, y: float, vx: float, vy: float) -> tuple[float, float]:
        """Force on the handle at tick ``k`` given the handle state, N (the arm's law with the learned gains)."""
        i = k if k < self._n else self._n - 1
        kx, ky, bx, by = self._learned_cols
        lp, kappa = self._lp_f, self._kappa
        u = self._arm_force(k, i, x, y, vx, vy, kx[i] + lp[0] * kappa, ky[i] + lp[1] * kappa, bx[i], by[i])
        kv = k - self.delay_steps
        if kv >= 0:
            dx, dy, dvx, dvy = self._err
            ex, ey, evx, evy = dx[kv], dy[kv], dvx[kv], dvy[kv]
        else:
            ex = ey = evx = evy = 0.0
        a, delta = self._a, self._delta
        lp[0] = lp[0] * a + abs(evx * delta + ex) * (1.0 - a)
        lp[1] = lp[1] * a + abs(evy * delta + ey) * (1.0 - a)
        return u


class AdaptiveLearner:
    """A person who learns across trials (Franklin et al. 2008; module docstring).

    Parameters
    ----------
    params : HumanParams
        The person's voluntary loop (stiffness, damping, delay), intended trajectory, noise, and
        the initial feed-forward share ``phi``.
    track : Track
    n_steps : int
        Steps of the learned tables (the longest trial), at ``dt``.
    adaptation : Adaptation, optional
    arm : Arm, optional
        The arm's fast loops; its intrinsic stiffness and damping are ``K_0`` and ``B_0``
        (default :class:`~assistlab.trials.humans.physiological.Arm`).
    dt : float
    intent : IntentParams, optional
        The person's own path and pace (its tables start from them) and the events each trial
        draws from its seed (:mod:`assistlab.trials.humans.intent`).

    Attributes
    ----------
    feedforward_ : ndarray, shape (n_steps, 2)
        The learned feed-forward force ``m(t)``, N.
    stiffness_ : ndarray, shape (n_steps, 2)
        The learned intrinsic stiffness ``K(t)``, N/m.
    trials_ : int
        Trials learned from.
    """

    def __init__(self, params: HumanParams, track: Track, n_steps: int, adaptation: Adaptation | None = None,
                 dt: float = DT, intent: IntentParams | None = None, arm: Arm | None = None):
        self.params = params
        self.track = track
        self.n_steps = int(n_steps)
        self.adaptation = (adaptation or Adaptation()).check()
        self.dt = dt
        self.intent = (intent or IntentParams()).check("adaptive person")
        self.arm = (arm or Arm()).check("adaptive person")
        if not self.arm.intrinsic_stiffness > 0:
            raise InputError("adaptive person: intrinsic_stiffness must be > 0 N/m (the stiffness it learns from)")
        own = draw_person(self.intent) if self.intent.active else None    # the own path and pace, no events
        probe = ScriptedHuman(params, track, self.n_steps, 0, dt, own)
        self.intended_pos = probe.intended_pos
        self.intended_vel = probe.intended_vel
        ff = probe.tables[:, 4:6].copy()
        self.feedforward_ = ff.copy()
        ad = self.adaptation
        k0 = min(max(self.arm.intrinsic_stiffness, ad.stiffness_min), ad.stiffness_max)
        self.stiffness_ = np.full((self.n_steps, 2), float(k0))
        self.trials_ = 0

    def person(self, seed, params: HumanParams | None = None) -> AdaptiveHuman:
        """The person of the next trial, with the tables learned so far (seeded motor noise).

        ``params`` may change what the person intends in this trial (its segments, e.g. a
        study condition's intent); the body and the learned tables stay the learner's.  The
        trial's events (hesitation, change of mind, hurry) are drawn from ``seed``.
        """
        params = params or self.params
        intent = draw_intent(self.intent, seed, params.duration)
        self._last = AdaptiveHuman(params, self.track, self.n_steps, seed, self.feedforward_,
                                   self.stiffness_, self.adaptation, self.arm, self.dt, intent)
        return self._last

    def update(self, log: dict) -> AdaptiveLearner:
        """Learn from a finished trial's log (``pos (N,2)``, ``vel (N,2)``); returns self.

        The error is to what the person of that trial (the last :meth:`person`) intended.
        """
        pos, vel = np.asarray(log["pos"], float), np.asarray(log["vel"], float)
        n = min(len(pos), self.n_steps)
        ad = self.adaptation
        last = getattr(self, "_last", None)
        intended_pos, intended_vel = (last.intended_pos, last.intended_vel) if last is not None else \
            (self.intended_pos, self.intended_vel)
        e = intended_pos[:n] - pos[:n]
        de = intended_vel[:n] - vel[:n]
        eps = np.zeros((self.n_steps, 2))
        eps[:n] = e + ad.delta * de
        lead = int(round(ad.lead / self.dt))
        if lead:
            eps = np.concatenate([eps[lead:], np.zeros((lead, 2))])
        width = max(int(round(ad.smooth / self.dt)), 1)
        kernel = np.ones(width) / width
        eps = np.column_stack([np.convolve(eps[:, j], kernel, mode="same") for j in range(2)])
        self.feedforward_ = self.feedforward_ + ad.alpha * eps - ad.gamma * self.feedforward_        # Emken, f = 1 - gamma
        K = self.stiffness_ + ad.beta * np.abs(eps) - ad.decrement
        self.stiffness_ = np.clip(K, ad.stiffness_min, ad.stiffness_max)
        self.trials_ += 1
        return self

    def state(self) -> dict:
        """The learned state as arrays (for a trial folder's ``learner.npz``)."""
        return {"feedforward": self.feedforward_, "stiffness": self.stiffness_, "trials": np.array(self.trials_)}

    def set_state(self, state: dict, source: str = "learner state") -> AdaptiveLearner:
        """Restore :meth:`state` (from another process or an earlier run); returns self."""
        ff, K = np.asarray(state["feedforward"], float), np.asarray(state["stiffness"], float)
        if ff.shape != (self.n_steps, 2) or K.shape != (self.n_steps, 2):
            raise InputError(f"{source}: tables of shape {ff.shape}, {K.shape}; this learner has ({self.n_steps}, 2)")
        if not (np.all(np.isfinite(ff)) and np.all(np.isfinite(K))):
            raise InputError(f"{source}: tables must be finite")
        self.feedforward_, self.stiffness_, self.trials_ = ff.copy(), K.copy(), int(state["trials"])
        return self


def learned_arms(arm: Arm, adaptation: Adaptation) -> tuple[Arm, ...]:
    """``arm`` at the lowest, the initial and the highest intrinsic stiffness the person may learn
    (``stiffness_min``, ``K_0``, ``stiffness_max``), its intrinsic damping scaled with them as the
    learner scales it (``B_0 sqrt(K / K_0)``): the loops whose stability decides the person's."""
    k0 = arm.intrinsic_stiffness
    ks = (adaptation.stiffness_min, min(max(k0, adaptation.stiffness_min), adaptation.stiffness_max),
          adaptation.stiffness_max)
    scale = (lambda k: math.sqrt(k / k0)) if k0 > 0 else (lambda k: 1.0)
    return tuple(replace(arm, intrinsic_stiffness=float(k), intrinsic_damping=arm.intrinsic_damping * scale(k))
                 for k in ks)


def make_learner(params: HumanParams, track: Track, n_steps: int, dt: float = DT, arm: Arm | None = None,
                 intent: IntentParams | None = None, **adaptation) -> AdaptiveLearner:
    """An :class:`AdaptiveLearner` of ``arm`` and ``intent`` with ``adaptation`` overrides (keys of :class:`Adaptation`)."""
    known = set(vars(Adaptation()))
    bad = sorted(set(adaptation) - known)
    if bad:
        raise InputError(f"adaptation: unknown parameter(s) {', '.join(bad)}; known: {', '.join(sorted(known))}")
    return AdaptiveLearner(params, track, n_steps, replace(Adaptation(), **adaptation), dt, intent, arm)
