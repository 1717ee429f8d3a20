"""The ``laneChoice`` key (drl_safety.env.lanes) and the shield's use of it, in real SUMO.

The nets are built in the tests (tests/lane_helpers.py, tests/signal_helpers.py). A shield
without the key (:class:`WithoutLaneChoice`) reproduces what the shield did before the key
existed: it trusted its rangefinders, which see the opposite carriageway as road.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from lane_helpers import build_fork, build_two_way
from signal_helpers import GRID_ROUTE, build_grid

from drl_safety.controllers import make_controller
from drl_safety.controllers.lane_choice import LaneChoice, read_lane_choice
from drl_safety.env.lanes import LaneChoices
from drl_safety.env.sensors import LANE_CHOICE_FIELDS, LANE_CHOICE_KEY, OBS_LAYOUT
from drl_safety.experiments.runner import make_env_for, run_episode
from drl_safety.experiments.scenario import load_scenario
from drl_safety.world.road import Road
from drl_safety.world.road_networks import resolve_net
from drl_safety.world.traffic import TrafficSpec


class WithoutLaneChoice:
    """A controller that hands ``inner`` the observation without the ``laneChoice`` key."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.name = f"{inner.name}-without-laneChoice"

    @property
    def last_commands(self) -> dict[str, np.ndarray]:
        return self.inner.last_commands

    def reset(self, seed: int | None = None) -> None:
        self.inner.reset(seed)

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        return self.inner.act({k: v for k, v in obs.items() if k != LANE_CHOICE_KEY})


def _lanes(road: Road, choices: LaneChoices) -> dict[str, list[float]]:
    return {ln.lane_id: choices(k).tolist() for k, ln in enumerate(road.lanes)}


def test_the_key_on_a_fork_where_only_the_left_lane_turns(tmp_path: Path) -> None:
    road = Road(build_fork(tmp_path))
    left_turn = _lanes(road, LaneChoices(road, road.make_route(["w_in", "n_out"])))
    # lanesLeft, lanesRight, leftContinues, hereContinues, rightContinues, inJunction
    assert left_turn["w_in_0"] == [1, 0, 1, 0, 0, 0]
    assert left_turn["w_in_1"] == [0, 1, 0, 1, 0, 0]
    assert left_turn["n_out_0"] == [0, 0, 0, 1, 0, 0]  # the route's last edge: it continues
    assert left_turn[":c_2_0"] == [0, 0, 0, 1, 0, 1]  # inside the junction
    straight = _lanes(road, LaneChoices(road, road.make_route(["w_in", "e_out"])))
    assert straight["w_in_0"] == [1, 0, 1, 1, 0, 0]
    assert straight["w_in_1"] == [0, 1, 0, 1, 1, 0]
    assert OBS_LAYOUT[LANE_CHOICE_KEY][0] == len(LANE_CHOICE_FIELDS) == 6


def test_the_key_is_in_the_observation_fresh_each_step(tmp_path: Path, env_factory) -> None:
    env = env_factory(str(build_fork(tmp_path)), ego_route=["w_in", "n_out"], ego_lane=0)
    obs, _ = env.reset(seed=0)
    assert obs[LANE_CHOICE_KEY].tolist() == [1, 0, 1, 0, 0, 0]
    assert env.observation_space[LANE_CHOICE_KEY].contains(obs[LANE_CHOICE_KEY])
    obs[LANE_CHOICE_KEY][0] = 5.0  # the user's copy: the next step is not affected
    again, *_ = env.step(np.zeros(2))
    assert again[LANE_CHOICE_KEY].tolist() == [1, 0, 1, 0, 0, 0]


