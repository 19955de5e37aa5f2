"""Arrow columns for ``send_columns``, built straight from NumPy (rerun-sdk 0.41).

``rr.Scalars.columns(scalars=a)`` and its kin validate and convert through
attrs classes, component batches and a re-partition: ~0.4 ms of Python a call
for the same Arrow array, about a third of the main thread's share of a
recording (measured on a 10.7 s trial, 2026-12-16).  The functions here build
that array directly: the values as one contiguous buffer (zero-copy into
pyarrow), and the list offsets of each row, cached per shape.  The Arrow types
and component descriptors are Rerun's own, taken once from its archetypes, and
``tests/trials/recording/test_columns.py`` checks each column against the
archetype's, value for value.  :func:`values` does the same for the recording
properties (``rr.AnyValues``).

:func:`index` builds the two timelines of every row of a recording: ``sim_time``
(a duration, integer ns, ``k dt`` exactly) and ``tick`` (the step ``k``).
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import rerun as rr

#: the components written at 1 kHz and at display rate, as Rerun's archetypes describe them
SCALARS = rr.Scalars.descriptor_scalars()
POSITIONS = rr.Points2D.descriptor_positions()
ORIGINS = rr.Arrows2D.descriptor_origins()
VECTORS = rr.Arrows2D.descriptor_vectors()
#: Rerun's Arrow type of one 2D vector (a fixed-size list of two float32)
_VEC2 = list(rr.Points2D.columns(positions=np.zeros((1, 2))))[0].as_arrow_array().type.value_type

_OFFSETS: dict = {}


class _Batch:
    """A ``rerun.ComponentBatchLike``: an Arrow array as it is."""

    __slots__ = ("_array",)

    def __init__(self, array: pa.Array):
        self._array = array

    def as_arrow_array(self) -> pa.Array:
        return self._array


def _offsets(rows: int, width: int) -> np.ndarray:
    """List offsets of ``rows`` rows of ``width`` instances each, int32, shape (rows + 1,); cached."""
    key = (rows, width)
    if key not in _OFFSETS:
        if len(_OFFSETS) >= 64:
            _OFFSETS.clear()
        _OFFSETS[key] = np.arange(0, rows * width + 1, width, dtype=np.int32)
    return _OFFSETS[key]


def scalars(values: np.ndarray) -> rr.ComponentColumn:
    """The ``Scalars`` column of ``values``: row k holds the w float64 instances ``values[k]``.

    Equal to ``rr.Scalars.columns(scalars=values)``.

    Parameters
    ----------
    values : array_like, shape (n, w)
        One row per step, in the signal's unit; any real dtype (converted to float64, copied
        only when not already contiguous float64).

    Returns
    -------
    rerun.ComponentColumn
        n rows of w instances, for ``send_columns``.
    """
    v = np.ascontiguousarray(values, dtype=np.float64)
    return rr.ComponentColumn(SCALARS, _Batch(pa.array(v.reshape(-1))), offsets=_offsets(v.shape[0], v.shape[1]))


def vectors2d(descriptor, values: np.ndarray) -> rr.ComponentColumn:
    """A column of one 2D vector a row: Points2D positions, Arrows2D origins or vectors.

    Rerun stores these as float32, like ``rr.Points2D.columns(positions=values)``.

    Parameters
    ----------
    descriptor : rerun.ComponentDescriptor
        :data:`POSITIONS`, :data:`ORIGINS` or :data:`VECTORS`.
    values : array_like, shape (n, 2)
        One vector per row, m.

    Returns
    -------
    rerun.ComponentColumn
    """
    v = np.ascontiguousarray(values, dtype=np.float32)
    array = pa.FixedSizeListArray.from_arrays(pa.array(v.reshape(-1)), type=_VEC2)
    return rr.ComponentColumn(descriptor, _Batch(array), offsets=_offsets(v.shape[0], 1))


def values(items: dict) -> list:
    """One batch a key for ``rr.chunk.Chunk.from_property``: what ``rr.AnyValues(**batches)`` gives
    for one-element batches (a str as ``string``, a number as its NumPy dtype's Arrow type), without
    its ~0.08 ms of Python a value."""
    return [rr.DescribedComponentBatch(_Batch(pa.array([v] if isinstance(v, str) else np.atleast_1d(v))),
                                       rr.ComponentDescriptor(k)) for k, v in items.items()]


def index(ticks: np.ndarray, dt_ns: int) -> list:
    """The timelines of the rows ``ticks``: ``sim_time = ticks * dt_ns`` (a duration, ns) and ``tick``.

    Parameters
    ----------
    ticks : ndarray of int64, shape (n,)
        Control steps k.
    dt_ns : int
        The step, ns (integer: float seconds would truncate).

    Returns
    -------
    list of rerun.TimeColumn
    """
    return [rr.TimeColumn("sim_time", duration=(ticks * dt_ns).astype("timedelta64[ns]")),
            rr.TimeColumn("tick", sequence=ticks)]
