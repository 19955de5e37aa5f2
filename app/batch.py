"""Many simulated devices at once: N point masses in one pymunk space, and the devices' limits on arrays.

:class:`BatchWorld` holds one body per trial in one Chipmunk space and steps them all with
one ``cpSpaceStep``; forces go in and states come out as one buffer each
(``pymunk.batch``).  The bodies do not touch (no shapes), and Chipmunk integrates each body
on its own, so every trial's state is, bit for bit, the one its own
:class:`~assistlab.app.world.World` reaches under the same forces (``tests/app/test_batch_world.py``).

:class:`BatchDevice` is :class:`~assistlab.app.device.SimulatedDevice` for the trials of a
batch: the force sensor's and the actuator's saturation and the workspace wall, counted per
trial.  The common case (nothing saturated, inside the box) is a few array operations; a
trial at a limit gets the single device's own scalar code for that tick.
"""

from __future__ import annotations

import numpy as np
import pymunk
import pymunk.batch as pmb
from pymunk._chipmunk import lib as _cp

from assistlab.app.device import HUMAN_FORCE_MAX, ROBOT_FORCE_MAX, LimitCounts, clip_norm, wall_push
from assistlab.models.plant import DAMPING, DT, MASS, WORKSPACE

_FORCE = pmb.BodyFields.FORCE
_STATE = pmb.BodyFields.POSITION | pmb.BodyFields.VELOCITY


class BatchWorld:
    """N point masses with explicit viscous damping in one pymunk space (:class:`~assistlab.app.world.World` each).

    Parameters
    ----------
    states : array_like, shape (N, 4)
        Initial ``(x, y, vx, vy)`` of each body, m and m/s.
    mass, damping, dt : float
        M (kg), D (Ns/m) and the step (s), as :class:`~assistlab.app.world.World`.
    """

    def __init__(self, states, mass: float = MASS, damping: float = DAMPING, dt: float = DT):
        self.mass, self.damping, self.dt = float(mass), float(damping), float(dt)
        self._build(np.asarray(states, dtype=float).reshape(-1, 4))

    def _build(self, states: np.ndarray) -> None:
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self._bodies = []
        for x, y, vx, vy in states.tolist():
            body = pymunk.Body(self.mass, float("inf"))
            self.space.add(body)
            body.position = (x, y)
            body.velocity = (vx, vy)
            self._bodies.append(body)
        self.space.step(0.0)       # pymunk's checks of the new bodies, once (a zero step moves nothing)
        self._cp_space = self.space._space
        self.n = len(states)
        self._force = np.zeros((self.n, 2))
        self._in = pmb.Buffer()
        self._in.set_float_buf(self._force)
        self._out = pmb.Buffer()
        # pymunk.batch's get/set of all bodies, with their argument structs made once (not per tick)
        self._set = self._batched(_FORCE, self._in)
        self._get = self._batched(_STATE, self._out)
        self._set_fn = pmb.ffi.addressof(pmb.lib, "pmSpaceBodySetIteratorFuncBatched")
        self._get_fn = pmb.ffi.addressof(pmb.lib, "pmSpaceBodyGetIteratorFuncBatched")
        pmb.get_space_bodies(self.space, _STATE, self._out)
        # the states as a view of pymunk's own output array: every later read writes the same memory
        # (the array holds exactly the bodies' four numbers and never grows), so no copy per tick
        self._where = pmb.ffi.cast("uintptr_t", self._out._float_arr.arr)
        self._state = np.frombuffer(self._out.float_buf(), dtype=np.float64).reshape(self.n, 4)

    def state(self) -> np.ndarray:
        """``(x, y, vx, vy)`` of every body, (N, 4), m and m/s (updated in place by :meth:`step`)."""
        return self._state

    def step(self, u: np.ndarray) -> None:
        """Advance every body one ``dt`` under its total applied force ``u (N, 2)`` (N), as ``World.step``."""
        np.subtract(u, self.damping * self._state[:, 2:4], out=self._force)     # u - D v[k]
        forces = self._in._float_arr
        forces.num = 0                              # as set_space_bodies: read from the start
        pmb.lib.cpSpaceEachBody(self._cp_space, self._set_fn, self._set)
        forces.num = 2 * self.n
        _cp.cpSpaceStep(self._cp_space, self.dt)
        self._out.clear()
        pmb.lib.cpSpaceEachBody(self._cp_space, self._get_fn, self._get)
        if pmb.ffi.cast("uintptr_t", self._out._float_arr.arr) != self._where:
            raise RuntimeError("pymunk moved its batch output array: the state view is stale")

    def place(self, idx, states) -> None:
        """Put the bodies ``idx`` (indices) at ``states (len(idx), 4)`` (m, m/s); the others keep theirs.

        As a new space built at those states (a body's step reads only its own position and
        velocity), without rebuilding the space: an episode's restart in a batch.
        """
        states = np.asarray(states, dtype=float).reshape(-1, 4)
        for i, (x, y, vx, vy) in zip(np.asarray(idx).tolist(), states.tolist()):
            body = self._bodies[i]
            body.position = (x, y)
            body.velocity = (vx, vy)
            self._state[i] = (x, y, vx, vy)

    @staticmethod
    def _batched(fields, buffer):
        data = pmb.ffi.new("pmBatchedData *")
        data.fields = fields.value
        data.floatArray = buffer._float_arr
        data.intArray = buffer._int_arr
        return data

    def keep(self, mask: np.ndarray) -> None:
        """Keep the bodies where ``mask (N,)`` is True, at their states (a new space holds them)."""
        self._build(self._state[mask].copy())


