"""Scripted humans: small, parametrised models of a person pushing the heavy object.

Each profile intends a trajectory ``p_d(t)`` along (or, in disagreement, off)
the track and acts on the handle as an impedance to it, with a partial
feed-forward from its own estimate of the dynamics and signal-dependent noise:

    u_h[k] = phi (M^ a_d[k] + D^ v_d[k])                         feed-forward
           + K_h (p_d[k-d] - x[k-d]) + B_h (v_d[k-d] - v[k-d])    delayed impedance
           + n[k] (sigma_0 + c |u_det[k]|)                        motor noise (per axis)

``d`` is the feedback delay in steps, ``n`` unit-variance low-pass noise
(time constant ``noise_tau``), ``u_det`` the first two lines.  Everything
random is drawn at construction from the seed, so a trial is repeatable.

Profiles: ``leader`` (intends the track with the nominal minimum-jerk timing),
``disagreeing`` (like leader, but in scripted segments widens the bowl and
pauses: what the paper's participant did in the second run to create
disagreement), ``delayed`` (acts through a ~150 ms feedback delay), ``typical``
(physiologically plausible: 300 N/m, 20 Ns/m, 150 ms delay, 10 % signal-dependent
noise; :data:`TYPICAL` gives the sources).
"""

from __future__ import annotations

import difflib
import functools
import math
from dataclasses import asdict, dataclass, field, fields, replace

import numpy as np

from assistlab.app.track import Track
from assistlab.models.basics.errors import InputError
from assistlab.models.plant import DAMPING, DT, MASS
from assistlab.trials.humans.intent import Intent, path_deviation


@dataclass(frozen=True)
class HumanParams:
    """Parameters of a scripted human (SI units).

    Attributes
    ----------
    stiffness : float
        Impedance stiffness ``K_h`` to the intended position, N/m.
    damping : float
        Impedance damping ``B_h`` to the intended velocity, Ns/m.
    feedforward : float
        Share ``phi`` in [0, 1] of its own inverse-dynamics estimate.
    mass_estimate, damping_estimate : float
        The human's estimate ``M^`` (kg) and ``D^`` (Ns/m) of the object.
    noise_floor : float
        Constant motor-noise standard deviation ``sigma_0``, N.
    noise_gain : float
        Signal-dependent noise ``c``: std grows by ``c`` N per N of force.
    noise_tau : float
        Time constant of the noise's low-pass, s.
    delay : float
        Feedback delay, s.
    duration : float
        Intended end-to-end time, s.
    segments : tuple of dict
        Disagreement segments (see :func:`intended_trajectory`).
    """

    stiffness: float = 800.0
    damping: float = 150.0
    feedforward: float = 0.8
    mass_estimate: float = MASS
    damping_estimate: float = DAMPING
    noise_floor: float = 0.3
    noise_gain: float = 0.05
    noise_tau: float = 0.05
    delay: float = 0.0
    duration: float = 12.0
    segments: tuple = field(default_factory=tuple)


#: the disagreement of the paper's second execution ("a slightly different path
#: and velocity profiles"): on the stem hesitate (lose 0.5 s), then hurry to
#: catch up (gain 0.5 s); widen the bowl by 1.5 cm, outside the corridor.
#: Catching up keeps the two runs aligned in time after the stem, so the task
#: model's time-indexed mean does not trail the leader for the rest of the task.
DISAGREEMENT = (
    {"kind": "pause", "t": 1.5, "duration": 0.5},
    {"kind": "hurry", "t": 3.0, "duration": 0.5},
    {"kind": "offset", "s0": 0.17, "s1": 0.36, "offset": 0.015},
)

#: a deviation no demonstration showed (``intent = "novel"`` in evaluation): on the stem
#: (arc length 2-10 cm), where the second run did not leave the path, the person leans up to
#: 1.2 cm to the right (outside the 1 cm half-corridor), and later hesitates in the bowl
#: (a 0.4 s pause at 7 s, where the demonstrations kept the nominal pace)
NOVEL_DEVIATION = (
    {"kind": "offset", "s0": 0.02, "s1": 0.10, "offset": -0.012},
    {"kind": "pause", "t": 7.0, "duration": 0.4},
)

