"""The 'p' track against closed-form geometry."""

import math

import numpy as np
import pytest

from assistlab.app.track import Track, minimum_jerk

TR = Track()
H, R, TAIL = TR.stem, TR.radius, TR.tail


def test_dimensions_fit_a_desk_device():
    pts = TR.polyline(0.0005)
    height = pts[:, 1].max() - pts[:, 1].min()
    bowl = pts[:, 0].max() - pts[:, 0].min()
    assert height == pytest.approx(0.20, abs=1e-6)
    assert bowl == pytest.approx(0.10, abs=1e-6)
    assert TR.width == pytest.approx(0.02)
    assert TR.length == pytest.approx(H + 1.5 * math.pi * R + TAIL)


def test_points_at_piece_boundaries():
    np.testing.assert_allclose(TR.point(0.0), [0, 0], atol=1e-15)
    np.testing.assert_allclose(TR.point(H), [0, H], atol=1e-15)
    # a quarter turn into the bowl: its top
    np.testing.assert_allclose(TR.point(H + 0.5 * math.pi * R), [R, H + R], atol=1e-15)
    np.testing.assert_allclose(TR.point(H + math.pi * R), [2 * R, H], atol=1e-15)
    np.testing.assert_allclose(TR.point(H + 1.5 * math.pi * R), [R, H - R], atol=1e-15)
    np.testing.assert_allclose(TR.point(TR.length), TR.goal, atol=1e-15)


def test_arc_length_parametrisation_is_unit_speed():
    s = np.linspace(0, TR.length, 200001)
    seg = np.linalg.norm(np.diff(TR.point(s), axis=0), axis=1)
    ds = s[1] - s[0]
    assert np.allclose(seg, ds, rtol=1e-6)
    # the tangent is the derivative of the point
    t_num = np.gradient(TR.point(s), ds, axis=0)[1:-1]
    inside = np.all(np.abs(s[1:-1, None] - [H, H + TR.arc_length]) > 2 * ds, axis=1)
    np.testing.assert_allclose(t_num[inside], TR.tangent(s[1:-1])[inside], atol=1e-6)


@pytest.mark.parametrize("p, s, lateral", [
    ((0.005, 0.07), 0.07, -0.005),                 # right of the stem (travel +y)
    ((-0.004, 0.02), 0.02, 0.004),                 # left of the stem
    ((R, H + R + 0.01), H + 0.5 * math.pi * R, 0.01),        # above the top of the bowl
    ((R, H + R - 0.003), H + 0.5 * math.pi * R, -0.003),     # inside the bowl, under its top
    ((2 * R + 0.002, H), H + math.pi * R, 0.002),            # right of the bowl, outward
    ((0.04, H - R - 0.004), H + 1.5 * math.pi * R + R - 0.04, 0.004),   # under the tail
])
def test_projection_closed_form(p, s, lateral):
    s_hat, lat_hat = TR.project(np.array(p))
    assert s_hat == pytest.approx(s, abs=1e-12)
    assert lat_hat == pytest.approx(lateral, abs=1e-12)


def test_projection_of_offset_points_recovers_offset():
    rng = np.random.default_rng(0)
    s = rng.uniform(0.001, TR.length - 0.001, 2000)
    d = rng.uniform(-0.009, 0.009, 2000)
    p = TR.point(s) + d[:, None] * TR.normal(s)
    s_hat, d_hat = TR.project(p)
    np.testing.assert_allclose(s_hat, s, atol=1e-12)
    np.testing.assert_allclose(d_hat, d, atol=1e-12)


def test_minimum_jerk_closed_form():
    tau = np.linspace(0, 1, 1001)
    p, dp, ddp = minimum_jerk(tau)
    assert p[0] == 0 and p[-1] == pytest.approx(1.0)
    assert dp.max() == pytest.approx(1.875)                   # at tau = 1/2
    assert dp[0] == dp[-1] == 0 and abs(ddp[0]) < 1e-12 and abs(ddp[-1]) < 1e-12
    np.testing.assert_allclose(np.gradient(p, tau)[2:-2], dp[2:-2], atol=1e-4)


def test_nominal_trajectory_velocity_and_centripetal_acceleration():
    t = np.linspace(0, TR.duration, 12001)
    pos, vel, acc = TR.nominal_trajectory(t)
    assert pos[-1] == pytest.approx(TR.goal)
    np.testing.assert_allclose(np.gradient(pos, t, axis=0)[5:-5], vel[5:-5], atol=2e-4)
    s, sd, _ = TR.nominal_progress(t)
    on_arc = (s > H + 0.01) & (s < H + TR.arc_length - 0.01)
    # |a . n| = sdot^2 / r in the bowl, pointing to the centre
    to_centre = TR.centre - pos[on_arc]
    to_centre /= np.linalg.norm(to_centre, axis=1, keepdims=True)
    np.testing.assert_allclose(np.sum(acc[on_arc] * to_centre, axis=1), sd[on_arc] ** 2 / R, rtol=1e-9)
