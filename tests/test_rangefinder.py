"""The env's pre-culled rangefinders equal the plain ones exactly (real SUMO nets)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drl_safety.env.rangefinder import HEADING_BUCKETS, FanRangefinders
from drl_safety.env.sensors import TRACK_PRESETS, rangefinders
from drl_safety.world.road import load_road
from drl_safety.world.road_networks import resolve_net

GYM_FAN = np.radians(TRACK_PRESETS["gym_torcs"] + (-2.0, 2.0))  # the default fan and focus


def _plain(road, x: float, y: float, h: float, fan: np.ndarray) -> np.ndarray:
    a, d = road.boundary_segments(x, y, 200.0)
    return rangefinders(x, y, h, fan, a, d, 200.0)


@pytest.mark.parametrize("net", ["train_circuit", "highway", "test_circuit"])
def test_culled_fan_equals_the_plain_cast_bit_for_bit(net: str) -> None:
    """Random poses on and off the road, every heading (bucket edges included)."""
    road = load_road(resolve_net(net))
    fan = FanRangefinders(road, GYM_FAN, 200.0)
    rng = np.random.default_rng(1)
    x0, y0, x1, y1 = road.bounds
    width = 2.0 * math.pi / HEADING_BUCKETS
    for i in range(1500):
        x, y = rng.uniform(x0 - 20.0, x1 + 20.0), rng.uniform(y0 - 20.0, y1 + 20.0)
        h = rng.uniform(-math.pi, math.pi) if i % 3 else round(rng.uniform(-8, 8)) * width
        np.testing.assert_array_equal(fan(x, y, h), _plain(road, x, y, h, GYM_FAN))
    assert max(a.shape[0] for a, _ in fan._cells.values()) > 0  # some casts saw the road


def test_culling_keeps_fewer_segments_in_the_loops_curves() -> None:
    """Where train_circuit curves (many segments around), the fan sees well under the cell's
    whole disc of them."""
    road = load_road(resolve_net("train_circuit"))
    fan = FanRangefinders(road, GYM_FAN, 200.0)
    ratios = []
    for lane in road.edge_lanes[road.make_route(None).edges[1]]:
        x, y, h = road.lane_pose(lane, 0.5 * road.lanes[lane].length)
        fan._cells.clear()
        fan(x, y, h)
        ((kept, _),) = fan._cells.values()
        ratios.append(kept.shape[0] / road.boundary_segments(x, y, 200.0)[0].shape[0])
    assert max(ratios) < 0.7, ratios


def test_a_wide_fan_is_not_culled_and_still_exact() -> None:
    """The SCR fan spans 180 degrees: no cone fits it, every disc segment is cast against."""
    road = load_road(resolve_net("train_circuit"))
    scr = np.radians(TRACK_PRESETS["scr"])
    fan = FanRangefinders(road, scr, 200.0)
    x, y, h = road.lane_pose(road.edge_lanes[road.make_route(None).edges[0]][0], 50.0)
    np.testing.assert_array_equal(fan(x, y, h), _plain(road, x, y, h, scr))
    assert not fan._cells