#: a physiologically plausible person (the scripted profiles above are stiff, fast and
#: noiseless by comparison): arm endpoint stiffness 100-600 N/m in a relaxed-to-moderate grip
#: (Burdet et al. 2001, Nature 414; Perreault et al. 2004, J. Neurophysiol. 91), endpoint
#: viscosity 5-40 Ns/m (Tsuji et al. 1995, Biol. Cybern. 72), a visuomotor feedback delay of
#: 100-200 ms (Franklin & Wolpert 2011, Neuron 72) and motor noise whose std grows with the
#: force, about 10 % of it (Harris & Wolpert 1998, Nature 394; Jones et al. 2002, J. Neurophysiol. 88)
TYPICAL = {"stiffness": 300.0, "damping": 20.0, "delay": 0.15, "noise_floor": 0.3, "noise_gain": 0.1}

#: the physiological arm's voluntary loop (:mod:`assistlab.trials.humans.physiological` adds the
#: muscles' own impedance and the reflex): visually guided corrections after 150-250 ms (Franklin &
#: Wolpert 2011, Neuron 72; Kurtzer et al. 2008, Curr. Biol. 18), the whole learned feed-forward of
#: the object (a practised person's internal model), signal-dependent noise on the voluntary force
#: (Harris & Wolpert 1998; Jones et al. 2002)
PHYSIOLOGICAL = {"stiffness": 200.0, "damping": 20.0, "delay": 0.2, "feedforward": 1.0, "noise_floor": 0.3,
                 "noise_gain": 0.1}

#: s, the intended duration of the default profiles: the pace that ``true_phase`` is measured in
NOMINAL_DURATION = HumanParams().duration

PROFILES: dict[str, HumanParams] = {
    "leader": HumanParams(),
    "disagreeing": HumanParams(segments=DISAGREEMENT),
    "delayed": HumanParams(delay=0.15, stiffness=500.0, damping=200.0),
    "typical": HumanParams(**TYPICAL),
    # other minds (assistlab.trials.humans.make_human builds them): the physiological arm's voluntary
    # loop, learning its feed-forward and its muscles' stiffness across trials (adaptive.py); typical's
    # body best-responding to the robot (game.py)
    "adaptive": HumanParams(**PHYSIOLOGICAL),
    "optimal": HumanParams(**TYPICAL),
    # the voluntary loop of an arm with the muscles' own impedance and a reflex (physiological.py)
    "physiological": HumanParams(**PHYSIOLOGICAL),
}


