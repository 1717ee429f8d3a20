"""Road model queries on real SUMO networks: lane projection, routes, route files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drl_safety.world.road import Road, load_road
from drl_safety.world.road_networks import NET_DIR


@pytest.mark.parametrize("name", ["train_circuit", "test_circuit", "highway", "circle"])
def test_projection_fast_path_equals_the_full_search(name: str) -> None:
    road = load_road(NET_DIR / f"{name}.net.xml")
    route = road.make_route(None)
    hint = -1
    for c in np.arange(0.0, route.length - 5.0, 1.1):
        x, y, h = road.route_pose(route, float(c), 0)
        off = 3.2 + 3.0 * math.sin(c / 60.0)  # weaves across all lanes and their edges
        px, py = x - off * math.sin(h), y + off * math.cos(h)
        fast = road.project(px, py, hint)
        full = road.project(px, py)
        hint = fast.segment
        assert (fast.lane, fast.s, fast.lateral, fast.heading) == (
            full.lane,
            full.s,
            full.lateral,
            full.heading,
        ), (c, fast, full)


def test_straight_road_projection_values(straight_road: Road) -> None:
    lp = straight_road.project(100.0, 1.0)
    info = straight_road.lanes[lp.lane]
    assert info.index == 1 and lp.s == pytest.approx(100.0) and lp.lateral == pytest.approx(1.0)
    # trackPos of that point: (1.0 + 0.0) / 4.8
    assert (lp.lateral + info.centre_offset) / info.half_width == pytest.approx(1.0 / 4.8)
    assert straight_road.on_road(100.0, 4.7) and not straight_road.on_road(100.0, 4.9)


def test_default_routes(circle_road: Road) -> None:
    route = circle_road.make_route(None)
    assert route.closed and route.edges == ("c0", "c1", "c2", "c3")
    assert route.length == pytest.approx(2 * math.pi * 100.0, rel=2e-3)
    highway = load_road(NET_DIR / "highway.net.xml").make_route(None)
    assert not highway.closed and highway.edges[0] == "h0" and "r0" not in highway.edges


@pytest.mark.parametrize(
    "name", ["train_circuit", "test_circuit", "highway", "circle", "generated:3"]
)
def test_on_road_near_a_segment_agrees_with_the_area_test(name: str) -> None:
    """The shortcut of ``on_road_near`` (inside a lane segment's rectangle) never says "on the
    road" where the drivable area does not: random points around random segments, inside,
    along the edges and beyond the ends, and points with their projection's segment."""
    from drl_safety.world.road_networks import resolve_net

    road = load_road(resolve_net(name))
    rng = np.random.default_rng(0)
    n_seg = road.seg_a.shape[0]
    for _ in range(4000):
        seg = int(rng.integers(n_seg))
        (ax, ay), (dx, dy) = road.seg_a[seg], road.seg_d[seg]
        half = 0.5 * road.lanes[int(road.seg_lane[seg])].width
        t, off = rng.uniform(-0.2, 1.2), rng.uniform(-1.3, 1.3) * half
        ln = math.hypot(dx, dy)
        x, y = ax + t * dx - off * dy / ln, ay + t * dy + off * dx / ln
        assert road.on_road_near(x, y, seg) == road.on_road(x, y), (seg, t, off)
        px, py = ax + rng.normal(0.0, 3.0), ay + rng.normal(0.0, 3.0)
        assert road.on_road_near(px, py, road.project(px, py).segment) == road.on_road(px, py)
    assert road.on_road_near(0.0, 0.0, -1) == road.on_road(0.0, 0.0)
