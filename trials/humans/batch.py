"""Scripted people of many trials at once: the impedance law of :mod:`assistlab.trials.humans.scripted` with a trial axis.

:class:`ScriptedPeople` holds the tables and gains of the members of a batch who are plain
:class:`~assistlab.trials.humans.scripted.ScriptedHuman` people (any profile, intent and
delay) and returns their forces of one tick as one array: for each member, bit for bit the
force its own :meth:`ScriptedHuman.force <assistlab.trials.humans.scripted.ScriptedHuman.force>`
returns (the same operations in the same order), the delayed errors kept in a ring of the last
``max(delay) + 1`` ticks.  The members share a tick (:meth:`force`, the trial batch of
:mod:`assistlab.trials.batch`) or each has its own (:meth:`force_at`, the episodes of the
vector environment, whose member slots take a new person at an autoreset: :meth:`replace`).
"""

from __future__ import annotations

import numpy as np

from assistlab.trials.humans.scripted import ScriptedHuman


def vectorised(person) -> bool:
    """Whether ``person``'s law is the plain scripted one that :class:`ScriptedPeople` evaluates."""
    return type(person) is ScriptedHuman


def _gains(person: ScriptedHuman) -> list[float]:
    p = person.params
    return [p.stiffness, p.damping, p.noise_floor, p.noise_gain]