def test_reading_the_key() -> None:
    assert read_lane_choice({}) is None
    lc = read_lane_choice({LANE_CHOICE_KEY: np.array([0, 2, 0, 1, 1, 0], np.float32)})
    assert lc == LaneChoice(0, 2, False, True, True, False)
    assert not lc.exists(1) and lc.exists(-1) and lc.continues(-1) and not lc.continues(1)
    junction = LaneChoice(1, 1, True, True, True, True)
    assert not junction.exists(1) and not junction.exists(-1)
    with pytest.raises(ValueError, match=r"laneChoice.*5 values.*lanesLeft"):
        read_lane_choice({LANE_CHOICE_KEY: np.zeros(5, np.float32)})


def test_the_key_seen_from_a_lane_beside_the_reference() -> None:
    """Where the env's reference is the nearest lane that continues and the ego is still in
    the one beside it, the shield reads the key from the lane it occupies (hand values)."""
    # reference hm_1 of the highway's merge section: 2 lanes left, the ending hm_0 right
    ref = LaneChoice(2, 1, True, True, False, False)
    assert ref.seen_from(0) == ref
    # from hm_0: 3 lanes left, none right; its own lane ends, the one to its left continues
    assert ref.seen_from(-1) == LaneChoice(3, 0, True, False, False, False)
    # a 4-lane edge whose two right lanes turn off, the ego in the rightmost (reference: the
    # third from the right): lanes between the ego and the reference do not continue either
    ref4 = LaneChoice(1, 2, True, True, False, False)
    assert ref4.seen_from(-2) == LaneChoice(3, 0, False, False, False, False)
    assert ref4.seen_from(-1) == LaneChoice(2, 1, True, False, False, False)
    # mirrored: the left lane turns off, the ego in it; its right neighbour (the reference)
    # and the one beyond (the reference's right neighbour) continue
    ref3 = LaneChoice(1, 1, False, True, True, False)
    assert ref3.seen_from(1) == LaneChoice(0, 2, False, False, True, False)


def _changes_into_no_lane(trace: Any, lanes_on_edge: int) -> int:
    """Steps whose lane-change target lies beyond the edge's lanes (a trace row has the lane
    after its step, the command was chosen in the lane of the row before)."""
    seen = trace["lane_index"].shift(1).fillna(trace["lane_index"].iloc[0])
    target = seen + trace["target_lane"]
    return int(((trace["target_lane"] != 0) & ((target < 0) | (target >= lanes_on_edge))).sum())


@pytest.mark.parametrize("name", ["tracking+shield", "blend+shield"])
def test_a_fork_the_shield_moves_to_the_lane_that_turns(
    name: str, tmp_path: Path, env_factory
) -> None:
    """Start in the right lane, 400 m before a junction where only the left lane turns left
    (by 45 degrees): the shield changes to the left lane by itself, long before the lane
    reference hands over (100 m before the end), and never to the right. ``tracking+shield``
    then takes the turn and reaches the route's end; ``blend+shield`` (DDPG's part does not
    follow a route's turn) is only asked to be in the turning lane at the junction."""
    net = build_fork(tmp_path, north=(200.0, 200.0))
    env = env_factory(str(net), ego_route=["w_in", "n_out"], ego_lane=0, ego_speed=10.0)
    record, trace = run_episode(env, make_controller(name), seed=0, trace=True)
    assert trace is not None
    assert (trace["target_lane"] == 1).any() and not (trace["target_lane"] == -1).any()
    first_change = trace.index[trace["target_lane"] == 1][0]
    assert trace.loc[first_change, "t_s"] < 2.0  # at the start, 400 m before the junction
    on_w_in = trace[trace["edge_id"] == "w_in"]
    assert on_w_in["lane_index"].iloc[-1] == 1  # in the turning lane at the junction
    assert record["collision"] == 0
    if name == "tracking+shield":
        assert record["termination"] == "end_of_road", record
        assert record["off_road"] == 0 and trace["edge_id"].iloc[-1] == "n_out"