def check_profile(name: str) -> None:
    """InputError (one line, with a close match) unless ``name`` is a profile of :data:`PROFILES`."""
    if name not in PROFILES:
        close = difflib.get_close_matches(name, list(PROFILES), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise InputError(f"unknown human profile '{name}'{hint}; choose from {', '.join(PROFILES)}")


def check_keys(name: str, keys, known) -> None:
    """InputError (one line listing the ``known`` keys) if a key of ``keys`` is not one of them."""
    bad = sorted(set(keys) - set(known))
    if bad:
        raise InputError(f"human '{name}': unknown parameter(s) {', '.join(bad)}; "
                         f"known: {', '.join(sorted(known))}")


def profile_params(name: str, **overrides) -> HumanParams:
    """Parameters of profile ``name`` with ``overrides`` (a study file's keys) applied.

    The keys of :class:`HumanParams` only; :func:`assistlab.trials.humans.profile_params`
    also takes the ``optimal`` and ``adaptive`` people's own parameters.
    """
    check_profile(name)
    check_keys(name, overrides, {f.name for f in fields(HumanParams)})
    if "segments" in overrides:
        segments = overrides["segments"]
        if not (isinstance(segments, (list, tuple)) and all(isinstance(s, dict) for s in segments)):
            raise InputError(f"human '{name}': segments must be a list of tables (kind = ...), got {segments!r}")
        overrides["segments"] = tuple(dict(s) for s in segments)
    params = replace(PROFILES[name], **overrides)
    _check(name, params)
    return params


def _check(name: str, p: HumanParams) -> None:
    for key, value in asdict(p).items():
        if key == "segments":
            continue
        if isinstance(value, bool):      # True would be taken as 1
            raise InputError(f"human '{name}': {key} must be a finite number, got {value!r} (a bool is not a number)")
        if not (isinstance(value, (int, float)) and math.isfinite(value)):
            raise InputError(f"human '{name}': {key} must be a finite number, got {value!r}")
        if value < 0:
            raise InputError(f"human '{name}': {key} must be >= 0, got {value}")
    if p.feedforward > 1:
        raise InputError(f"human '{name}': feedforward must be in [0, 1], got {p.feedforward}")
    if p.duration <= 0 or p.noise_tau <= 0:
        raise InputError(f"human '{name}': duration and noise_tau must be > 0")
    for i, seg in enumerate(p.segments):
        kind = seg.get("kind")
        need = {"offset": ("s0", "s1", "offset"), "pause": ("t", "duration"),
                "hurry": ("t", "duration")}.get(kind)
        if need is None:
            raise InputError(f"human '{name}': segments[{i}].kind must be 'offset', 'pause' or 'hurry', "
                             f"got {kind!r}")
        for key in need:
            if isinstance(seg.get(key), bool) or not isinstance(seg.get(key), (int, float)) or not math.isfinite(seg[key]):
                raise InputError(f"human '{name}': segments[{i}].{key} must be a finite number")
        if kind in ("pause", "hurry") and not seg["duration"] > 0:
            raise InputError(f"human '{name}': segments[{i}].duration must be > 0 s")
        if kind in ("pause", "hurry") and seg["t"] < 0:
            raise InputError(f"human '{name}': segments[{i}].t must be >= 0 s, got {seg['t']}")
        if kind == "offset" and seg["s0"] < 0:
            raise InputError(f"human '{name}': segments[{i}].s0 must be >= 0 m, got {seg['s0']}")
        if kind == "offset" and not seg["s1"] > seg["s0"]:
            raise InputError(f"human '{name}': segments[{i}]: s1 must be greater than s0")


def _raised_cosine(u: np.ndarray) -> np.ndarray:
    """A smooth bump on u in [0, 1]: 0 at both ends, 1 in the middle, 0 outside."""
    inside = (u > 0) & (u < 1)
    return np.where(inside, 0.5 * (1.0 - np.cos(2.0 * math.pi * np.clip(u, 0, 1))), 0.0)


def warped_time(params: HumanParams, n_steps: int, dt: float = DT):
    """The person's own (warped) time ``tw`` and its rate ``d tw / dt`` per step, from the pause and hurry segments.

    Returns
    -------
    tw, rate : ndarray, each (n_steps,)
        s and dimensionless; ``tw`` is the trapezoidal integral of the rate.
    """
    t = np.arange(n_steps) * dt
    rate = np.ones(n_steps)
    for seg in params.segments:
        if seg["kind"] in ("pause", "hurry"):
            width = 2.0 * seg["duration"]
            sign = -1.0 if seg["kind"] == "pause" else 1.0
            rate += sign * _raised_cosine((t - seg["t"]) / width)
    # overlapping pauses (a profile's and a drawn hesitation) stop the person, never send it back
    rate = np.maximum(rate, 0.0)
    tw = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * dt)])
    return tw, rate


def time_lost(segments) -> float:
    """s the pause segments lose less what the hurry segments gain (the trial's time limit adds it when > 0)."""
    return sum(s.get("duration", 0.0) * {"pause": 1, "hurry": -1}.get(s["kind"], 0) for s in segments)


