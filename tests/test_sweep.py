"""Rule 11's geometry (drl_safety.controllers.sweep) against hand-computed answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drl_safety.controllers.sweep import pursuit_poses, stop_pose
from drl_safety.world.geometry import rect_corners, rects_overlap_pairs


def rectangles_overlap(c1, h1, half1, c2, h2, half2) -> np.ndarray:
    """Centre / heading / half-size form of ``rects_overlap_pairs`` (broadcast)."""
    c1, c2, half1, half2 = (np.asarray(v, dtype=float) for v in (c1, c2, half1, half2))
    a = rect_corners(c1[..., 0], c1[..., 1], np.asarray(h1), 2 * half1[..., 0], 2 * half1[..., 1])
    b = rect_corners(c2[..., 0], c2[..., 1], np.asarray(h2), 2 * half2[..., 0], 2 * half2[..., 1])
    return rects_overlap_pairs(a, b)


AHEAD = np.array([2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 14.0])
CAR = dict(wheelbase_m=2.7, rear_axle_m=1.5, max_wheel_angle_rad=0.366519)
SWEEP = dict(
    ego_length_m=4.6,
    ego_width_m=1.8,
    margin_m=0.3,
    time_factor=2.0,
    slack_s=0.5,
    same_direction_rad=math.radians(45.0),
)


def _circle_path(radius: float, left: bool = True) -> np.ndarray:
    """Points of a circle of ``radius`` through the ego's centre, tangent to its heading, at
    arc lengths AHEAD."""
    phi = AHEAD / radius
    sign = 1.0 if left else -1.0
    return np.column_stack((radius * np.sin(phi), sign * radius * (1.0 - np.cos(phi))))


def _poses(path: np.ndarray, speed: float = 2.0, n: int = 30) -> tuple[np.ndarray, np.ndarray]:
    return pursuit_poses(
        path, AHEAD, speed_mps=speed, step_s=0.1, n_steps=n, lookahead_m=4.0, **CAR
    )


def test_a_straight_path_is_followed_straight_at_the_speed() -> None:
    path = np.column_stack((AHEAD, np.zeros_like(AHEAD)))
    poses, travelled = _poses(path, speed=3.0, n=10)
    np.testing.assert_allclose(poses[:, 0], 0.3 * np.arange(11), atol=1e-12)
    np.testing.assert_allclose(poses[:, 1:], 0.0, atol=1e-12)
    np.testing.assert_allclose(travelled, 0.3 * np.arange(11))


def test_a_turn_tighter_than_full_lock_is_driven_at_the_cars_smallest_radius() -> None:
    """A 4 m circle to the right; the car's rear axle turns no tighter than
    L / tan(21 deg) = 2.7 / 0.3839 = 7.03 m: after the pursuit saturates, the rear axle runs on
    that circle (its heading turns by ds / 7.03 m per step)."""
    r_min = 2.7 / math.tan(0.366519)
    assert r_min == pytest.approx(7.03, abs=0.01)
    poses, _ = _poses(_circle_path(4.0, left=False), speed=2.0, n=20)
    dpsi = np.diff(poses[:, 2])
    np.testing.assert_allclose(dpsi[5:], -0.2 / r_min, rtol=1e-9)
    # so after 4 m it has turned 0.53 rad, not the path's 1.0: it swings wide
    assert -poses[-1, 2] < 4.0 / r_min


def test_a_wide_turn_is_followed() -> None:
    """A 20 m circle to the left (wider than full lock): the predicted centre stays within
    0.3 m of the circle after 4 m."""
    r = 20.0
    poses, _ = _poses(_circle_path(r), speed=2.0, n=30)
    dist = np.hypot(poses[:, 0], poses[:, 1] - r)
    assert np.abs(dist[20:] - r).max() < 0.3
    assert poses[-1, 2] > 0.2  # it turned left


def test_rectangles_overlap_by_hand() -> None:
    half = np.array([2.0, 1.0])
    c0 = np.array([0.0, 0.0])
    z = np.array(0.0)
    # side by side, 2.1 m apart centre to centre across: apart; 1.9 m: overlapping
    assert not rectangles_overlap(c0, z, half, np.array([0.0, 2.1]), z, half)
    assert rectangles_overlap(c0, z, half, np.array([0.0, 1.9]), z, half)
    # nose to tail 4.1 m / 3.9 m apart
    assert not rectangles_overlap(c0, z, half, np.array([4.1, 0.0]), z, half)
    assert rectangles_overlap(c0, z, half, np.array([3.9, 0.0]), z, half)
    # a 1 x 1 square rotated 45 deg (corner 0.707 from its centre) at 1.0 + 0.70 / 1.0 + 0.72
    # in front of the rectangle's side at y = 1: its corner is just over / just short of it
    sq = np.array([0.5, 0.5])
    r45 = np.array(math.pi / 4)
    assert rectangles_overlap(c0, z, half, np.array([0.0, 1.70]), r45, sq)
    assert not rectangles_overlap(c0, z, half, np.array([0.0, 1.72]), r45, sq)
    # broadcast: one rectangle against three
    many = np.array([[0.0, 1.9], [0.0, 2.1], [10.0, 0.0]])
    np.testing.assert_array_equal(
        rectangles_overlap(c0, z, half, many, np.zeros(3), np.broadcast_to(half, (3, 2))),
        [True, False, False],
    )


def _straight(n: int = 30, speed: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """The ego's poses driving straight at ``speed`` and their times."""
    t = 0.1 * np.arange(n + 1)
    poses = np.column_stack((speed * t, np.zeros_like(t), np.zeros_like(t)))
    return poses, t


