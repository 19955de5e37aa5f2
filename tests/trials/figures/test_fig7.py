"""The figure of paper Fig. 7 (assistlab.trials.figures.fig7): its panels, line styles and the relative rows."""

import numpy as np
import pytest
import reference_builders as refs

from assistlab import controllers
from assistlab.models.reference import Reference
from assistlab.trials.figures import fig7
from assistlab.trials.figures.output import png_bytes

A, B = refs.plant()


@pytest.fixture(scope="module")
def ref_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("fig7") / "ref.npz"
    refs.random_reference(1000, seed=11, force_peak=15.0, correlation=0.3).save(path)   # 1 s: the layout only
    return path


@pytest.mark.slow
def test_fig7_layout(ref_path):
    ref = Reference.load(ref_path)
    planned = controllers.plan_paper_set(A, B, refs.DT, ref)
    f = fig7.draw(ref, planned)
    axes = f.get_axes()
    assert len(axes) == 10
    assert [ax.get_ylabel() for ax in axes[::2]] == [r[0] for r in fig7.ROWS]
    assert len(axes[0].get_lines()) == 4 and len(axes[1].get_lines()) == 4     # gains: (a)-(d)
    assert len(axes[2].get_lines()) == 1                                        # variance: black
    styles = [line.get_linestyle() for line in axes[0].get_lines()]
    assert styles == [":", "-.", "--", "-"]
    assert png_bytes(f)[:4] == b"\x89PNG"
    f = fig7.draw(ref, planned, relative=True)
    axes = f.get_axes()
    assert len(axes) == 12 and axes[10].get_ylabel() == "position gain / (b)"
    ratios = [line.get_ydata() for line in axes[10].get_lines()[:2]]          # (c), (d)
    assert np.nanmin(ratios[0]) >= 1 - 1e-12 and np.nanmax(ratios[1]) <= 1 + 1e-12
