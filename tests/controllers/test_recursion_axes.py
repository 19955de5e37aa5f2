"""The compiled per-axis pass against the same source run by the interpreter (eq. (12)-(13) as printed:
tests/controllers/test_riccati.py)."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import reference_builders as refs

from assistlab.controllers import recursion_axes
from assistlab.controllers.recursion_axes import axis_blocks, axis_pass, compiled_pass, riccati_axes
from assistlab.controllers.riccati import RiccatiBreakdown

A, B = refs.plant()
A2, B2, R2 = axis_blocks(A, B, np.eye(2) * 1e-2)


def _inputs(T, seed, affine):
    rng = np.random.default_rng(seed)
    qp, qv, s = rng.uniform(1e2, 1e4, T), rng.uniform(1.0, 10.0, T), rng.uniform(0.1, 5.0, T)
    c = rng.normal(0.0, 1e-4, (T - 1, 2)) if affine else np.empty((0, 2))
    return qp, qv, s, c


#: a general per-axis plant (a21 != 0, b1 != 0: every term of the pass does something)
A_GENERAL, B_GENERAL = np.array([[0.999, 1e-3], [-2e-3, 0.997]]), np.array([1e-6, 2.5e-5])


def _run(fn, T, theta, qp, qv, s, c, plant=None):
    a, b = plant or (A2[0], B2[0])
    outs = np.full((T - 1, 2), np.nan), np.full((T, 3), np.nan), np.full(T - 1, np.nan), np.full((T, 2), np.nan)
    end = np.array([qp[-1], 0.0, qv[-1]])
    k = fn(a, b, float(R2[0]), qp, qv, s, theta, c, end, *outs)
    return k, outs


@pytest.mark.parametrize("plant", ["paper", "general"])
@pytest.mark.parametrize("affine", [False, True])
@pytest.mark.parametrize("theta", [0.0, -10.0, -100.0, 0.5])
def test_compiled_pass_is_its_source_bit_for_bit(plant, affine, theta):
    """numba's machine code and CPython's floats give the same IEEE doubles (no fast-math), breakdown step included."""
    T = 1500
    args = _inputs(T, 3, affine)
    plant = None if plant == "paper" else (A_GENERAL, B_GENERAL)
    k_fast, fast = _run(compiled_pass(), T, theta, *args, plant=plant)
    k_slow, slow = _run(axis_pass, T, theta, *args, plant=plant)
    assert k_fast == k_slow
    if theta == -100.0:
        assert 0 < k_fast < T - 2     # breaks down midway: a case where the two could part
    else:
        assert k_fast == -1
    for a, b in zip(fast, slow):
        np.testing.assert_array_equal(a, b)   # NaN where neither wrote, equal bits elsewhere


def test_breakdown_and_a_cost_that_is_not_finite_are_refused():
    T = 300
    q = np.ones((T, 4))
    s = np.ones((T, 2))
    with pytest.raises(RiccatiBreakdown) as info:
        riccati_axes(A2, B2, R2, q * 1e4, s, -1e3)
    assert 0 < info.value.step < T - 2
    q[5, 0] = np.inf
    with pytest.raises(RiccatiBreakdown):
        riccati_axes(A2, B2, R2, q, s, 0.0)


def test_two_steps_and_the_axis_that_breaks_first_going_backward():
    """T = 2 plans; where the axes break at different steps the pass reports the larger k (met first)."""
    sol = riccati_axes(A2, B2, R2, np.ones((2, 4)), np.ones((2, 2)), 0.1, c=np.zeros((1, 4)))
    assert sol.K.shape == (1, 2, 4) and sol.f.shape == (1, 2) and np.all(np.isfinite(sol.Pi))
    T = 300
    q, s = np.ones((T, 4)) * 1e4, np.ones((T, 2))
    steps = []
    for scale in ((1.0, 0.0), (0.0, 1.0)):      # each axis alone carrying the force variance
        with pytest.raises(RiccatiBreakdown) as info:
            riccati_axes(A2, B2, R2, q, s * np.array(scale) + 1e-12, -1e3)
        steps.append(info.value.step)
    s_two = s * np.array([1.0, 2.0])            # the y axis more uncertain: it breaks later in k, sooner backward
    with pytest.raises(RiccatiBreakdown) as both:
        riccati_axes(A2, B2, R2, q, s_two, -1e3)
    with pytest.raises(RiccatiBreakdown) as y_only:
        riccati_axes(A2, B2, R2, q, s_two * np.array([1e-12, 1.0]), -1e3)
    assert both.value.step == y_only.value.step > steps[0]


@pytest.mark.parametrize("change, message", [
    ({"s": np.ones((3, 2))}, "s has shape (3, 2), expected (300, 2)"),
    ({"c": np.ones((2, 4))}, "c has shape (2, 4), expected (299, 4)"),
    ({"terminal": np.eye(3)}, "terminal has shape (3, 3), expected (4, 4)"),
])
def test_arrays_of_the_wrong_shape_are_refused_before_the_compiled_pass_reads_them(change, message):
    args = {"s": np.ones((300, 2)), "c": None, "terminal": None, **change}
    with pytest.raises(ValueError, match=re.escape(message)):
        riccati_axes(A2, B2, R2, np.ones((300, 4)), args["s"], 0.1, c=args["c"], terminal=args["terminal"])


def _can_mount_read_only() -> bool:
    probe = subprocess.run(["unshare", "-m", "--propagation", "private", "true"], capture_output=True)
    return probe.returncode == 0


@pytest.mark.skipif(shutil.which("unshare") is None or os.geteuid() != 0 or not _can_mount_read_only(),
                    reason="needs a private mount namespace (root) to make the installation read-only")
def test_a_read_only_installation_and_home_compile_in_process_with_one_warning(tmp_path):
    """No writable cache directory anywhere (numba refuses to cache there): the same numbers, and it says why it is slower."""
    package = Path(recursion_axes.__file__).parent
    home = tmp_path / "home"
    home.mkdir()
    code = ("import numpy as np; from assistlab.controllers.recursion_axes import riccati_axes; "
            "T = 200; q = np.ones((T, 4)); s = np.ones((T, 2)); A2 = np.array([np.eye(2)] * 2); "
            "b2 = np.full((2, 2), 1e-3); print(repr(float(riccati_axes(A2, b2, np.ones(2), q, s, 0.1).K.sum())))")
    script = (f"mount --bind {package} {package} && mount -o remount,bind,ro {package} && "
              f"mount --bind {home} {home} && mount -o remount,bind,ro {home} && "
              f"exec {sys.executable} -c '{code}'")
    env = {**os.environ, "HOME": str(home), "XDG_CACHE_HOME": str(home / ".cache")}
    env.pop("NUMBA_CACHE_DIR", None)
    proc = subprocess.run(["unshare", "-m", "--propagation", "private", "sh", "-c", script], env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "numba has no writable cache directory for the compiled Riccati pass (set NUMBA_CACHE_DIR)" in proc.stderr
    T = 200
    expected = riccati_axes(np.array([np.eye(2)] * 2), np.full((2, 2), 1e-3), np.ones(2), np.ones((T, 4)),
                            np.ones((T, 2)), 0.1).K.sum()
    assert float(proc.stdout) == expected