class ScriptedPeople:
    """The scripted people of a group of trials.

    Parameters
    ----------
    people : list of ScriptedHuman
        Plain scripted people (:func:`vectorised`), one per member.

    Attributes
    ----------
    n : int
        Members still running (:meth:`keep` drops the others).
    """

    def __init__(self, people: list[ScriptedHuman]):
        if not all(vectorised(p) for p in people):
            raise ValueError("ScriptedPeople takes plain ScriptedHuman people only")
        self._people = list(people)
        lengths = np.array([len(p.tables) for p in people])
        self._store(lengths.max())
        self._last = lengths - 1
        self._delay = np.array([p.delay_steps for p in people])
        g = np.array([_gains(p) for p in people], dtype=float)
        self._kh, self._bh, self._s0, self._c = (g[:, i:i + 1].copy() for i in range(4))   # (n, 1) each
        self._ring = np.zeros((int(self._delay.max()) + 1, len(people), 4))   # e[k] of member i in [k % L, i]
        self.n = len(people)
        self._derived()

    def _store(self, width: int) -> None:
        """Each member's table in its own slot of ``width`` rows (the rows past its end unused)."""
        self._width = int(width)
        self._tables = np.zeros((len(self._people) * self._width, 8))    # px py pvx pvy fx fy nx ny
        self._ofs = np.arange(len(self._people)) * self._width         # member i's rows start here
        for at, p in zip(self._ofs.tolist(), self._people):
            self._tables[at:at + len(p.tables)] = p.tables

    def _derived(self) -> None:
        self._shortest = int(self._last.min())
        self._one_delay = _one(self._delay)

    def keep(self, mask: np.ndarray) -> None:
        """Keep the members where ``mask (n,)`` is True (the others' trials have ended)."""
        self._ofs, self._last, self._delay = self._ofs[mask], self._last[mask], self._delay[mask]
        self._kh, self._bh, self._s0, self._c = self._kh[mask], self._bh[mask], self._s0[mask], self._c[mask]
        self._ring = self._ring[:, mask]
        self._people = [p for p, m in zip(self._people, np.asarray(mask).tolist()) if m]
        self.n = int(mask.sum())
        self._derived()

    def replace(self, members, people: list[ScriptedHuman], ticks: np.ndarray) -> None:
        """Members ``members`` (indices) become ``people``, at their tick 0 (no error seen yet); the others keep their state.

        ``ticks (n,)``: each member's last tick evaluated, where a longer delay than the
        ring holds makes it grow (the errors the others saw move to their new slots).  Each
        new table is written into its member's slot, so a replacement costs its people's
        tables, not the batch's (a table longer than the slots widens them all, once).
        """
        if not all(vectorised(p) for p in people):
            raise ValueError("ScriptedPeople takes plain ScriptedHuman people only")
        members = np.asarray(members, dtype=np.int64)
        if not len(members):
            return
        for i, person in zip(members.tolist(), people):
            self._people[i] = person
        lengths = np.array([len(p.tables) for p in people], dtype=np.int64)
        if lengths.max() > self._width:     # a longer table than any slot holds: every slot widens
            self._store(max(lengths.max(), max(len(p.tables) for p in self._people)))
        else:
            for at, person in zip(self._ofs[members].tolist(), people):
                self._tables[at:at + len(person.tables)] = person.tables
        self._last[members] = lengths - 1
        self._delay[members] = [p.delay_steps for p in people]
        g = np.array([_gains(p) for p in people], dtype=float).reshape(-1, 4)
        self._kh[members], self._bh[members], self._s0[members], self._c[members] = (g[:, i:i + 1] for i in range(4))
        L = int(self._delay.max()) + 1
        if L > self._ring.shape[0]:          # a longer delay than the ring holds: the ring grows by zero slots
            self._ring = _regrown(self._ring, L, np.asarray(ticks))
        self._ring[:, members] = 0.0
        self._derived()

    def rows(self, k: np.ndarray, members) -> np.ndarray:
        """Members ``members``' table rows at their ticks ``k`` (held at each table's end), (m, 8)."""
        return self._tables[self._ofs[members] + np.minimum(k, self._last[members])]

    def force(self, k: int, state: np.ndarray) -> np.ndarray:
        """The people's forces of tick ``k`` on the handle states ``state (n, 4)`` (m, m/s); (n, 2), N."""
        i = self._ofs + k if k <= self._shortest else self._ofs + np.minimum(k, self._last)
        T = self._tables[i]                                         # px py pvx pvy fx fy nx ny
        e = T[:, 0:4] - state                                       # (ex, ey, evx, evy)[k]
        L = self._ring.shape[0]
        if L > 1:
            self._ring[k % L] = e
            if self._one_delay is not None:                         # every member's delay the same: one slot
                d = self._one_delay
                e = self._ring[(k - d) % L] if k >= d else np.zeros_like(e)
            else:
                e = self._ring[(k - self._delay) % L, np.arange(self.n)]
                early = k < self._delay                             # no error seen yet
                if np.count_nonzero(early):
                    e[early] = 0.0
        return self._law(T, e, slice(None))

    def force_at(self, k: np.ndarray, state: np.ndarray, members: np.ndarray, T: np.ndarray | None = None) -> np.ndarray:
        """The forces of the members ``members`` (indices, or ``slice(None)`` for all) each at its own tick ``k (m,)``; (m, 2), N.

        ``state (m, 4)``: their handles (m, m/s); ``T``: their :meth:`rows` at ``k``, when the
        caller has them.  Each member's ticks must come in order, one at a time, from 0.
        """
        if T is None:
            T = self.rows(k, members)
        e = T[:, 0:4] - state
        L = self._ring.shape[0]
        if L > 1:
            at = np.arange(self.n) if isinstance(members, slice) else members     # the ring's columns, as indices
            self._ring[k % L, at] = e
            d = self._delay[members]
            e = self._ring[(k - d) % L, at]
            early = k < d
            if np.count_nonzero(early):
                e[early] = 0.0
        return self._law(T, e, members)

    def _law(self, T: np.ndarray, e: np.ndarray, members) -> np.ndarray:
        u = T[:, 4:6] + self._kh[members] * e[:, 0:2] + self._bh[members] * e[:, 2:4]   # ff + K_h e + B_h de, per axis
        return u + T[:, 6:8] * (self._s0[members] + self._c[members] * np.abs(u))      # + n (sigma_0 + c |u|)


def _regrown(ring: np.ndarray, L: int, ticks: np.ndarray) -> np.ndarray:
    """``ring`` (L0, n, 4) as a ring of ``L`` slots: each member's errors at their ticks' new slots."""
    new = np.zeros((L, *ring.shape[1:]))
    L0 = ring.shape[0]
    members = np.arange(ring.shape[1])
    for lag in range(L0):
        kk = ticks - lag
        ok = kk >= 0
        new[kk[ok] % L, members[ok]] = ring[kk[ok] % L0, members[ok]]
    return new


def _one(delays: np.ndarray) -> int | None:
    """The delay (ticks) that every member has, or None when they differ."""
    return int(delays[0]) if len(delays) and bool(np.all(delays == delays[0])) else None