def intended_trajectory(track: Track, params: HumanParams, n_steps: int, dt: float = DT, modes=()):
    """The trajectory the human intends, sampled at ``n_steps`` steps of ``dt``.

    Segments change it smoothly (C-infinity bumps):

    * ``{"kind": "pause", "t": t0, "duration": P}`` slows the intended progress
      to a momentary stop centred at ``t0 + P``, losing ``P`` s in all;
    * ``{"kind": "hurry", "t": t0, "duration": P}`` speeds it up to twice the
      nominal rate at ``t0 + P``, gaining ``P`` s in all;
    * ``{"kind": "offset", "s0": a, "s1": b, "offset": d}`` moves the intended
      path by up to ``d`` m along the left normal between arc lengths a and b
      (positive d widens the clockwise bowl).

    ``modes`` (m) move the whole path along the left normal by
    :func:`~assistlab.trials.humans.intent.path_deviation` (a person's own path).

    Returns
    -------
    pos, vel, acc : ndarray, each (n_steps, 2)
        Intended position (m), velocity (m/s), acceleration (m/s^2).
    """
    tw, rate = warped_time(params, n_steps, dt)
    base = replace(track, duration=params.duration)
    s, sd, sdd = base.nominal_progress(tw)
    sd, sdd = sd * rate, sdd * rate**2 + sd * np.gradient(rate, dt)
    pos, vel, acc = base.trajectory(s, sd, sdd)
    offsets = [seg for seg in params.segments if seg["kind"] == "offset"]
    if offsets or len(modes):
        d = path_deviation(s, modes, base.length) if len(modes) else np.zeros(n_steps)
        for seg in offsets:
            d += seg["offset"] * _raised_cosine((s - seg["s0"]) / (seg["s1"] - seg["s0"]))
        pos = pos + d[:, None] * base.normal(s)
        vel = np.gradient(pos, dt, axis=0)
        acc = np.gradient(vel, dt, axis=0)
    return pos, vel, acc


def _intended(track: Track, params: HumanParams, n_steps: int, dt: float, intent: Intent | None):
    """:func:`intended_trajectory` on the intent's own path; after a change of mind, on the other path.

    The two paths share the timing, so at the switch the intended position steps by the
    difference of the paths there, and velocity and acceleration stay each path's own (no
    spike in the feed-forward).
    """
    modes = intent.modes if intent is not None else ()
    pos, vel, acc = intended_trajectory(track, params, n_steps, dt, modes)
    switch = intent.switch() if intent is not None else None
    if switch is not None:
        k = min(int(math.ceil(switch[0] / dt - 1e-9)), n_steps)
        other = intended_trajectory(track, params, n_steps, dt, switch[1])
        for mine, theirs in zip((pos, vel, acc), other):
            mine[k:] = theirs[k:]
    return pos, vel, acc


