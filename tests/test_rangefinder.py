"""The env's pre-culled rangefinders equal the plain ones exactly (real SUMO nets)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drl_safety.env.rangefinder import FanRangefinders
from drl_safety.env.sensors import TRACK_PRESETS, rangefinders
from drl_safety.world.road import BOUNDARY_HEADING_BUCKETS, load_road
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
    width = 2.0 * math.pi / BOUNDARY_HEADING_BUCKETS
    hits = 0
    for i in range(1500):
        x, y = rng.uniform(x0 - 20.0, x1 + 20.0), rng.uniform(y0 - 20.0, y1 + 20.0)
        h = rng.uniform(-math.pi, math.pi) if i % 3 else round(rng.uniform(-8, 8)) * width
        got = fan(x, y, h)
        np.testing.assert_array_equal(got, _plain(road, x, y, h, GYM_FAN))
        hits += int((got < 200.0).sum())
    assert hits > 1000  # the rays saw the road


def test_culling_keeps_fewer_segments_in_the_loops_curves() -> None:
    """Where train_circuit curves (many segments around), the fan sees well under the cell's
    whole disc of them."""
    road = load_road(resolve_net("train_circuit"))
    spread = (float(GYM_FAN.min()), float(GYM_FAN.max()))
    ratios = []
    for lane in road.edge_lanes[road.make_route(None).edges[1]]:
        x, y, h = road.lane_pose(lane, 0.5 * road.lanes[lane].length)
        kept = road.boundary_segments_toward(x, y, h, 200.0, spread)[0].shape[0]
        ratios.append(kept / road.boundary_segments(x, y, 200.0)[0].shape[0])
    assert max(ratios) < 0.7, ratios


def test_a_wide_fan_is_not_culled_and_still_exact() -> None:
    """The SCR fan spans 180 degrees: no cone fits it, every disc segment is cast against."""
    road = load_road(resolve_net("train_circuit"))
    scr = np.radians(TRACK_PRESETS["scr"])
    x, y, h = road.lane_pose(road.edge_lanes[road.make_route(None).edges[0]][0], 50.0)
    whole = road.boundary_segments(x, y, 200.0)
    assert road.boundary_segments_toward(x, y, h, 200.0, (-0.5 * math.pi, 0.5 * math.pi)) is whole
    np.testing.assert_array_equal(
        FanRangefinders(road, scr, 200.0)(x, y, h), _plain(road, x, y, h, scr)
    )


def test_boundary_segments_are_cached_per_reach() -> None:
    """A shorter reach gets its own (smaller) set, not the cell's first one."""
    road = load_road(resolve_net("train_circuit"))
    lane = road.edge_lanes[road.make_route(None).edges[1]][0]
    x, y, _ = road.lane_pose(lane, 0.5 * road.lanes[lane].length)
    far = road.boundary_segments(x, y, 200.0)[0].shape[0]
    near = road.boundary_segments(x, y, 20.0)[0].shape[0]
    assert near < far
