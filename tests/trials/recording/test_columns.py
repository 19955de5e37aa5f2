"""Arrow columns built straight from NumPy (assistlab.trials.recording.columns) against Rerun's archetypes.

Each column must be the one ``rr.Scalars.columns`` / ``rr.Points2D.columns`` /
``rr.Arrows2D.columns`` builds from the same values (same descriptor, Arrow type and
values), and a recording written with them must read back what was sent.
"""

import numpy as np
import pytest
import rerun as rr
from recording_helpers import read_chunks

from assistlab.trials.recording import columns


@pytest.fixture(autouse=True)
def strict():
    rr.set_strict_mode(True)
    yield


def _only(column_list):
    (column,) = list(column_list)
    return column


@pytest.mark.parametrize("width", [1, 2, 4])
def test_scalars_equal_rerun_archetype_column(width):
    rng = np.random.default_rng(width)
    buf = rng.standard_normal((301, 9))
    for values in (buf[:, 1:1 + width],              # a strided view of a log buffer
                   np.ascontiguousarray(buf[:, :width]),
                   buf[:, [8, 2, 5, 0][:width]],      # fancy-indexed gain entries
                   np.arange(301 * width).reshape(301, width)):   # integers: converted to float64
        mine = columns.scalars(values)
        theirs = _only(rr.Scalars.columns(scalars=values))
        assert mine.component_descriptor() == theirs.component_descriptor()
        a, b = mine.as_arrow_array(), theirs.as_arrow_array()
        assert a.type == b.type and a.equals(b)
        np.testing.assert_array_equal(a.values.to_numpy().reshape(-1, width), np.asarray(values, dtype=np.float64))


def test_vectors2d_equal_points_and_arrows_columns():
    rng = np.random.default_rng(7)
    pos = rng.standard_normal((50, 9))[:, 1:3]
    vec = 2e-3 * rng.standard_normal((50, 2))
    theirs = _only(rr.Points2D.columns(positions=pos))
    mine = columns.vectors2d(columns.POSITIONS, pos)
    assert mine.component_descriptor() == theirs.component_descriptor()
    assert mine.as_arrow_array().equals(theirs.as_arrow_array())
    arrows = {str(c.component_descriptor()): c for c in rr.Arrows2D.columns(origins=pos, vectors=vec)}
    for descriptor, values in ((columns.ORIGINS, pos), (columns.VECTORS, vec)):
        theirs = arrows[str(descriptor)]
        mine = columns.vectors2d(descriptor, values)
        assert mine.component_descriptor() == theirs.component_descriptor()
        assert mine.as_arrow_array().equals(theirs.as_arrow_array())


def test_written_columns_read_back_exactly(tmp_path):
    path = tmp_path / "c.rrd"
    ticks = np.arange(1000, 1600, dtype=np.int64)
    values = np.random.default_rng(3).standard_normal((600, 9))[:, 3:5]
    pos = np.random.default_rng(4).standard_normal((600, 2))
    rec = rr.RecordingStream("assistlab-test", recording_id="columns")
    rec.set_sinks(rr.FileSink(str(path)))
    index = columns.index(ticks, 1_000_000)
    rec.send_columns("/signals/x", index, [columns.scalars(values)])
    rec.send_columns("/world/mass", index, [columns.vectors2d(columns.POSITIONS, pos)])
    rec.disconnect()
    chunks = read_chunks(path)
    (batch, static), = chunks["/signals/x"]
    assert not static
    np.testing.assert_array_equal(batch.column("tick").to_numpy(), ticks)
    # sim_time: integer nanoseconds, k * 1 ms exactly
    np.testing.assert_array_equal(batch.column("sim_time").cast("int64").to_numpy(), ticks * 1_000_000)
    back = batch.column("Scalars:scalars").values.to_numpy().reshape(-1, 2)
    assert np.array_equal(back, values)
    (batch, _), = chunks["/world/mass"]
    back = np.array(batch.column("Points2D:positions").to_pylist()).reshape(-1, 2)
    assert np.array_equal(back, pos.astype(np.float32))


def test_property_values_equal_any_values():
    items = {"participant": "S01", "seed": np.int64(3), "theta": np.float64(-0.05), "rows": 12, "duration": 10.7,
             "status": "running"}
    mine = rr.chunk.Chunk.from_property("trial", columns.values(items)).to_record_batch()
    batches = {k: [v] if isinstance(v, str) else np.atleast_1d(v) for k, v in items.items()}
    theirs = rr.chunk.Chunk.from_property("trial", rr.AnyValues(**batches)).to_record_batch()
    names = [n for n in theirs.schema.names if n != "rerun.controls.RowId"]
    assert sorted(n for n in mine.schema.names if n != "rerun.controls.RowId") == sorted(names)
    for name in names:
        assert mine.schema.field(name).equals(theirs.schema.field(name), check_metadata=True), name
        assert mine.column(name).equals(theirs.column(name)), name
