"""The physics of N PTrack-v0 episodes as arrays: one pymunk space, the people's law over the batch.

:class:`BatchEpisodes` steps the sub-environments of
:class:`~assistlab.trials.env.vector.PTrackVectorEnv` together when they are the common
kind (:func:`batchable`: phase ``"time"``, the error to the intent, plain scripted people,
no adaptation): every tick of a control period is the stepping kernel's tick
(:mod:`assistlab.trials.kernel`; the same order and the same arithmetic per episode), with
the bodies in one :class:`~assistlab.app.batch.BatchWorld`, the people's impedance law
(:class:`~assistlab.trials.humans.batch.ScriptedPeople`, the trial batch's) evaluated over the
batch with each episode at its own tick, and the devices' limits on arrays
(:func:`~assistlab.app.batch.clip_rows`, :func:`~assistlab.app.batch.wall_rows`).  An
autoreset places its own episodes' bodies and people; the rest of the batch stays as it is.  Each episode's rows, reward,
observation and metrics are the single environment's for its seed and actions
(``tests/trials/env/test_env_native_vector.py``, to 1e-12: ``numpy.hypot`` and
``math.hypot`` may differ in the last bit).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from assistlab.app.batch import BatchWorld, clip_rows, wall_rows
from assistlab.app.device import HUMAN_FORCE_MAX, ROBOT_FORCE_MAX, LimitCounts
from assistlab.app.track import GOAL_RADIUS, GOAL_SPEED, at_goal
from assistlab.models.basics.errors import InputError
from assistlab.models.plant import DT, WORKSPACE
from assistlab.trials.env.options import reference_rows
from assistlab.trials.humans import person_params
from assistlab.trials.humans.batch import ScriptedPeople, vectorised
from assistlab.trials.loop import LogView
from assistlab.trials.metrics import trial_metrics
from assistlab.trials.schema import LOG_COLUMNS


def batchable(env) -> bool:
    """Whether :class:`BatchEpisodes` steps sub-environments like ``env`` (a PTrackEnv)."""
    if env.phase != "time" or env.error_to != "intent" or env.learner is not None:
        return False
    _, person, _, _ = env.episode_person(0)
    return vectorised(person)


class BatchEpisodes:
    """N episodes of PTrack-v0 stepped as one batch (module docstring).

    Parameters
    ----------
    envs : list of PTrackEnv
        The sub-environments (their options, generators and tracks; all :func:`batchable`,
        with the same options).
    """

    def __init__(self, envs):
        self.envs = list(envs)
        n = self.n = len(self.envs)
        first = self.envs[0]
        self.track = first.track
        self.steps = first.steps_per_action
        self.per_action = first.force_per_action
        self.weights = first.reward_weights
        self.ref = np.array(reference_rows(first.reference))    # (T, 10), held past its end
        self.goal = np.array(self.track.goal, dtype=float)
        start = np.array([*self.track.start, 0.0, 0.0])
        self.xi = np.tile(start, (n, 1))                        # each episode's state xi[k] (frozen at its end)
        self.hum = np.zeros((n, 2))                             # u_h[k] as measured
        self.k = np.zeros(n, dtype=np.int64)
        self.n_max = np.ones(n, dtype=np.int64)
        self.counts = np.zeros((n, 3), dtype=np.int64)          # human saturated, robot saturated, wall
        self._h_end = np.zeros(n, dtype=np.int64)               # human saturations at the time limit's state
        self.returns = np.zeros(n)
        self.bufs = [None] * n
        self.views = [None] * n
        self.people = [None] * n
        self.infos = [None] * n
        self._box = tuple(np.array(c, dtype=float) for c in zip(*WORKSPACE))     # (lo, hi) corners, m
        self._world = None                                      # BatchWorld, built at the first begin
        self._people = None                                     # ScriptedPeople, likewise
        self.stale = True                                       # episodes were reset: begin() must place them

    # -- the people (ScriptedPeople, each episode at its own tick) and the devices -------
    def _human(self, idx, ids: np.ndarray, T: np.ndarray | None = None) -> np.ndarray:
        """The forces of the people ``idx`` (a slice or indices; ``ids`` as indices) at their ticks, through the sensor (N).

        ``T``: their table rows at their ticks, when the caller has them.
        """
        u = self._people.force_at(self.k[idx], self.xi[idx], idx, T)
        return clip_rows(u, HUMAN_FORCE_MAX, self.counts[:, 0], ids)

    def _command(self, f: np.ndarray, idx, ids: np.ndarray) -> np.ndarray:
        """The robot forces rendered for the commands ``f`` to the devices ``idx`` (saturated, plus the wall), N."""
        f = clip_rows(f.copy(), ROBOT_FORCE_MAX, self.counts[:, 1], ids)
        return wall_rows(f, self.xi[idx], self._box, self.counts[:, 2], ids)

    # -- episodes ---------------------------------------------------------------------
    def reset(self, i: int, seed: int | None) -> dict:
        """Start the episode of sub-environment ``i`` as its ``reset(seed=seed)`` does; its info (then :meth:`begin`)."""
        env = self.envs[i]
        gym.Env.reset(env, seed=seed)                 # the generator seeded as the single environment's reset seeds it
        episode_seed, person, profile, n_max = env.episode_person(seed)
        self.people[i] = person
        self.n_max[i], self.k[i], self.returns[i] = n_max, 0, 0.0
        self.counts[i] = 0
        self.xi[i] = (*self.track.start, 0.0, 0.0)
        self.bufs[i] = np.empty((n_max, len(LOG_COLUMNS)))
        self.views[i] = LogView(self.bufs[i], self.track)
        self.infos[i] = {"seed": episode_seed, "human": profile, "human_params": person_params(person)}
        self.stale = True
        return dict(self.infos[i])

    def begin(self, fresh: np.ndarray) -> None:
        """After resets: the ``fresh`` episodes' bodies and people in place, and their tick 0's person force sensed.

        The first begin builds the world and the people; later ones touch only the fresh
        episodes (an autoreset costs its own episodes, not the batch).
        """
        if self._world is None:
            self._world = BatchWorld(self.xi, dt=DT)
            self._people = ScriptedPeople(self.people)
        elif len(fresh):
            self._world.place(fresh, self.xi[fresh])
            self._people.replace(fresh, [self.people[i] for i in fresh.tolist()], self.k)
        self.stale = False
        if len(fresh):
            self.hum[fresh] = self._human(fresh, fresh)

    def observations(self) -> np.ndarray:
        """Every episode's observation (PTrackEnv's layout), (N, OBS_SIZE)."""
        t = self.k * DT
        ref = self.ref[np.minimum(self.k, len(self.ref) - 1)]
        return np.hstack([self.xi, self.hum, ref, t[:, None], np.ones((self.n, 1)), t[:, None]])

    def step(self, actions: np.ndarray, idx: np.ndarray):
        """One control period of the episodes ``idx`` under ``actions (len(idx), 2)``.

        Returns ``rewards, terminated, truncated`` (each over ``idx``) and the infos of the
        episodes that ended ({position in idx: info}).
        """
        f = np.asarray(actions, dtype=np.float64) * self.per_action
        if not np.isfinite(f).all():
            raise InputError(f"PTrack-v0: the action must be finite, got {actions.tolist()}")
        m = len(idx)
        w = self.weights
        eff_h, eff_r, err = np.zeros(m), np.zeros(m), np.zeros(m)
        stop = np.minimum(self.k[idx] + self.steps, self.n_max[idx])
        goal = np.zeros(m, dtype=bool)
        run = np.arange(m)                    # positions in idx still ticking this period
        gx, gy = self.goal.tolist()
        r2, v2 = GOAL_RADIUS**2, GOAL_SPEED**2
        u = np.zeros((self.n, 2))
        k0 = self.k[idx].copy()
        chunk = np.empty((self.steps, m, len(LOG_COLUMNS)))     # tick t of the period: row k0 + t of each member
        truncating = bool(np.any(stop < k0 + self.steps) or np.any(stop == self.n_max[idx]))
        every = m == self.n                      # all the batch steps (idx is 0 .. n-1): slices, no gathers
        for t in range(self.steps):
            full = every and len(run) == m
            j = slice(None) if full else idx[run]        # the members' rows of the batch's arrays
            jj = idx if full else j                      # ... as indices
            rs = slice(None) if full else run            # their positions in idx
            r = self._command(f[rs], j, jj)
            h, k, xi = self.hum[j], self.k[j], self.xi[j]
            row = chunk[t]
            row[rs, 0] = k * DT
            row[rs, 1:5] = xi
            row[rs, 5:7] = h
            row[rs, 7:9] = r
            # the goal ends an episode at its row k (those forces never applied): the kernel's own scalar test near it
            d = xi[:, 0:2] - self.goal
            near = np.flatnonzero((d * d).sum(axis=1) < 1.01 * r2)
            if len(near):
                at = np.zeros(len(run), dtype=bool)
                for q in near.tolist():
                    x, y, vx, vy = xi[q].tolist()
                    at[q] = (x - gx) ** 2 + (y - gy) ** 2 < r2 and vx * vx + vy * vy < v2
                if at.any():
                    goal[run[at]] = True
                    keep = ~at
                    run, h, r, k = run[keep], h[keep], r[keep], k[keep]
                    if not len(run):
                        break
                    full, j = False, idx[run]
                    jj, rs = j, run
            eff_h[rs] += np.hypot(h[:, 0], h[:, 1])
            eff_r[rs] += np.hypot(r[:, 0], r[:, 1])
            if full:
                np.add(h, r, out=u)
            else:
                u[:] = 0.0
                u[j] = h + r
            self._world.step(u)               # eq. (3) for every body (the others have no force; theirs is never read)
            self.k[j] = k = k + 1
            self.xi[j] = self._world.state()[j]
            T = self._people.rows(k, j)                                       # the people's rows at k
            dp = self.xi[j, 0:2] - T[:, 0:2]                                  # to the intended position at k
            err[rs] += np.hypot(dp[:, 0], dp[:, 1])
            if truncating:                    # some episode meets its time limit in this period
                limit = k == self.n_max[j]
                if np.count_nonzero(limit):   # the single environment senses after its metrics: count them without it
                    self._h_end[jj[limit]] = self.counts[jj[limit], 0]
            self.hum[j] = self._human(j, jj, T)   # the next tick's (or the next observation's) person force
            if truncating:                    # (otherwise every episode runs the period's ticks to its end)
                going = k < stop[rs]
                if not going.all():
                    run = run[going]
                    if not len(run):
                        break
        logged = self.k[idx] - k0 + goal              # the ticks run; a goal's row is logged where it stops
        for q, (p, start, count) in enumerate(zip(idx.tolist(), k0.tolist(), logged.tolist())):
            self.bufs[p][start:start + count] = chunk[:count, q]
        # a period that arrives at the goal ends there: its row, with the action held
        arrived = np.flatnonzero(~goal & (self.k[idx] < self.n_max[idx]))
        for q in arrived.tolist():
            p = int(idx[q])
            if at_goal(*self.xi[p].tolist(), self.goal):
                r = self._command(f[q:q + 1], idx[q:q + 1], idx[q:q + 1])[0]
                self.bufs[p][self.k[p]] = (self.k[p] * DT, *self.xi[p].tolist(), *self.hum[p].tolist(), *r.tolist())
                goal[q] = True
        rewards = -DT * (w["human"] * eff_h + w["error"] * err + w["robot"] * eff_r)
        self.returns[idx] += rewards
        truncated = ~goal & (self.k[idx] == self.n_max[idx])
        infos = {q: {"metrics": self._finish(int(idx[q]), bool(goal[q]))} for q in np.flatnonzero(goal | truncated).tolist()}
        return rewards, goal, truncated, infos

    def _finish(self, p: int, reached: bool) -> dict:
        rows = int(self.k[p]) + 1 if reached else int(self.k[p])
        view = self.views[p]
        log = view.arrays(rows)
        log["track"] = self.track.polyline()
        intended = self.people[p].intended_pos
        log["intent_pos"] = intended[np.minimum(np.arange(rows), len(intended) - 1)]
        h, r, wall = (int(c) for c in self.counts[p])
        if not reached:
            h = int(self._h_end[p])
        metrics = trial_metrics(log, self.track, DT, reached, LimitCounts(human_saturated=h, robot_saturated=r, workspace=wall),
                                lateral=view.lateral(rows))
        metrics["return"] = float(self.returns[p])
        return metrics