def _car(x: float, y: float, heading: float, speed: float) -> list[float]:
    return [x, y, heading, speed, 4.6, 1.8]


def test_a_crossing_car_that_arrives_while_the_ego_passes_stops_it_where_it_can_stand() -> None:
    """The ego crosses x = 4 m between t = 0.5 and 3.3 s (2 m/s, 30 poses to 6 m); a car
    comes from the right on x = 4 at 4 m/s, 12 m away: it reaches the ego's line (its front
    within 1.2 m = half the ego's width plus the margin) after (12 - 2.3 - 1.2) / 4 = 2.1 s.
    Poses whose window (t/2 .. 2t + 0.5) covers that conflict: the ego stops at the last one
    before the first of them where it can stand to the end of the horizon (6.5 s), i.e. with
    its widened front short of the car's side at x = 4 - 0.9: 2 t + 2.3 + 0.3 <= 3.1."""
    poses, t = _straight()
    others = np.array([_car(4.0, -12.0, math.pi / 2, 4.0)])
    j = stop_pose(poses, t, others, **SWEEP)
    assert j is not None
    front = poses[j, 0] + 2.3 + 0.3
    assert front <= 3.1 + 1e-9
    assert poses[j + 1, 0] + 2.6 > 3.1  # the next pose would stand in its way
    # the same car 40 m away arrives after 9.1 s, beyond every window: no conflict
    assert stop_pose(poses, t, np.array([_car(4.0, -40.0, math.pi / 2, 4.0)]), **SWEEP) is None


def test_cars_heading_the_egos_way_are_left_to_the_other_rules() -> None:
    poses, t = _straight()
    leader = np.array([_car(5.0, 0.0, 0.0, 0.0)])  # standing 5 m ahead in the ego's path
    assert stop_pose(poses, t, leader, **SWEEP) is None
    turned = np.array([_car(5.0, 0.0, math.radians(50.0), 0.0)])  # the same, turned 50 deg
    j = stop_pose(poses, t, turned, **SWEEP)
    assert j is not None  # a crossing car: the ego stops short of it
    half_e = np.array([2.6, 1.2])
    assert not rectangles_overlap(
        poses[j, :2], poses[j, 2], half_e, turned[0, :2], turned[0, 2], np.array([2.3, 0.9])
    )
    assert rectangles_overlap(
        poses[j + 1, :2], poses[j + 1, 2], half_e, turned[0, :2], turned[0, 2], np.array([2.3, 0.9])
    )


def test_an_oncoming_car_that_may_speed_up_is_waited_for() -> None:
    """A car standing 20 m ahead in the oncoming lane (y = 2.2: its right side 0.1 m from the
    ego's widened left side), pointing at the ego: at rest it stays put, no conflict; if it
    may accelerate (2.6 m/s^2 up to 14 m/s) it drives past, in its own lane: still none. The
    same car 0.4 m further in (y = 1.8, over the ego's widened side): at rest 20 m away it is
    out of the ego's reach within the horizon; accelerating it covers the ego's path from
    pose 13 on (3.1 s: 12.5 m) and, standing, every pose to the end of the horizon (53 m by
    6.5 s): the ego stays where it is."""
    poses, t = _straight()
    beside = np.array([_car(20.0, 2.2, math.pi, 0.0)])
    kw = dict(SWEEP, accel_mps2=2.6, speed_cap_mps=14.0)
    assert stop_pose(poses, t, beside, **SWEEP) is None
    assert stop_pose(poses, t, beside, **kw) is None
    into = np.array([_car(20.0, 1.8, math.pi, 0.0)])
    assert stop_pose(poses, t, into, **SWEEP) is None  # at rest 20 m away: out of reach
    assert stop_pose(poses, t, into, **kw) == 0
