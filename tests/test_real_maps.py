"""Real-map behaviour on a purpose-built OpenStreetMap-like town (tests/road_helpers.build_city):
sidewalks, traffic lights, angled joints, OSM-style edge ids, turnarounds, late departures."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
import shapely
from gymnasium.utils.env_checker import check_env
from road_helpers import build_city, build_crossing, write_trips

import drl_safety
from drl_safety import evaluate
from drl_safety.controllers import make_controller
from drl_safety.controllers.config import TrackingConfig
from drl_safety.controllers.shield import FLAG_NAMES, ShieldConfig
from drl_safety.controllers.tracking import TrackingController
from drl_safety.env.driving_env import SumoDrivingEnv
from drl_safety.env.sensors import PATH_AHEAD_M
from drl_safety.errors import ConfigError, RouteError, SumoError
from drl_safety.experiments.runner import run_episode
from drl_safety.experiments.scenario import parse_scenario
from drl_safety.world import sim as sim_module
from drl_safety.world.events import RampFlow
from drl_safety.world.road import Road, earliest_departure, load_road, longest_shortest_path
from drl_safety.world.traffic import TrafficSpec

pytestmark = pytest.mark.sumo

LEFT_TURN = ["3#0", "9#0", "10#0"]  # east, left (north) at a traffic light, right (east)


@pytest.fixture(scope="module")
def city(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_city(tmp_path_factory.mktemp("city"))


@pytest.fixture(scope="module")
def road(city: Path) -> Road:
    return load_road(city)


@pytest.fixture(scope="module")
def late_trips(city: Path) -> Path:
    return write_trips(city.with_name("late.rou.xml"), city, begin_s=57600.0, count=150)


def assert_sumo_episodes_end_by_time_or_route(env: SumoDrivingEnv, seeds: range) -> None:
    """Zero actions (SUMO drives) until each episode ends: never terminated."""
    for seed in seeds:
        env.reset(seed=seed)
        done = False
        while not done:
            *_, term, trunc, info = env.step(np.zeros(2))
            done = term or trunc
        assert info["termination"] is None, (seed, info["termination"], info["edge_id"])


# ------------------------------------------------------------------------------- the road
def test_only_lanes_for_cars_are_road(road: Road) -> None:
    net = road.net
    assert all(net.getLane(ln.lane_id).allows("passenger") for ln in road.lanes)
    sidewalk = net.getEdge("2#0").getLanes()[0]
    assert sidewalk.getPermissions() == {"pedestrian"}
    assert sidewalk.getID() not in road.lane_index
    x, y = sidewalk.getShape()[0]
    x, y = x + 0.0, y + 30.0  # 30 m along the (northbound) sidewalk
    assert not road.on_road(x, y)
    # the only car lane of 2#0 is the whole carriageway: trackPos 0 at its centre
    car = road.lanes[road.lane_index["2#0_1"]]
    assert (car.index, car.sumo_index) == (0, 1)
    assert car.centre_offset == 0.0 and car.half_width == pytest.approx(car.width / 2.0)


def test_heading_is_continuous_through_junctions(road: Road) -> None:
    """Along each junction path of the route (its internal lanes, one after the other), the
    reference heading turns in small steps: no jump at a kink or where two parts meet."""
    route = road.make_route(LEFT_TURN)
    for chain in road._via_chains("3#0", "9#0") + road._via_chains("9#0", "10#0"):
        headings = []
        for via in chain:
            k = road.lane_index[via]
            for s0 in np.arange(0.05, road.lanes[k].length, 0.1):
                x, y, _ = road.lane_pose(k, s0)
                headings.append(road.project(x, y, -1, route.lanes).heading)
        steps = np.abs(np.angle(np.exp(1j * np.diff(headings))))
        assert steps.max() < 0.06, f"{chain}: heading jumps by {steps.max():.2f} rad"


def test_walking_areas_of_a_junction_are_not_road(road: Road) -> None:
    """Junction n11's shape spans its sidewalks' corners (SUMO's walking areas): those are off
    the road, the junction's middle is on it."""
    walks = [
        e
        for e in road.net.getEdges(withInternal=True)
        if e.getFunction() == "walkingarea" and e.getID().startswith(":n11_w")
    ]
    assert len(walks) == 4
    for walk in walks:
        area = shapely.Polygon([p[:2] for p in walk.getLanes()[0].getShape()])
        p = area.representative_point()
        assert not road.on_road(p.x, p.y), walk.getID()
    node = road.net.getNode("n11")
    assert road.on_road(*node.getCoord()[:2])


#: Two one-lane edges meeting at 30 degrees at a junction without a usable shape (as OSM
#: imports have at geometry splits); written by hand: netconvert always fills such joints.
ANGLED_JOINT_NET = """<net version="1.20">
<location netOffset="0.00,0.00" convBoundary="0,0,187,50" origBoundary="0,0,187,50"
 projParameter="!"/>
<edge id="a" from="n0" to="n1" priority="1">
 <lane id="a_0" index="0" speed="13.89" length="100.00" shape="0.00,0.00 100.00,0.00"/></edge>
<edge id="b" from="n1" to="n2" priority="1">
 <lane id="b_0" index="0" speed="13.89" length="100.00" shape="100.00,0.00 186.60,50.00"/></edge>
<junction id="n0" type="dead_end" x="0" y="0" incLanes="" intLanes="" shape=""/>
<junction id="n1" type="priority" x="100" y="0" incLanes="a_0" intLanes=""
 shape="100.00,0.00 100.10,0.00 100.00,0.00"/>
<junction id="n2" type="dead_end" x="186.6" y="50" incLanes="b_0" intLanes="" shape=""/>
<connection from="a" to="b" fromLane="0" toLane="0" dir="l" state="M"/>
</net>
"""


def test_no_wedge_gap_at_an_angled_lane_joint(tmp_path: Path) -> None:
    net = tmp_path / "joint.net.xml"
    net.write_text(ANGLED_JOINT_NET)
    road = Road(net)
    # the outer (right) corners: a's end (100, -1.6), b's start (100.8, -1.386); half way
    # between them, 1.5 m from the joint, lies in neither flat-ended lane polygon
    assert road.on_road(100.4, -1.49)
    assert road.on_road(100.0, -1.55) and not road.on_road(100.4, -1.75)


def test_default_route_is_a_trip_without_u_turns(road: Road) -> None:
    route = road.make_route(None)
    assert len(route.edges) >= 3 and not route.closed
    for a, b in zip(route.edges, route.edges[1:], strict=False):
        ea, eb = road.net.getEdge(a), road.net.getEdge(b)
        assert ea.getFromNode() is not eb.getToNode(), f"U-turn {a} -> {b}"


def test_route_with_a_gap_names_it(road: Road) -> None:
    with pytest.raises(
        RouteError, match=r"first gap is after edge 1: '9#0' does not lead to '4#0'"
    ):
        road.make_route(["3#0", "9#0", "4#0"])


def test_longest_shortest_path_by_hand() -> None:
    # a -> b -> d (10 + 1 + 1), a -> c -> d (10 + 5 + 1): the shortest to d goes by b; the
    # farthest edge from the only source a is c (15) ... d by b is 12, so the trip is a, c
    out = {"a": ["b", "c"], "b": ["d"], "c": ["d"], "d": []}
    length = {"a": 10.0, "b": 1.0, "c": 5.0, "d": 1.0}
    assert longest_shortest_path(out, length) == ("a", "c")


def test_earliest_departure(tmp_path: Path) -> None:
    path = tmp_path / "r.rou.xml"
    path.write_text(
        '<routes><vehicle id="v" depart="58000.5" route="r"/><trip id="t" depart="16:10:00"/>'
        '<flow id="f" begin="16:00:00" end="17:00:00"/><person id="p" depart="triggered"/>'
        "</routes>"
    )
    assert earliest_departure(path) == 57600.0
    path.write_text('<routes><vType id="x"/></routes>')
    assert earliest_departure(path) is None


# ------------------------------------------------------------------------------- the start
def test_default_start_lane_is_the_rightmost_car_lane(city: Path, env_factory) -> None:
    env = env_factory(city, ego_route=["1#0", "6#0"], ego_start_pos_m=20.0, ego_speed=5.0)
    _, info = env.reset(seed=0)
    assert info["lane_index"] == 1 and info["edge_id"] == "1#0"
    obs, *_ = env.step(np.zeros(2))
    assert abs(obs["trackPos"][0] + 0.5) < 0.02  # right lane of two: half way to the right edge


def test_requested_sidewalk_is_an_error_before_sumo_starts(city: Path) -> None:
    with pytest.raises(ConfigError, match=r"'1#0_0' of edge '1#0' allows only \['pedestrian'\]"):
        SumoDrivingEnv(city, ego_route=["1#0"], ego_lane=0)
    assert not sim_module._active


def test_track_pos_and_right_ray_ignore_the_sidewalk(city: Path, env_factory) -> None:
    env = env_factory(city, ego_route=["2#0", "4#0"], ego_start_pos_m=30.0, ego_speed=5.0)
    env.reset(seed=0)
    obs, *_ = env.step(np.zeros(2))
    assert abs(obs["trackPos"][0]) < 0.02
    # the -45 degree ray meets the car lane's right edge, 1.6 m to the side
    assert obs["track"][0] == pytest.approx(1.6 / math.sin(math.radians(45.0)), abs=0.05)


def test_random_starts_are_on_car_lanes(city: Path, road: Road, env_factory) -> None:
    env = env_factory(city, random_start=True, ego_speed=5.0, max_steps=5)
    for seed in range(20):
        _, info = env.reset(seed=seed)
        lane = road.net.getEdge(info["edge_id"]).getLanes()[info["lane_index"]]
        assert lane.allows("passenger"), (seed, lane.getID())


def test_a_failed_reset_leaves_no_simulation_open(city: Path, env_factory, tmp_path) -> None:
    # fails after SUMO started: a scripted event names an edge that does not exist
    env = env_factory(city, ego_route=["1#0"], events=[RampFlow(route=("nowhere",))])
    with pytest.raises(Exception, match="nowhere"):
        env.reset(seed=0)
    assert not sim_module._active and not env.sim.running
    # SUMO refuses to start: a vehicle of an undefined type
    bad = tmp_path / "bad.rou.xml"
    bad.write_text('<routes><trip id="t" type="nope" depart="0" from="1#0" to="6#0"/></routes>')
    with pytest.raises(SumoError):
        env_factory(city, ego_route=["1#0"], route_file=bad).reset(seed=0)
    assert not sim_module._active
    env_factory(city, ego_route=["1#0", "6#0"]).reset(seed=0)  # the process is still usable


def test_a_second_env_takes_over_and_the_first_says_so(city: Path, env_factory) -> None:
    first = env_factory(city, ego_route=["1#0", "6#0"])
    first.reset(seed=0)
    env_factory(city, ego_route=["1#0", "6#0"]).reset(seed=0)
    with pytest.raises(RuntimeError, match="another env of this process started SUMO"):
        first.step(np.zeros(2))
    first.reset(seed=1)
    first.step(np.zeros(2))


def test_check_env_with_its_render_check(city: Path) -> None:
    env = gym.make(drl_safety.ENV_ID, net_file=str(city), render_mode="rgb_array", max_steps=50)
    try:
        check_env(env.unwrapped)
    finally:
        env.close()


def test_generated_traffic_drives_on_car_lanes(city: Path, road: Road, env_factory) -> None:
    env = env_factory(
        city, ego_route=["1#0", "6#0"], traffic=TrafficSpec(count=12, clear_zone_m=10.0)
    )
    env.reset(seed=0)
    seen: set[str] = set()
    for _ in range(30):
        env.step(np.zeros(2))
        others = [v for v in env.sim.vehicle_ids() if v != "ego"]
        seen.update(others)
    assert len(seen) >= 8  # (some wait to be inserted, some leave the two edges)
    for v in others:
        edge, index, _ = env.sim.vehicle_lane(v)
        assert road.net.getEdge(edge).getLanes()[index].allows("passenger"), v


# ------------------------------------------------------------------------------- the clock
def test_begin_defaults_to_the_earliest_departure(
    city: Path, late_trips: Path, env_factory
) -> None:
    env = env_factory(city, route_file=late_trips, ego_route=["1#0", "6#0"], max_steps=200)
    _, info = env.reset(seed=0)
    assert 57600.0 <= info["sim_time_s"] <= 57600.2
    seen = 0
    for _ in range(100):
        *_, info = env.step(np.zeros(2))
        seen = max(seen, len(env.sim.vehicle_ids()) - 1)
    assert seen >= 5  # the town's demand is there
    env2 = env_factory(city, route_file=late_trips, ego_route=["1#0", "6#0"], begin_s=57700.0)
    _, info = env2.reset(seed=0)
    assert 57700.0 <= info["sim_time_s"] <= 57700.2


def test_begin_in_sumo_args_points_to_begin_s(city: Path) -> None:
    with pytest.raises(ConfigError, match="begin_s"):
        SumoDrivingEnv(city, sumo_args=("--begin", "100"))


# ------------------------------------------------------------------------------- the route
def test_tracker_follows_the_route_through_a_left_turn(city: Path, road: Road, env_factory):
    """From the right lane of 3#0 the tracker moves to the lane that turns left (SUMO's best
    lane), turns on the internal lane leading to 9#0, then right onto 10#0: the route's end.
    The turn is signalised and the tracker stops on red, hence the longer time limit."""
    env = env_factory(city, ego_route=LEFT_TURN, ego_lane=1, ego_speed=5.0, max_steps=1500)
    # slow enough for the turns: the tracker does not brake for a curve ahead
    ctl = TrackingController(TrackingConfig(target_speed_mps=6.0))
    obs, info = env.reset(seed=0)
    edges, headings, done = [], [], False
    while not done:
        obs, _, term, trunc, info = env.step(ctl.act(obs))
        done = term or trunc
        edges.append(info["edge_id"])
        headings.append(float(obs["laneHeadingError"][0]))
        lp = env.lane_ref.project(info["x"], info["y"])
        assert lp.lane in env.route.lanes
    assert info["termination"] is None and info["truncated_reason"] == "end_of_road"
    visited = [e for i, e in enumerate(edges) if i == 0 or e != edges[i - 1]]
    assert visited == LEFT_TURN
    assert max(abs(h) for h in headings) < 0.6
    assert info["distance_m"] == pytest.approx(env.route.length - env.params.length, abs=3.0)


@pytest.fixture(scope="module")
def crossing(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_crossing(tmp_path_factory.mktemp("crossing"))


@pytest.mark.parametrize("turn", ["south", "north"])
@pytest.mark.parametrize("name", ["tracking+shield", "blend+shield"])
def test_shielded_controllers_take_a_tight_junction_turn(
    crossing: Path, env_factory, name: str, turn: str
) -> None:
    """A right turn of radius 5.1 m (tighter than the car's 7 m at full lock) and a left turn
    of 8 m, reached at 10 m/s: the shield slows for the turn (rule 5b) and steers along the
    route's path through it (rule 3b, ``pathAhead``), so the car stays on the road and on its
    route (``|trackPos| <= 1`` on every normal lane; before rule 3b ``tracking+shield`` came
    out of the right turn at 1.18 and ``blend+shield`` at 2.69, or left the road in the left
    turn, DDPG steering against the tracker) and reaches the route's end."""
    env = env_factory(crossing, ego_route=["in", turn], ego_speed=10.0, max_steps=600)
    ctl = make_controller(name)
    ctl.reset(0)
    obs, info = env.reset(seed=0)
    worst, done, turned = 0.0, False, False
    edges: list[str] = []
    while not done:
        obs, _, term, trunc, info = env.step(ctl.act(obs))
        done = term or trunc
        lane = env.road.lanes[env.lane_ref.locate(info["x"], info["y"]).lane]
        if not lane.internal:
            worst = max(worst, abs(float(obs["trackPos"][0])))
        if not edges or edges[-1] != info["edge_id"]:
            edges.append(info["edge_id"])
        flags = getattr(ctl, "last_commands", {})["flags"]
        turned = turned or bool(flags[FLAG_NAMES.index("turn")])
    assert info["termination"] is None and info["truncated_reason"] == "end_of_road"
    assert [e for e in edges if not e.startswith(":")] == ["in", turn]
    assert worst < 0.8, worst
    assert turned


def test_path_ahead_follows_the_route_through_the_turn(crossing: Path, env_factory) -> None:
    """``pathAhead`` from the lane before the right turn: straight ahead first, then bending
    right (negative y) the way the junction path goes."""
    env = env_factory(crossing, ego_route=["in", "south"], ego_start_pos_m=84.0, max_steps=5)
    obs, _ = env.reset(seed=0)
    path = obs["pathAhead"]
    assert path.shape == (len(PATH_AHEAD_M), 2) and path.dtype == np.float32
    assert np.all(np.diff(path[:, 0]) > 0.0)  # ahead of the car, in order
    assert abs(path[0, 1]) < 0.1  # still straight 2 m ahead
    assert obs["turnAhead"][0] == pytest.approx(6.5, abs=0.1)  # the junction path 6.5 m ahead
    assert path[-1, 1] < -3.0 and path[-1, 1] - path[-2, 1] < -2.0  # 14 m ahead: turning south
    dist = np.hypot(*np.diff(np.vstack([[0.0, 0.0], path]), axis=0).T)
    assert np.all(dist <= np.diff([0.0, *PATH_AHEAD_M]) + 1e-3)  # chords no longer than arcs


def test_sumo_driver_episodes_end_by_time_or_route(city: Path, late_trips: Path, env_factory):
    """SUMO drives the ego through the town's traffic and lights: no false collision while it
    waits in a junction, no off_road or backwards."""
    env = env_factory(
        city, route_file=late_trips, ego_driver="sumo", random_start=True, max_steps=600
    )
    assert_sumo_episodes_end_by_time_or_route(env, seeds=range(3))


# ------------------------------------------------------------------------------- CLI, TOML
def test_dash_edge_ids_on_the_command_line(city: Path, capsys) -> None:
    argv = ["--ego-route", "-3#0,-2#0", "--x", "--ego-route", "--y"]
    assert evaluate.join_dash_values(argv) == ["--ego-route=-3#0,-2#0", "--x", "--ego-route", "--y"]
    assert evaluate.parse_edge_list("-3#0, -2#0 x") == ["-3#0", "-2#0", "x"]
    base = ["--controller", "tracking", "--net", str(city), "--max-steps", "20"]
    assert evaluate.main([*base, "--ego-route", "-3#0,-2#0"]) == 0
    assert evaluate.main([*base, "--ego-route", "-3#0,-1#0"]) == 2
    assert "first gap is after edge 0: '-3#0' does not lead to '-1#0'" in capsys.readouterr().err


def test_scenario_lane_and_begin(city: Path) -> None:
    doc = {"name": "town", "net": str(city), "duration_s": 10.0, "ego_route": ["1#0", "6#0"]}
    sc = parse_scenario({**doc, "begin_s": 57600.0}, city.with_name("town.toml"))
    assert sc.ego.lane == 1 and sc.begin_s == 57600.0
    with pytest.raises(ConfigError, match=r"ego.lane = 0: lane '1#0_0' of edge '1#0' allows only"):
        parse_scenario({**doc, "ego": {"lane": 0}}, city.with_name("town.toml"))


@pytest.mark.slow
def test_a_public_city_network_with_its_demand(env_factory) -> None:
    """Bologna's Andrea Costa quarter (DLR-TS/sumo-scenarios, ``bologna/acosta``; not
    committed: set ``DRL_SAFETY_SUMO_SCENARIOS`` to a clone): 100 random starts succeed and
    SUMO-driven episodes end only by the time limit or the route's end."""
    import os

    root = os.environ.get("DRL_SAFETY_SUMO_SCENARIOS")
    if not root:
        pytest.skip("DRL_SAFETY_SUMO_SCENARIOS (a clone of DLR-TS/sumo-scenarios) is not set")
    base = Path(root) / "bologna" / "acosta"
    kw = {
        "route_file": base / "acosta.rou.xml",
        "sumo_args": ("-a", str(base / "acosta_vtypes.add.xml")),
        "random_start": True,
    }
    env = env_factory(base / "acosta_buslanes.net.xml", max_steps=5, **kw)
    for seed in range(100):
        env.reset(seed=seed)
    env.close()
    env = env_factory(base / "acosta_buslanes.net.xml", ego_driver="sumo", max_steps=600, **kw)
    assert_sumo_episodes_end_by_time_or_route(env, seeds=range(5))


def _oncoming_flow(path: Path, period_s: float, end_s: float) -> Path:
    """Cars coming down ``-7#0`` (south, one lane) towards ``n10`` every ``period_s`` from 0 to
    ``end_s``, turning right (west) onto ``-1#0`` there."""
    path.write_text(
        '<routes><route id="down" edges="-7#0 -1#0"/>'
        f'<flow id="down" route="down" begin="0" end="{end_s}" period="{period_s}" '
        'departSpeed="max" departLane="best"/></routes>'
    )
    return path


@pytest.mark.parametrize("sweep", [True, False])
def test_a_tight_turn_waits_for_the_oncoming_car_its_swing_would_reach(
    city: Path, env_factory, sweep: bool
) -> None:
    """The right turn from ``-6#0`` (two car lanes, west) into ``7#0`` (one lane, north) at the
    traffic light of ``n10`` is tighter than the car can turn (7 m at full lock): following
    it, the ego's front swings about 0.8 m into ``-7#0``'s oncoming lane, up to its stop line.
    A car comes down ``-7#0`` every 7 s for 30 s. With rule 11 (the swept path,
    ``neighbourPoses``) the ego waits, in the junction, until the oncoming lane is clear where
    it will swing (the cars queued at the red light there included: it waits for their green),
    then turns and reaches the route's end untouched. Without it the ego swings into an
    oncoming car and the collision is at its fault (found on the test town: 6 of 15
    random-start ``tracking+shield`` episodes)."""
    routes = _oncoming_flow(city.with_name("oncoming.rou.xml"), 7.0, 30.0)
    env = env_factory(
        city, route_file=routes, ego_route=["-6#0", "7#0"], ego_start_pos_m=50.0, max_steps=900
    )
    ctl = make_controller("tracking+shield", shield=ShieldConfig(sweep_check=sweep))
    record, trace = run_episode(env, ctl, seed=0, trace=True)
    assert trace is not None
    if sweep:
        assert record["collision"] == 0, record
        assert record["termination"] == "end_of_road", record
        assert (trace[f"flags_{FLAG_NAMES.index('sweep')}"] > 0).any()  # it did wait
    else:
        assert record["collision"] == 1, record
        assert record["ego_at_fault"] == 1, record


#: Round 3's ``j`` seed 2, the shipped policy until 2026-12-22: the learner that found the
#: wrong turn below (the shipped one no longer makes it on that seed).
ROUND3_POLICY = Path(__file__).with_name("data") / "policy_round3_j2"


def _town_episode(
    name: str, seed: int, policy: Path | None = None, **changes: Any
) -> tuple[dict, pd.DataFrame]:
    """One episode of ``scenarios/town_traffic.toml`` (the builtin town) with ``name``
    (and ``policy``, default the shipped one; ``changes``: Scenario fields replaced)."""
    from drl_safety.experiments.runner import make_env_for
    from drl_safety.experiments.scenario import load_scenario

    sc = load_scenario(Path(drl_safety.__file__).parents[1] / "scenarios" / "town_traffic.toml")
    sc = dataclasses.replace(sc, **changes)
    ctl = make_controller(name, policy_path=policy)
    env = make_env_for(sc, ctl)
    try:
        record, trace = run_episode(env, ctl, seed=seed, trace=True)
    finally:
        env.close()
    assert trace is not None
    return record, trace


def test_the_town_scenario_does_not_freeze_after_an_aborted_lane_change() -> None:
    """``scenarios/town_traffic.toml`` (the builtin ``town``, random starts, generated traffic)
    seed 1: the tracker, shielded, comes out of the middle junction into the left lane of
    ``8#0``, which does not continue along its route; its change right is aborted (a car in
    the way) and, stopped at the lane's end, it used to wait for ever, the abort unable to
    steer a standing car back (30 s standing, 94 m in 60 s). Now the aborted change is dropped
    when the car stands and the strategic change starts again once it is safe."""
    record, _ = _town_episode("tracking+shield", 1)
    assert record["collision"] == 0 and record["off_road"] == 0, record
    assert record["standstill_s"] < 10.0, record
    assert record["distance_m"] > 200.0, record


def test_an_ego_that_leaves_its_route_stays_in_the_simulation() -> None:
    """``town_traffic`` seed 5 with ``ddpg+sumo-safe-speed`` (no junction rules: the learner
    turns the wrong way at ``n10``): free placement (``moveToXY``) in the junction makes SUMO
    route the ego ``-6#0 -1#0``, off its route; SUMO used to drop it at that route's end (the
    batch row crashed, "Vehicle 'ego' is not known"). Off the route, the ego's SUMO route is
    aimed back at the route's last edge, so the episode runs to its time limit. Driven by the
    policy that found it (``ROUND3_POLICY``), in the traffic of that time (SUMO's lane changes
    in one step; with the default 3 s that learner ends the episode driving backwards)."""
    record, trace = _town_episode(
        "ddpg+sumo-safe-speed", 5, ROUND3_POLICY, lane_change_duration_s=0.0
    )
    assert record["termination"] == "time_limit", record
    assert trace is not None and len(trace) == 600


def test_a_wrong_turn_ends_the_episode_left_route(env_factory) -> None:
    """On the builtin town, the route ``-6#0`` -> ``7#0`` turns right at ``n10``; a
    controller that holds its course goes straight on into ``-1#0``, a lane off its route: the
    episode ends ``left_route`` one second later (route progress stops counting at the
    junction; it used to run on, its progress measured on the nearest route lane), neither a
    collision nor off the road. The shielded tracker takes the turn and reaches the route's
    end."""
    from drl_safety.controllers.constant import ConstantController

    env = env_factory(
        "town", ego_route=["-6#0", "7#0"], ego_start_pos_m=40.0, ego_speed=8.0, max_steps=300
    )
    record, trace = run_episode(env, ConstantController(0.0, 0.0), seed=0, trace=True)
    assert record["termination"] == "left_route", record
    assert record["collision"] == 0 and record["off_road"] == 0
    assert 40.0 < record["distance_m"] < 70.0  # to about the junction (-6#0 is 96 m long)
    assert trace is not None and trace["x_m"].iloc[-1] < 95.0  # west of n10, on -1#0
    record, _ = run_episode(env, make_controller("tracking+shield"), seed=0)
    assert record["termination"] == "end_of_road", record


@pytest.mark.parametrize(
    ("name", "seed"), [("adaptive+shield", 15), ("blend+shield", 5), ("tracking+shield", 19)]
)
def test_no_turn_steering_from_another_lane_than_the_routes(name: str, seed: int) -> None:
    """``town_traffic``: in the left lane of ``8#0``, which does not continue along the route
    (it turns right at ``n21``), the shielded ego had started its change right when the car
    behind in the right lane made it unsafe; rule 3b then took over the steering along the
    route's path, which lies in that lane, dropped the change and cut across: the ego stopped
    straddling the line and the car behind hit it (seed 15 of ``adaptive+shield``, at fault;
    rear-ended and side-swiped in the other two). Rule 3b now starts only from the route's
    lane; before that the strategic change (rule 10) moves the car over when it is safe."""
    record, _ = _town_episode(name, seed)
    assert record["collision"] == 0 and record["off_road"] == 0, record
    assert record["termination"] == "time_limit", record
    assert record["distance_m"] > 250.0, record


@pytest.mark.parametrize(("name", "seed"), [("adaptive+shield", 16), ("blend+shield", 12)])
def test_the_strategic_change_needs_room_for_the_car_not_for_a_lane(name: str, seed: int) -> None:
    """``town_traffic``: stopped at the end of a lane that does not continue, before a
    junction, the shielded ego waited the rest of the episode (47 s and 27 s) with the route's
    lane beside it empty: the rangefinders' right edge, bent by the junction's corner ahead
    (a fitted curvature of -0.047 1/m on a straight), left 2.84 m beyond the line where a lane
    needs 2.88 m (0.9 lane widths). Where the map says the lane is there, the strategic change
    needs only room for the car (its width and the edge margins)."""
    record, _ = _town_episode(name, seed)
    assert record["collision"] == 0 and record["off_road"] == 0, record
    assert record["standstill_s"] < 5.0, record
    assert record["distance_m"] > 250.0, record
