"""TORCS/SCR sensors against exact answers on roads of known geometry (real SUMO nets)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drl_safety.env.sensors import (
    DDPG_KEYS,
    N_SECTORS,
    SECTOR_CENTRES,
    TRACK_PRESETS,
    SensorConfig,
    flat_size,
    flatten,
    opponent_sectors,
    rangefinders,
)
from drl_safety.env.spaces import observation_space
from drl_safety.errors import ConfigError
from drl_safety.world.road import Road

HALF_W = 4.8  # straight_3lane: 3 lanes of 3.2 m centred on y = 0


def _track(road: Road, x: float, y: float, h: float, deg: list[float]) -> np.ndarray:
    a, d = road.boundary_segments(x, y, 200.0)
    return rangefinders(x, y, h, np.radians(deg), a, d, 200.0)


def test_presets_have_19_rays_in_order() -> None:
    for fan in TRACK_PRESETS.values():
        assert len(fan) == 19
        assert list(fan) == sorted(fan)
    assert TRACK_PRESETS["scr"][0] == -90 and TRACK_PRESETS["scr"][-1] == 90
    assert TRACK_PRESETS["gym_torcs"][9] == 0


def test_straight_road_rangefinders_exact(straight_road: Road) -> None:
    # car at (100, 1) heading +x: left edge 3.8 m away, right edge 5.8 m away
    deg = [-90.0, -30.0, -10.0, 0.0, 10.0, 45.0, 90.0]
    got = _track(straight_road, 100.0, 1.0, 0.0, deg)
    expected = [
        5.8,
        5.8 / math.sin(math.radians(30)),
        5.8 / math.sin(math.radians(10)),
        200.0,
        3.8 / math.sin(math.radians(10)),
        3.8 / math.sin(math.radians(45)),
        3.8,
    ]
    np.testing.assert_allclose(got, expected, rtol=1e-9)


def test_straight_road_end_of_road_is_an_edge(straight_road: Road) -> None:
    # 50 m before the end of the road, straight ahead hits the road end at x = 1000
    got = _track(straight_road, 950.0, 0.0, 0.0, [0.0])
    assert got[0] == pytest.approx(50.0)


def test_rotated_car_on_straight(straight_road: Road) -> None:
    # heading 30 degrees left of the axis, on the centre line: the 0-degree ray hits the left
    # edge at 4.8 / sin(30)
    got = _track(straight_road, 200.0, 0.0, math.radians(30), [0.0, -30.0])
    np.testing.assert_allclose(got, [4.8 / 0.5, 200.0], rtol=1e-9)


def _circle_hit(r0: float, ang: float, radius: float) -> float | None:
    """First positive t with |(r0, 0) + t (cos ang, sin ang)| = radius, or None."""
    b = r0 * math.cos(ang)
    c = r0 * r0 - radius * radius
    disc = b * b - c
    if disc < 0:
        return None
    roots = [t for t in (-b - math.sqrt(disc), -b + math.sqrt(disc)) if t > 1e-9]
    return min(roots) if roots else None


def test_circle_rangefinders_match_analytic(circle_road: Road) -> None:
    # car on the carriageway centre at (100, 0) heading north (CCW travel)
    inner, outer = 100.0 - 3.2, 100.0 + 3.2
    deg = list(TRACK_PRESETS["scr"])
    got = _track(circle_road, 100.0, 0.0, math.pi / 2, deg)
    for d, g in zip(deg, got, strict=True):
        ang = math.pi / 2 + math.radians(d)
        hits = [t for t in (_circle_hit(100.0, ang, inner), _circle_hit(100.0, ang, outer)) if t]
        expected = min(min(hits), 200.0)
        # the road is a polyline sampled every degree: allow its chord error
        assert g == pytest.approx(expected, abs=0.05 + 0.002 * expected), d


def test_opponent_sectors_geometry() -> None:
    # ego at origin heading +y; opponents ahead, left, behind and right
    opp = np.array([[0.0, 10.0], [-5.0, 0.0], [0.0, -20.0], [30.0, 0.0], [0.0, 300.0]])
    sectors, dist = opponent_sectors(0.0, 0.0, math.pi / 2, opp)
    np.testing.assert_allclose(dist, [10.0, 5.0, 20.0, 30.0, 300.0])
    assert sectors[18] == 10.0  # straight ahead lands in [0, 10) degrees
    assert sectors[27] == 5.0  # left: phi = +90 degrees
    assert sectors[0] == 20.0  # directly behind: phi = -180 degrees
    assert sectors[9] == 30.0  # right: phi = -90 degrees
    assert np.count_nonzero(sectors < 200.0) == 4  # the one at 300 m is out of range
    assert SECTOR_CENTRES[18] == pytest.approx(math.radians(5.0))
    empty, _ = opponent_sectors(0.0, 0.0, 0.0, np.zeros((0, 2)))
    assert empty.shape == (N_SECTORS,) and np.all(empty == 200.0)


@pytest.mark.parametrize("n", [3, 48, 49, 300])
def test_opponent_sectors_few_and_many_give_the_same_nearest(n: int) -> None:
    """The plain loop (up to FEW_OPPONENTS) and ufunc.at (more) both keep, per sector, the
    nearest distance capped at the range; two opponents share a sector on purpose."""
    rng = np.random.default_rng(n)
    opp = rng.uniform(-250.0, 250.0, (n, 2))
    opp[1] = opp[0] * 0.5  # same direction, nearer
    sectors, dist = opponent_sectors(1.0, -2.0, 0.3, opp)
    phi = np.arctan2(opp[:, 1] + 2.0, opp[:, 0] - 1.0) - 0.3
    k = np.floor((np.mod(phi + math.pi, 2 * math.pi)) / (2 * math.pi / N_SECTORS)).astype(int)
    for i in range(N_SECTORS):
        inside = np.minimum(dist[k % N_SECTORS == i], 200.0)
        assert sectors[i] == pytest.approx(inside.min() if inside.size else 200.0)


@pytest.mark.parametrize("n", [1, 7, 48])
def test_opponent_sectors_plain_floats_equal_the_arrays_bit_for_bit(n: int, monkeypatch) -> None:
    """Up to FEW_OPPONENTS the sectors are found in plain floats (math.atan2, math.floor):
    the same sectors and distances as the array path."""
    from drl_safety.env import sensors

    rng = np.random.default_rng(n)
    for _ in range(40):
        opp = rng.uniform(-250.0, 250.0, (n, 2))
        x, y, h = *rng.uniform(-10.0, 10.0, 2), rng.uniform(-4.0, 4.0)
        few = opponent_sectors(x, y, h, opp)
        monkeypatch.setattr(sensors, "FEW_OPPONENTS", 0)
        many = opponent_sectors(x, y, h, opp)
        monkeypatch.undo()
        np.testing.assert_array_equal(few[0], many[0])
        np.testing.assert_array_equal(few[1], many[1])


def test_sensor_config_errors() -> None:
    with pytest.raises(ConfigError, match="track_preset"):
        SensorConfig(track_preset="torcs_99")
    with pytest.raises(ConfigError, match="track_angles_deg"):
        SensorConfig(track_angles_deg=(0.0, 1.0))
    with pytest.raises(ConfigError, match="focus_deg"):
        SensorConfig(focus_deg=float("nan"))
    np.testing.assert_allclose(
        np.degrees(SensorConfig(focus_deg=10).focus_angles), [8, 9, 10, 11, 12]
    )


def test_flatten_scales_and_size() -> None:
    space = observation_space()
    obs = {k: np.ones(v.shape, np.float32) for k, v in space.spaces.items()}
    obs["track"][:] = 200.0
    obs["speedX"][:] = 25.0
    flat = flatten(obs, DDPG_KEYS)
    assert flat.dtype == np.float32
    assert flat.shape == (flat_size(DDPG_KEYS),) == (33,)
    assert flat[5] == pytest.approx(1.0)  # first track ray, 200 m / 200
    assert flat[24] == pytest.approx(0.5)  # speedX 25 / 50


@pytest.mark.sumo
def test_mirror_map_matches_the_mirror_image_state(env_factory) -> None:
    # straight_3lane is symmetric about y = 0: a car 1 m left heading 0.1 rad left and a car
    # 1 m right heading 0.1 rad right see mirror-image observations
    from drl_safety.env.sensors import mirror_map

    perm, sign = mirror_map()
    flats = []
    for y, psi in ((1.0, 0.1), (-1.0, -0.1)):
        env = env_factory("straight_3lane", ego_speed=15.0, ego_lane=1, ego_lateral_offset_m=y)
        env.reset(seed=0)
        st = env.unwrapped.state
        st.psi, st.vy, st.r = psi, 0.5 * np.sign(y), 0.0
        obs, *_ = env.step(np.array([0.2 * np.sign(y), 0.0], np.float32))
        flats.append(flatten(obs))
        env.close()
    left, right = flats
    np.testing.assert_allclose(left[perm] * sign, right, atol=1e-4)
    assert not np.allclose(left, right, atol=1e-2)  # the two states really differ
    with pytest.raises(ConfigError, match="symmetric"):
        mirror_map(track_angles_deg=[float(a) for a in range(0, 19)])
