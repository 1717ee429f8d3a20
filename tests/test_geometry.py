"""Geometry kernels against hand-computed answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drl_safety.world.geometry import (
    interp_at,
    ray_cast,
    rect_corners,
    rect_distances,
    rects_overlap,
    wrap_angle,
    wrap_angles,
)


def test_wrap_angle() -> None:
    assert wrap_angle(0.0) == 0.0
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-3 * math.pi / 2) == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(wrap_angles(np.array([2 * math.pi + 0.1, -0.1])), [0.1, -0.1])


def test_ray_cast_square_box() -> None:
    # a 10 x 10 box centred on the origin: segments as start + direction
    pts = np.array([[-5, -5], [5, -5], [5, 5], [-5, 5], [-5, -5]], dtype=float)
    a, d = pts[:-1], np.diff(pts, axis=0)
    angles = np.radians([0.0, 90.0, 180.0, -90.0, 45.0, 30.0])
    got = ray_cast(1.0, 0.0, angles, a, d, 200.0)
    expected = [4.0, 5.0, 6.0, 5.0, 4.0 * math.sqrt(2), 4.0 / math.cos(math.radians(30))]
    np.testing.assert_allclose(got, expected, rtol=1e-12)


def test_ray_cast_misses_return_range() -> None:
    a = np.array([[10.0, -1.0]])
    d = np.array([[0.0, 2.0]])
    got = ray_cast(0.0, 0.0, np.radians([0.0, 180.0, 60.0]), a, d, 200.0)
    np.testing.assert_allclose(got, [10.0, 200.0, 200.0])
    far = ray_cast(0.0, 0.0, np.array([0.0]), a + np.array([300.0, 0.0]), d, 200.0)
    assert far[0] == 200.0
    assert ray_cast(0, 0, np.array([0.0]), np.zeros((0, 2)), np.zeros((0, 2)), 50.0)[0] == 50.0


def test_rect_corners_rotated() -> None:
    c = rect_corners(
        np.array([1.0]), np.array([2.0]), np.array([math.pi / 2]), np.array([4.0]), np.array([2.0])
    )[0]
    # heading north: rear-right corner is at (x + 1, y - 2)
    np.testing.assert_allclose(c[0], [2.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(c[2], [0.0, 4.0], atol=1e-12)


def test_rect_overlap_and_distance() -> None:
    ego = rect_corners(np.array(0.0), np.array(0.0), np.array(0.0), np.array(4.0), np.array(2.0))
    xs = np.array([5.0, 3.9, 0.0, 10.0])
    ys = np.array([0.0, 0.0, 3.0, 10.0])
    opp = rect_corners(xs, ys, np.zeros(4), np.full(4, 4.0), np.full(4, 2.0))
    np.testing.assert_array_equal(rects_overlap(ego, opp), [False, True, False, False])
    dist = rect_distances(ego, opp)
    # 5 m ahead: gap 5 - 4 = 1; 3 m to the side: gap 3 - 2 = 1; diagonal: corner to corner
    np.testing.assert_allclose(dist, [1.0, 0.0, 1.0, math.hypot(6.0, 8.0)], atol=1e-12)


def test_rotated_rectangle_overlap_needs_all_axes() -> None:
    ego = rect_corners(np.array(0.0), np.array(0.0), np.array(0.0), np.array(4.0), np.array(2.0))
    # a rectangle rotated 45 degrees whose bounding box overlaps the ego but which does not
    # long axis along (1, -1), 0.6 m diagonally off the ego's front-left corner (2, 1)
    off = 0.6 / math.sqrt(2.0)
    opp = rect_corners(
        np.array([2.0 + off]),
        np.array([1.0 + off]),
        np.array([-math.pi / 4]),
        np.array([4.0]),
        np.array([0.5]),
    )
    assert opp[0, :, 0].min() < 2.0 and opp[0, :, 1].min() < 1.0  # bounding boxes overlap
    assert not rects_overlap(ego, opp)[0]
    assert rect_distances(ego, opp)[0] == pytest.approx(0.6 - 0.25, abs=1e-9)


def test_interp_at_is_numpys_interp_bit_for_bit() -> None:
    """Knots, ends, repeated knots, infinite values and NaN, on random polylines."""
    rng = np.random.default_rng(3)
    for trial in range(300):
        n = int(rng.integers(2, 200))
        xp = np.cumsum(rng.uniform(0.0, 5.0, n)) - 50.0
        if trial % 5 == 0:
            xp = np.round(xp)  # repeated knots
        fp = rng.normal(0.0, 100.0, n)
        if trial % 7 == 0:
            fp[rng.integers(0, n)] = np.inf
        x = np.concatenate(
            [rng.uniform(xp[0] - 10, xp[-1] + 10, 40), xp[rng.integers(0, n, 5)], [np.nan]]
        )
        want = np.interp(x, xp, fp)
        got = np.array([interp_at(v, xp.tolist(), fp.tolist()) for v in x.tolist()])
        np.testing.assert_array_equal(got, want)


def test_interp_at_hand_values() -> None:
    xp, fp = [0.0, 2.0, 4.0], [1.0, 5.0, -3.0]
    assert [interp_at(v, xp, fp) for v in (-1.0, 0.0, 1.0, 2.0, 3.0, 4.0, 9.0)] == [
        1.0, 1.0, 3.0, 5.0, 1.0, -3.0, -3.0
    ]  # fmt: skip