def test_one_lane_with_a_slow_leader_the_shield_follows(tmp_path: Path, env_factory) -> None:
    """A 1-lane road (one lane each way) and a car at 4 m/s 40 m ahead: without the key the
    shield overtakes on the opposite carriageway; with it, it follows."""

    toml = tmp_path / "slow_leader.toml"
    toml.write_text(
        f"""name = "slow_leader"
net = "{build_two_way(tmp_path)}"
ego_route = ["a"]
duration_s = 40.0
[ego]
speed_mps = 10.0
start_pos_m = 20.0
[[events]]
type = "slow_vehicle"
ahead_m = 40.0
speed_mps = 4.0
"""
    )
    scenario = load_scenario(toml)

    def run(controller: Any) -> tuple[dict[str, Any], Any]:
        env = make_env_for(scenario, controller)
        try:
            return run_episode(env, controller, seed=0, trace=True)
        finally:
            env.close()

    _, blind_trace = run(WithoutLaneChoice(make_controller("tracking+shield")))
    assert _changes_into_no_lane(blind_trace, 1) > 0  # the old behaviour
    record, trace = run(make_controller("tracking+shield"))
    assert _changes_into_no_lane(trace, 1) == 0 and (trace["target_lane"] == 0).all()
    assert record["collision"] == 0 and record["off_road"] == 0, record
    assert record["termination"] in ("time_limit", "end_of_road"), record
    assert trace["lane_offset_m"].abs().max() < 1.6 - 0.9  # the car stayed in its lane
    assert trace["speed_mps"].iloc[-50:].max() < 4.0 + 0.5  # behind the leader


@pytest.mark.parametrize("name", ["tracking+shield", "blend+shield"])
def test_the_grid_queue_behind_a_red_stays_on_its_carriageway(
    name: str, tmp_path: Path, env_factory
) -> None:
    """The grid city with 20 cars (seed 0): without the key the shield changed into a lane
    that is not there (the opposite carriageway, or beside the rightmost lane) and left the
    road; with it, no such change, and no off_road or backwards end."""
    net = str(build_grid(tmp_path))

    def run(controller: Any) -> tuple[dict[str, Any], Any]:
        env = env_factory(
            net,
            ego_route=list(GRID_ROUTE),
            ego_speed=8.0,
            max_steps=1500,
            traffic=TrafficSpec(count=20),
        )
        record, trace = run_episode(env, controller, seed=0, trace=True)
        env.close()
        return record, trace

    if name == "tracking+shield":  # reproduce the bug first
        _, blind_trace = run(WithoutLaneChoice(make_controller(name)))
        assert _changes_into_no_lane(blind_trace, 2) > 0
        # How that episode ends has varied with the traffic and the collision test (it left
        # the road, drove backwards, or met a car in the lane it should not be in; since
        # SUMO's reports need touching footprints, it can reach the end of its route): the
        # change into no lane is the bug.
    record, trace = run(make_controller(name))
    assert _changes_into_no_lane(trace, 2) == 0
    assert record["termination"] not in ("off_road", "backwards"), record
    assert record["ego_at_fault"] != 1, record
    assert record["red_light_entries"] == 0


def test_an_acceleration_lane_does_not_continue() -> None:
    """On the built-in highway the on-ramp's acceleration lane hm_0 enters h3_0 by a minor
    link, as hm_1 does by a major one: a lane drop. It is not one of the lanes that continue
    onto h3 (so the shield's lane choice never targets it, and a tracker in it hands over to
    hm_1 before its end), while hm_1..hm_3 are."""
    road = Road(resolve_net("highway"))
    route = road.make_route(["h1", "h2", "hm", "h3", "h4"])
    ids = {road.lanes[k].lane_id for k in route.connecting["hm"]}
    assert ids == {"hm_1", "hm_2", "hm_3"}
    choice = LaneChoices(road, route)(road.lane_index["hm_1"])
    fields = dict(zip(LANE_CHOICE_FIELDS, choice, strict=True))
    assert fields["lanesRight"] == 1 and fields["rightContinues"] == 0
    assert fields["hereContinues"] == 1 and fields["leftContinues"] == 1