class ScriptedHuman:
    """A scripted human driving the handle for ``n_steps`` control steps.

    Parameters
    ----------
    params : HumanParams
    track : Track
    n_steps : int
        Steps to prepare tables for (the trial's time limit / dt).
    seed : int or numpy.random.SeedSequence
        Seeds the motor noise.
    dt : float
        Control period, s.
    intent : Intent, optional
        The person's own path, pace and the trial's events (:mod:`assistlab.trials.humans.intent`);
        ``params`` then becomes the profile's with the own duration and the events' segments.

    Attributes
    ----------
    params : HumanParams
        As applied (with the intent's duration and segments).
    intent : Intent or None
    intended_pos, intended_vel : ndarray, shape (n_steps, 2)
        Where the person means to be at each step, m and m/s.
    tables : ndarray, shape (n_steps, 8)
        Per step: intended position and velocity, feed-forward force (N), unit motor noise per axis.
    """

    def __init__(self, params: HumanParams, track: Track, n_steps: int, seed, dt: float = DT,
                 intent: Intent | None = None):
        if intent is not None:
            params = replace(params, duration=intent.duration or params.duration,
                             segments=tuple(params.segments) + intent.segments())
        self.params = params
        self.intent = intent
        self.dt = dt
        self.delay_steps = int(round(params.delay / dt))
        pos, vel, acc = _intended(track, params, n_steps, dt, intent)
        ff = params.feedforward * (params.mass_estimate * acc + params.damping_estimate * vel)
        rng = np.random.default_rng(seed)
        a = math.exp(-dt / params.noise_tau)
        y_before = rng.standard_normal((1, 2))     # a stationary draw of y[-1]
        white = rng.standard_normal((n_steps, 2))
        noise = ar1(white, a, y_before[0])
        self.intended_pos = pos
        # the person's phase in the nominal time of the demonstrations (the default pace, 12 s):
        # at their own ``duration``, warped time tw is where the demonstrations were at tw * 12 / duration
        self.true_phase = warped_time(params, n_steps, dt)[0] * (NOMINAL_DURATION / params.duration)
        self.intended_vel = vel
        self.tables = np.hstack([pos, vel, ff, noise])
        self._n = len(self.tables)
        # plain floats, read once per step: K_h, B_h, sigma_0, c
        self._gains = (float(params.stiffness), float(params.damping), float(params.noise_floor),
                       float(params.noise_gain))

    # The 1 kHz loop's lists, made at the first force() (a batch of trials reads the tables and never
    # needs them: ~5 ms a 13 s person).  A cached_property leaves a plain instance attribute behind,
    # so later steps pay nothing for the laziness.
    @functools.cached_property
    def _cols(self) -> tuple[list, ...]:
        # one flat list of Python floats per column, indexed once per step; not a list of rows:
        # 27,000 row lists a trial would each be tracked by the cyclic garbage collector and
        # trigger ~35 collections a trial (~10 ms, measured)
        return tuple(col.tolist() for col in self.tables.T)

    @functools.cached_property
    def _err(self) -> tuple[list, ...]:
        # the errors the delayed human sees, by step (written as the trial runs)
        return tuple([0.0] * (self._n + 1) for _ in range(4))

    def force(self, k: int, x: float, y: float, vx: float, vy: float) -> tuple[float, float]:
        """Force on the handle at step ``k`` given the handle state, N."""
        i = k if k < self._n else self._n - 1
        px, py, pvx, pvy, fx, fy, nx, ny = self._cols
        ex, ey, evx, evy = px[i] - x, py[i] - y, pvx[i] - vx, pvy[i] - vy
        if self.delay_steps:
            kd = k - self.delay_steps
            dx, dy, dvx, dvy = self._err
            dx[k], dy[k], dvx[k], dvy[k] = ex, ey, evx, evy
            if kd >= 0:
                ex, ey, evx, evy = dx[kd], dy[kd], dvx[kd], dvy[kd]
            else:
                ex = ey = evx = evy = 0.0
        kh, bh, s0, c = self._gains
        ux = fx[i] + kh * ex + bh * evx
        uy = fy[i] + kh * ey + bh * evy
        return (ux + nx[i] * (s0 + c * abs(ux)),
                uy + ny[i] * (s0 + c * abs(uy)))


def ar1(white: np.ndarray, a: float, y_before: np.ndarray) -> np.ndarray:
    """Unit-variance AR(1) noise ``y[k] = a y[k-1] + sqrt(1 - a^2) w[k]``, each column from its own ``y[-1]``.

    Parameters
    ----------
    white : ndarray, shape (n, m)
        Unit-variance white noise ``w``.
    a : float
        The pole, ``exp(-dt / tau)`` in [0, 1).
    y_before : ndarray, shape (m,)
        ``y[-1]`` (a stationary draw: unit variance).

    Returns
    -------
    ndarray, shape (n, m)
        The same doubles as ``scipy.signal.lfilter([sqrt(1 - a^2)], [1, -a], white, axis=0,
        zi=a * y_before)`` (tested), without importing scipy.signal (1 s, with scipy.stats).
    """
    g = math.sqrt(1.0 - a * a)
    out = np.empty_like(white, dtype=float)
    for c in range(white.shape[1]):
        y = float(y_before[c])
        col = white[:, c].tolist()
        for k, w in enumerate(col):
            y = col[k] = g * w + a * y
        out[:, c] = col
    return out


def make_human(profile: str, track: Track, n_steps: int, seed, dt: float = DT, **overrides) -> ScriptedHuman:
    """A :class:`ScriptedHuman` of ``profile`` with parameter ``overrides`` (the impedance law
    whatever the profile; :func:`assistlab.trials.humans.make_human` gives the adaptive and
    optimal people their own)."""
    return ScriptedHuman(profile_params(profile, **overrides), track, n_steps, seed, dt)