class BatchDevice:
    """:class:`~assistlab.app.device.SimulatedDevice` for the trials of a batch.

    Parameters
    ----------
    world : BatchWorld
    human_force_max, robot_force_max : float
        Saturation limits (norm), N.
    workspace : ((float, float), (float, float))
        m.

    Attributes
    ----------
    counts : ndarray of int, shape (N, 3)
        Ticks at a limit per trial (its row stays when the trial leaves the batch):
        human force saturated, robot force saturated, at the workspace wall.
    """

    def __init__(self, world: BatchWorld, human_force_max: float = HUMAN_FORCE_MAX,
                 robot_force_max: float = ROBOT_FORCE_MAX, workspace=WORKSPACE):
        self.world = world
        self.human_force_max = float(human_force_max)
        self.robot_force_max = float(robot_force_max)
        (self.x_min, self.x_max), (self.y_min, self.y_max) = workspace
        self._lo, self._hi = np.array([self.x_min, self.y_min]), np.array([self.x_max, self.y_max])
        self.counts = np.zeros((world.n, 3), dtype=np.int64)
        self.rows = np.arange(world.n)      # the counts' row of each body

    def limits(self, i: int) -> LimitCounts:
        """Trial ``i``'s counts (its row of :attr:`counts`) as the single device reports them."""
        h, r, w = (int(c) for c in self.counts[i])
        return LimitCounts(human_saturated=h, robot_saturated=r, workspace=w)

    def keep(self, mask: np.ndarray) -> None:
        """Keep the trials where ``mask`` is True (and their bodies)."""
        self.world.keep(mask)
        self.rows = self.rows[mask]

    def sense_human(self, f: np.ndarray) -> np.ndarray:
        """The forces the sensors read when the people push with ``f (n, 2)`` N (in place, returned)."""
        return clip_rows(f, self.human_force_max, self.counts[:, 0], self.rows)

    def command_robot(self, f: np.ndarray) -> np.ndarray:
        """The robot forces rendered for the commands ``f (n, 2)`` N: saturated, plus the wall (in place)."""
        clip_rows(f, self.robot_force_max, self.counts[:, 1], self.rows)
        return wall_rows(f, self.world.state(), (self._lo, self._hi), self.counts[:, 2], self.rows)

    def step(self, h: np.ndarray, r: np.ndarray) -> None:
        """Render one period with the sensed human forces ``h`` and the rendered robot forces ``r`` ((n, 2), N)."""
        self.world.step(h + r)


def clip_rows(f: np.ndarray, fmax: float, counts: np.ndarray, rows) -> np.ndarray:
    """Saturate each row of ``f (n, 2)`` (N) to the norm ``fmax``, in place, as :func:`~assistlab.app.device.clip_norm`.

    ``counts[rows[j]] += 1`` for each row ``j`` saturated (``counts``: a view of a count column).
    """
    fx, fy = f[:, 0], f[:, 1]
    # NaN, the infinities and squares that overflow fail the comparison: they take the single device's path
    over = ~(fx * fx + fy * fy <= fmax * fmax)
    if np.count_nonzero(over):
        for j in np.flatnonzero(over).tolist():
            f[j] = clip_norm(float(fx[j]), float(fy[j]), fmax)[:2]
            counts[rows[j]] += 1
    return f


def wall_rows(f: np.ndarray, states: np.ndarray, box, counts: np.ndarray, rows) -> np.ndarray:
    """Add the workspace wall's push to the forces ``f (n, 2)`` (N) of the handles at ``states (n, 4)``, in place.

    ``box``: the arrays ``(lo, hi)`` of the workspace corners, m; ``counts[rows[j]] += 1`` for
    each handle ``j`` outside it (:func:`~assistlab.app.device.wall_push` gives its force).
    """
    lo, hi = box
    p = states[:, 0:2]
    if np.count_nonzero(p < lo) or np.count_nonzero(p > hi):
        out = ((p < lo) | (p > hi)).any(axis=1)
        xs, ys = (float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1]))
        for j in np.flatnonzero(out).tolist():
            f[j] = wall_push(float(f[j, 0]), float(f[j, 1]), *states[j].tolist(), xs, ys)
            counts[rows[j]] += 1
    return f
