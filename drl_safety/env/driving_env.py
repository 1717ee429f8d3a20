"""The gymnasium environment: SUMO world + our ego dynamics + TORCS/SCR sensors + reward.

``step`` is a short template (HighwayEnv style): ``_simulate`` moves the ego and SUMO,
``_measure`` reads the new state once into a :class:`StepFrame` (lane, progress, gaps), from
which ``_observe`` builds the sensors, ``_reward`` and ``_terminated`` judge the step and
``_info`` reports; the judging methods read the frame and change nothing. The env is configured
by one :class:`~drl_safety.env.config.EnvConfig` and writes no files.

``_measure`` also builds the ``neighbours`` observation (the 16 nearest vehicles in road
coordinates of the ego's lane, README) from the same context subscription, and keeps the last
:data:`~drl_safety.env.attribution.HISTORY_S` seconds of it in a ring buffer; at a collision
step :func:`drl_safety.env.attribution.classify` judges it, and ``info`` reports
``collision_kind``, ``collision_other_id``, ``collision_other_type`` (vType id),
``ego_at_fault`` and ``collision_reason`` (all None at steps without a collision).
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from drl_safety.env.attribution import HISTORY_S, Attribution, RelState, classify
from drl_safety.env.config import REWARDS, EnvConfig
from drl_safety.env.gaps import parallel_gaps
from drl_safety.env.lanes import LaneChoices, PathAhead, TurnAhead
from drl_safety.env.lookahead import CurvatureAhead
from drl_safety.env.obs_buffer import ObsBuffer
from drl_safety.env.placement import EgoPlacer
from drl_safety.env.rangefinder import FanRangefinders
from drl_safety.env.rewards import REWARD_SCALE, lane_limit_terms
from drl_safety.env.route import LaneReference, start_lane
from drl_safety.env.sensors import (
    LANE_CHOICE_KEY,
    N_NEIGHBOURS,
    NEIGHBOUR_POSES_KEY,
    NEIGHBOUR_POSES_SHAPE,
    NEIGHBOUR_RANGE_M,
    NEIGHBOURS_KEY,
    NEIGHBOURS_SHAPE,
    PATH_AHEAD_KEY,
    SIGNAL_DISTANCE_KEY,
    SIGNAL_STATE_KEY,
    TURN_AHEAD_KEY,
    opponent_sectors,
)
from drl_safety.env.signals import RedLightWatch, SignalAhead, nearest_signal, signal_obs
from drl_safety.env.spaces import observation_space
from drl_safety.errors import ConfigError
from drl_safety.world.events import LOOP_REPEATS, Event
from drl_safety.world.geometry import rect_corners, rect_distances, rects_overlap, wrap_angle
from drl_safety.world.road import LaneInfo, LanePoint, Road, earliest_departure, load_road
from drl_safety.world.road_networks import resolve_net
from drl_safety.world.sim import EGO_ID, NO_LEADER_SAFE_SPEED_MPS, Neighbours, Sim
from drl_safety.world.traffic import TrafficGenerator
from drl_safety.world.vehicle import (
    VehicleModel,
    VehicleParams,
    VehicleState,
    lateral_accel_limit,
)

#: An episode ends ``left_route`` once the ego has been this long on a lane off its route [s].
LEFT_ROUTE_S = 1.0
#: How far beyond its nearest route lane's edge the ego's centre must be before the lanes off
#: the route are searched [m].
OFF_ROUTE_MARGIN_M = 0.5
CONTACT_CHECK_M = 1.0  # exact footprint test for pairs closer than this (parallel estimate) [m]
#: A collision SUMO reports for our ego counts only with the footprints this close [m]
#: (:meth:`SumoDrivingEnv._sumo_contact`).
SUMO_CONTACT_TOL_M = 0.1
_NO_COLLISION: dict[str, Any] = {
    "collision_kind": None,
    "collision_other_id": None,
    "collision_other_type": None,
    "ego_at_fault": None,
    "collision_reason": None,
}

Obs = dict[str, NDArray[np.float32]]

__all__ = ["REWARDS", "EgoStart", "EnvConfig", "Event", "StepFrame", "SumoDrivingEnv"]


#: A neighbour on the route within ROUTE_GAP_NEAR_M of the ego whose arc length from it
#: exceeds ROUTE_GAP_CHORD_FACTOR times that distance plus ROUTE_GAP_SLACK_M is measured in the
#: ego lane's local frame: the route passes the same place twice (SumoDrivingEnv._beyond_chord).
ROUTE_GAP_NEAR_M = 15.0
ROUTE_GAP_CHORD_FACTOR = 2.0
ROUTE_GAP_SLACK_M = 30.0


def _local_frame(
    row: NDArray[np.float64], st: VehicleState, lp: LanePoint, ego_lat: float
) -> tuple[float, float, float]:
    """A neighbour (packed ``row``: x, y, heading, ...) in the ego lane's local frame: (along
    the lane's heading at the ego [m], from the lane's right edge [m], heading relative to the
    lane's [rad])."""
    x, y, h = float(row[0]), float(row[1]), float(row[2])
    lh = lp.heading
    rx, ry = x - st.x, y - st.y
    return (
        rx * math.cos(lh) + ry * math.sin(lh),
        ego_lat + math.cos(lh) * ry - math.sin(lh) * rx,
        h - lh,
    )


@dataclass(frozen=True)
class EgoStart:
    """Where the ego starts: route coordinate [m], lane index (0 = rightmost), speed [m/s]."""

    pos_m: float = 0.0
    lane: int | None = None  # SUMO's lane index on the first edge; None: rightmost drivable
    speed_mps: float = 0.0
    lateral_offset_m: float = 0.0  # from the lane centre, left positive
    random: bool = False  # uniform position along the route (loops) and random lane
    speed_max_mps: float | None = None  # with random: speed uniform in [speed_mps, this]

    @classmethod
    def from_config(cls, cfg: EnvConfig) -> EgoStart:
        """The start an :class:`EnvConfig` describes."""
        return cls(
            cfg.ego_start_pos_m,
            cfg.ego_lane,
            cfg.ego_speed,
            cfg.ego_lateral_offset_m,
            cfg.random_start,
            cfg.ego_speed_max,
        )


class StepFrame(NamedTuple):
    """What one step measured, computed once in ``_measure`` and read by the judging methods."""

    first: bool  # the reset's observation: no reward, no termination
    neighbours: Neighbours
    lane_point: LanePoint
    lane: LaneInfo
    on_road: bool
    lane_err: float  # lane heading minus ego heading [rad]
    track_pos: float  # lateral position over the carriageway's half width (TORCS trackPos)
    v_axis: float  # speed along the lane axis [m/s]
    gained_m: float  # route progress this step [m]
    gap_m: float  # min footprint gap [m]
    ttc_s: float  # min time-to-collision [s]
    collided: bool
    stall_steps: int  # the stall clock if this step counts
    left_route: bool  # the ego has been on a lane off its route for LEFT_ROUTE_S
    end_of_road: bool
    neighbours_obs: NDArray[np.float32] | None = None  # the ``neighbours`` key (16, 8)
    poses_obs: NDArray[np.float32] | None = None  # the ``neighbourPoses`` key (16, 4)
    safe_speed: float = NO_LEADER_SAFE_SPEED_MPS  # SUMO's safe speed for the ego [m/s]
    attribution: dict[str, Any] | None = None  # collision_kind, ..., at a collision step
    signal: SignalAhead | None = None  # the next traffic light within SIGNAL_RANGE_M
    red_light_entry: bool = False  # the ego crossed a red stop line in this step


class _HistoryEntry(NamedTuple):
    """One step of the attribution ring buffer: the neighbours' rows (the ``neighbours``
    columns, column 2 the lateral position from the carriageway's right edge, column 8 the
    heading relative to the ego's, unwrapped), the ego's lateral position and speed along its
    lane."""

    t_s: float
    ids: tuple[str, ...]
    rows: NDArray[np.float64]
    ego_lat: float
    ego_v_long: float
    types: tuple[str, ...] = ()


def sumo_contact_confirmed(
    partners: Sequence[str],
    ids: Sequence[str],
    gaps: NDArray[np.float64],
    tol_m: float = SUMO_CONTACT_TOL_M,
) -> bool:
    """Whether SUMO's report of a collision between the ego and ``partners`` is a contact:
    some partner's footprint gap (``gaps``, aligned with the neighbour ``ids``) is at most
    ``tol_m``, or a partner is not among the neighbours (nothing to check it against), or
    SUMO named no partner (its word stands)."""
    if not partners:
        return True
    index = {vid: i for i, vid in enumerate(ids)}
    return any(index.get(v) is None or float(gaps[index[v]]) <= tol_m for v in partners)


class SumoDrivingEnv(gym.Env[Obs, NDArray[np.float32]]):
    """Drive our ego car in SUMO. Action ``(steering, acceleration)`` in [-1, 1]^2.

    Steering +1 is full left (0.366519 rad at the wheels); acceleration > 0 is throttle, < 0
    brake. Actions outside [-1, 1] are clipped; a non-finite action raises ``ValueError``.

    Built from ``config`` (an :class:`EnvConfig`) or from its fields as keyword arguments
    (``SumoDrivingEnv("highway", ego_speed=20.0)``; with ``config`` too they override it).
    :attr:`last_obs` and :attr:`last_info` hold the latest observation and info.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012 (gymnasium)

    def __init__(
        self,
        net_file: str | os.PathLike[str] | None = None,
        route_file: str | os.PathLike[str] | None = None,
        ego_route: Sequence[str] | None = None,
        *,
        config: EnvConfig | None = None,
        **overrides: Any,
    ) -> None:
        super().__init__()
        given = {"net_file": net_file, "route_file": route_file, "ego_route": ego_route}
        overrides = {k: v for k, v in given.items() if v is not None} | overrides
        self.config = cfg = EnvConfig.build(config, overrides)
        self.sensor_cfg = cfg.sensors()
        self._load_road(cfg)
        self.start = EgoStart.from_config(cfg)
        self.render_mode = cfg.render_mode
        self.params = cfg.vehicle or VehicleParams()
        self._grip = lateral_accel_limit(self.params)  # steady cornering limit [m/s^2]
        self.model = VehicleModel(self.params)
        self.observation_space = observation_space(  # type: ignore[assignment]
            len(self.sensor_cfg.track_angles)
        )
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self._track_angles = self.sensor_cfg.track_angles
        self._ray_angles = np.concatenate([self._track_angles, self.sensor_cfg.focus_angles])
        # each distinct ray cast once: the default fans share three angles (focus -1, 0, +1
        # degrees are track rays too); the track and focus values are picked back by index
        self._ray_unique, self._ray_pick = np.unique(self._ray_angles, return_inverse=True)
        self._range = self.sensor_cfg.range_m
        self._rangefinders = FanRangefinders(self.road, self._ray_unique, self._range)
        self._obs_layout = ObsBuffer(self._track_angles.shape[0])
        self.sim = Sim(context_range_m=self._range)
        self._traffic_gen: TrafficGenerator | None = None
        self.state: VehicleState | None = None
        self.neighbours: Neighbours | None = None
        self.last_obs: Obs | None = None
        self.last_info: dict[str, Any] = {}
        self._decel_col = cfg.neighbour_decel == "emergencyDecel"
        # shape length / SUMO length of each lane (SUMO's lane positions are scaled along
        # curved lanes: every lane of an edge has the edge's length)
        self._lane_scale = [
            float(np.sum(np.hypot(*np.diff(shp, axis=0).T))) / ln.length if ln.length > 0 else 1.0
            for ln, shp in zip(self.road.lanes, self.road.lane_shapes, strict=True)
        ]
        self._lane_point: LanePoint | None = None  # _simulate's projection of the new pose
        self.placer = EgoPlacer(self.road, self.route, self.params.length, self._lane_scale)
        self._arc_maps: dict[int, tuple[NDArray[np.float64], NDArray[np.float64], float]] = {}
        self._proj_rel_heading = 0.0
        # per Road lane: centre from its carriageway's right edge [m]; route coordinate of its
        # edge's start (SUMO units) where it is a normal lane of the ego route, else NaN
        lanes = self.road.lanes
        self._lane_right = np.array([ln.centre_offset + ln.half_width for ln in lanes] + [0.0])
        self._lane_base = np.array(
            [
                math.nan if ln.internal else self.route.edge_start.get(ln.edge_id, math.nan)
                for ln in lanes
            ]
            + [math.nan]  # index -1: a lane the Road does not know
        )
        self._history: deque[_HistoryEntry] = deque(
            maxlen=max(round(HISTORY_S / cfg.step_length), 2)
        )
        self._red_watch = RedLightWatch()

    def _load_road(self, cfg: EnvConfig) -> None:
        """The network, the ego route, the route file; the start lane must exist."""
        self.net_file = resolve_net(cfg.net_file)
        self.road: Road = load_road(self.net_file)
        self.route = self.road.make_route(cfg.ego_route)
        self.route_file = (
            self.road.validate_route_file(cfg.route_file) if cfg.route_file is not None else None
        )
        start_lane(self.road, self.route.edges[0], cfg.ego_lane, "SumoDrivingEnv")
        self.lane_ref = LaneReference(self.road, self.route)
        self.lane_choices = LaneChoices(self.road, self.route)
        self.turn_ahead = TurnAhead(self.road, self.route)
        self.path_ahead = PathAhead(self.road, self.route)
        self.curvature_ahead = CurvatureAhead(self.road, self.route)  # profiles built on use
        begin = cfg.begin_s
        if begin is None and self.route_file is not None:
            begin = earliest_departure(self.route_file)
        self.begin_s = 0.0 if begin is None else float(begin)

    # ----------------------------------------------------------------------------- reset
    def reset(
        self,
        *,
        seed: int | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[Obs, dict[str, Any]]:
        """Start SUMO and place the ego.

        ``options`` may override the constructor's start for this episode (e.g. fixed-start
        evaluations): ``{"random_start": bool, "ego_lane": int}``; the lane (SUMO's index) is
        taken modulo the start edge's lane count and must allow the ego.
        """
        super().reset(seed=seed)
        rng = self.np_random
        start = self._episode_start(options)
        cfg = self.config
        self.sim.close()
        self.state = None
        self.sim.start(
            self.net_file,
            [self.route_file] if self.route_file else [],
            seed=int(rng.integers(0, 2**31 - 1)),
            step_length=cfg.step_length,
            extra_args=[
                *cfg.sumo_args,
                *(cfg.traffic.sumo_args() if cfg.traffic is not None else []),
            ],
            begin_s=self.begin_s,
        )
        try:
            return self._begin_episode(start, rng)
        except BaseException:
            self.sim.close()  # a failed reset leaves no simulation open
            self.state = None
            raise

    def _begin_episode(
        self, start: EgoStart, rng: np.random.Generator
    ) -> tuple[Obs, dict[str, Any]]:
        """Place the ego and the traffic in the started simulation; the first observation."""
        cfg = self.config
        coord = self._place_ego(start, rng)
        assert self.state is not None
        self._traffic_gen = None
        for ev in cfg.events:  # first: the generated traffic yields to the scripted vehicles
            ev.reset(self.sim, rng)
        if cfg.traffic is not None:
            self._traffic_gen = TrafficGenerator(cfg.traffic, self.road, self.route)
            self._traffic_gen.populate(self.sim, rng, coord, self.state.speed)
        self._steps = 0
        self._distance = 0.0
        self._stall_steps = 0
        self._off_route_steps = 0  # consecutive steps on a normal lane off the route
        self._steer_prev = self._steer_cmd = 0.0  # steering commands of the last two steps
        self._seg_hint = -1
        self._lane_point = None
        self._history.clear()
        lp = self.lane_ref.project(self.state.x, self.state.y)
        self._coord = self.road.route_coordinate(self.route, lp.lane, lp.s)
        self._set_sumo_accel()
        self.sim.step()
        inserted = self._traffic_gen.drop_uninserted(self.sim) if self._traffic_gen else 0
        frame = self._measure(first=True)
        reward, terms = self._reward(frame)
        info = self._info(frame, reward, terms, None, None)
        info["n_traffic_inserted"] = inserted
        return self._observe(frame), info

    def _episode_start(self, options: dict[str, Any] | None) -> EgoStart:
        """The constructor's start with this episode's ``options`` applied."""
        start = self.start
        if not options:
            return start
        unknown = set(options) - {"random_start", "ego_lane"}
        if unknown:
            raise ConfigError(
                "SumoDrivingEnv.reset",
                "options",
                sorted(unknown),
                "known options: random_start, ego_lane",
            )
        if "random_start" in options:
            start = dataclasses.replace(start, random=bool(options["random_start"]))
        if "ego_lane" in options:
            edge = self.route.edges[0]
            lane = int(options["ego_lane"]) % self.road.net.getEdge(edge).getLaneNumber()
            start_lane(self.road, edge, lane, "SumoDrivingEnv.reset options")
            start = dataclasses.replace(start, lane=lane)
        return start

    def _place_ego(self, st: EgoStart, rng: np.random.Generator) -> float:
        """Draw the start pose, reset our vehicle state and add the ego to SUMO.

        Returns the start's route coordinate [m] (rear bumper).
        """
        coord = st.pos_m
        lane = start_lane(self.road, self.route.edges[0], st.lane, "SumoDrivingEnv")
        half_len = 0.5 * self.params.length
        if st.random:
            span = self.route.length if self.route.closed else 0.5 * self.route.length
            coord = float(rng.uniform(0.0, span))
        x, y, h = self.road.route_pose(self.route, coord + half_len, lane)
        if st.random:
            edge = self.road.lanes[self.road.project(x, y, -1, self.route.lanes).lane].edge_id
            lane = int(rng.integers(0, len(self.road.edge_lanes[edge])))
            x, y, h = self.road.route_pose(self.route, coord + half_len, lane)
        sumo_route = self._sumo_route = self._ego_sumo_route(coord)
        self._route_check = False
        first = self.road.edge_lanes[sumo_route[0]]
        sumo_lane = self.road.lanes[first[min(lane, len(first) - 1)]].sumo_index
        x -= st.lateral_offset_m * math.sin(h)
        y += st.lateral_offset_m * math.cos(h)
        speed = st.speed_mps
        if st.random and st.speed_max_mps is not None:
            speed = float(rng.uniform(st.speed_mps, st.speed_max_mps))
        self.state = self.model.reset(x, y, h, speed)
        self.sim.add_ego(
            sumo_route,
            lane=sumo_lane,
            x=x,
            y=y,
            heading=h,
            speed=speed,
            length=self.params.length,
            width=self.params.width,
            sumo_driven=self.config.ego_driver == "sumo",
        )
        return coord

    def _ego_sumo_route(self, coord: float) -> list[str]:
        """The ego's route in SUMO: from its start edge on; loops repeated (for the sumo driver)."""
        edges = list(self.route.edges)
        k = 0
        for i, e in enumerate(edges):
            if self.route.edge_start[e] <= coord % max(self.route.length, 1e-9):
                k = i
        if self.route.closed:
            return (edges[k:] + edges[:k]) * LOOP_REPEATS
        return edges[k:]

    # ----------------------------------------------------------------------------- step
    def step(
        self,
        action: NDArray[np.floating] | Sequence[float],
    ) -> tuple[Obs, float, bool, bool, dict[str, Any]]:
        """Simulate one step, measure it once, then observe, reward, judge and report it."""
        if self.state is None or not self.sim.running:
            if self.sim.preempted:
                raise RuntimeError(
                    "another env of this process started SUMO, which closed this env's "
                    "simulation (libsumo allows one per process): reset() it, or use one "
                    "process per env (gymnasium's AsyncVectorEnv)"
                )
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,):
            raise ValueError(
                f"action must have shape (2,) = (steering, acceleration), got {a.shape}: {action!r}"
            )
        steer, accel = float(a[0]), float(a[1])
        if not (math.isfinite(steer) and math.isfinite(accel)):
            raise ValueError(f"action is not finite: {action!r}; no step was taken")
        steer = min(max(steer, -1.0), 1.0)
        self._steer_prev, self._steer_cmd = self._steer_cmd, steer
        self._simulate(steer, min(max(accel, -1.0), 1.0))
        frame = self._measure(first=False)
        obs = self._observe(frame)
        reward, terms = self._reward(frame)
        termination = self._terminated(frame)
        if self.config.stall_timeout_s is not None and termination in (None, "stalled"):
            self._stall_steps = frame.stall_steps  # the stall clock runs until something ends
        truncation = None if termination is not None else self._truncated(frame)
        info = self._info(frame, reward, terms, termination, truncation)
        return obs, reward, termination is not None, truncation is not None, info

    def _simulate(self, steer: float, accel: float) -> None:
        """Events, traffic, our ego model (unless SUMO drives it), then one SUMO step."""
        cfg = self.config
        if cfg.events:
            t = self.sim.time_s - self.begin_s  # events' times count from the episode start
            for ev in cfg.events:
                ev.apply(self.sim, t)
        if self._traffic_gen is not None:
            self._traffic_gen.step(self.sim, self.np_random, cfg.step_length)
        assert self.state is not None
        self._set_sumo_accel()
        if cfg.ego_driver == "python":
            st = self.state
            self.model.step(st, steer, accel, cfg.step_length)
            # the new pose's projection: where SUMO gets the ego, and _measure's lane point
            self._lane_point = lp = self.lane_ref.locate(st.x, st.y, self._seg_hint)
            free = self.placer.free_steps
            self.placer.place(self.sim, st, lp)
            if self.placer.free_steps != free:  # moveToXY may replace the ego's SUMO route
                self._route_check = True  # (checked until it is ours again on a normal edge)
        self.sim.step()
        if self._route_check:
            self._route_check = not self.sim.keep_ego_route(self._sumo_route)
        self._steps += 1

    def _set_sumo_accel(self) -> None:
        """With ``sumo_accel="ego"``: give SUMO's driver our car's acceleration for this step."""
        if self.config.sumo_accel == "ego":
            assert self.state is not None
            accel = self.model.full_throttle_accel(self.state, self.config.step_length)
            self.sim.set_ego_accel(accel)

    def _measure(self, first: bool) -> StepFrame:
        """Read the stepped world once: neighbours, the lane, route progress, gaps and TTC.

        Advances the env's own bookkeeping (lane hint, route coordinate, distance); everything
        after it reads the returned frame.
        """
        st = self.state
        assert st is not None
        nb, ego_pose = self.sim.neighbours()
        if self.config.ego_driver == "sumo" and ego_pose is not None:
            self._follow_sumo(st, *ego_pose)
        self.neighbours = nb
        lp = self._lane_point
        if lp is None or self.config.ego_driver != "python":
            lp = self.lane_ref.locate(st.x, st.y, self._seg_hint)
        self._lane_point = None
        off_route = self._off_route(st, lp)
        self._off_route_steps = self._off_route_steps + 1 if off_route and not first else 0
        lp = self.lane_ref.reference(lp)
        self._seg_hint = lp.segment
        lane = self.road.lanes[lp.lane]
        lane_err = wrap_angle(lp.heading - st.psi)
        before = self._distance
        self._advance_route(lp, first, st.vx)
        gap, ttc, collided, hit = self._interactions(st, nb)
        signal, red_entry = self._signal(first, st.vx)
        v_axis = st.vx * math.cos(lane_err) + st.vy * math.sin(lane_err)
        neighbours_obs, poses_obs = self._neighbours_obs(st, lp, lane, lane_err, nb)
        attribution = self._attribute(nb, hit) if collided and not first else None
        return StepFrame(
            first=first,
            neighbours=nb,
            lane_point=lp,
            lane=lane,
            on_road=self.road.on_road_near(st.x, st.y, lp.segment),
            lane_err=lane_err,
            track_pos=(lp.lateral + lane.centre_offset) / lane.half_width,
            v_axis=v_axis,
            gained_m=self._distance - before,
            gap_m=gap,
            ttc_s=ttc,
            collided=collided,
            stall_steps=self._stall_steps + 1 if v_axis < 0.5 else 0,
            left_route=self._off_route_steps * self.config.step_length >= LEFT_ROUTE_S - 1e-9,
            end_of_road=(
                not self.route.closed
                and self._coord is not None
                and self._coord >= self.route.length - self.params.length
            ),
            neighbours_obs=neighbours_obs,
            poses_obs=poses_obs,
            attribution=attribution,
            safe_speed=self.sim.ego_safe_speed(max(0.0, st.vx), self._range),
            signal=signal,
            red_light_entry=red_entry,
        )

    def _signal(self, first: bool, vx: float) -> tuple[SignalAhead | None, bool]:
        """The next traffic light within SIGNAL_RANGE_M (drl_safety.env.signals) and whether
        the ego crossed a red stop line in this step (never at a reset)."""
        sig = nearest_signal(self.sim.ego_next_signals())
        if first:
            self._red_watch.reset(sig)
            return sig, False
        return sig, self._red_watch.update(sig, abs(vx) * self.config.step_length)

    # ----------------------------------------------------------------------------- neighbours
    def _ego_route_coord(self, lp: LanePoint) -> float | None:
        """The ego centre's route coordinate in SUMO's lane-position units (None off route)."""
        info = self.road.lanes[lp.lane]
        base = (
            self.route.via_start.get(info.lane_id)
            if info.internal
            else self.route.edge_start.get(info.edge_id)
        )
        return None if base is None else base + lp.s / self._lane_scale[lp.lane]

    def _arc_map(self, lane_index: int) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
        """Knots mapping a route coordinate (SUMO units) to arc length along the centreline of
        the lanes with index ``lane_index`` (clamped per edge; junctions at scale 1). Cached."""
        cached = self._arc_maps.get(lane_index)
        if cached is not None:
            return cached
        route, road = self.route, self.road
        coords, arcs = [-1e6, 0.0], [-1e6, 0.0]
        for e in route.edges:
            lanes = road.edge_lanes[e]
            li = lanes[min(max(lane_index, 0), len(lanes) - 1)]
            start = route.edge_start[e]
            if start > coords[-1]:  # the junction before it, at scale 1
                arcs.append(arcs[-1] + start - coords[-1])
                coords.append(start)
            length = road.lanes[li].length
            coords.append(start + length)
            arcs.append(arcs[-1] + length * self._lane_scale[li])
        if route.length > coords[-1]:
            arcs.append(arcs[-1] + route.length - coords[-1])
            coords.append(route.length)
        coords.append(coords[-1] + 1e6)
        arcs.append(arcs[-1] + 1e6)
        knots, arc = np.asarray(coords), np.asarray(arcs)
        out = (knots, arc, float(np.interp(route.length, knots, arc)))
        self._arc_maps[lane_index] = out
        return out

    def _neighbours_obs(
        self, st: VehicleState, lp: LanePoint, lane: LaneInfo, lane_err: float, nb: Neighbours
    ) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """The ``neighbours`` and ``neighbourPoses`` observations (README;
        drl_safety.controllers.shield, drl_safety.controllers.sweep) and one ring-buffer entry
        of the relative state for collision attribution.

        The 16 nearest by Euclidean distance are picked first (vectorised); only those get road
        coordinates: a vehicle on an edge of the ego route from SUMO's own lane position (front
        bumper -> centre) and lateral lane offset, its lane's offset across the carriageway
        from the Road; one on a junction-internal or off-route lane from the Road's projection
        (route coordinate where the lane is on the route, else the ego lane's local frame).
        Route coordinates become arc lengths along the centreline of the ego's lane index.
        """
        out = np.zeros(NEIGHBOURS_SHAPE, dtype=np.float32)
        poses = np.zeros(NEIGHBOUR_POSES_SHAPE, dtype=np.float32)
        n = len(nb.ids)
        lane_right = lane.centre_offset + lane.half_width  # ego lane centre from the right edge
        ego_lat = lane_right + lp.lateral
        ego_v_long = st.vx * math.cos(lane_err) + st.vy * math.sin(lane_err)
        t_s = self._steps * self.config.step_length
        if n == 0:
            self._history.append(_HistoryEntry(t_s, (), np.zeros((0, 9)), ego_lat, ego_v_long))
            return out, poses
        packed = (
            nb.packed
            if nb.packed is not None
            else np.column_stack((nb.xy, nb.heading, nb.speed, nb.length, nb.width))
        )
        if n > N_NEIGHBOURS:
            d2 = np.square(packed[:, :2] - (st.x, st.y)).sum(axis=1)
            idx_list = np.argpartition(d2, N_NEIGHBOURS - 1)[:N_NEIGHBOURS].tolist()
            sel = packed[idx_list]
        else:
            idx_list = range(n)  # all of them, in order (lane_details reads them without copying)
            sel = packed
        det = self.sim.lane_details(nb, idx_list)
        s_gap, d, v_long, v_lat = self._road_coords(st, lp, lane, sel, det, ego_lat)
        num = det.num
        decel = num[:, 4] if self._decel_col else num[:, 3]
        rows = np.empty((len(idx_list), 9))
        rows[:, 0] = 1.0
        rows[:, 1] = s_gap
        rows[:, 2] = d
        rows[:, 3] = v_long
        rows[:, 4] = v_lat
        rows[:, 5:7] = sel[:, 4:6]
        rows[:, 7] = decel
        rows[:, 8] = sel[:, 2] - st.psi  # heading relative to the ego's, unwrapped (history only)
        dist = np.hypot(s_gap, d)
        order = dist.argsort(kind="stable")
        if dist[order[-1]] > NEIGHBOUR_RANGE_M:
            order = order[dist[order] <= NEIGHBOUR_RANGE_M]
        rows = rows[order]
        out[: rows.shape[0]] = rows[:, :8]
        picked = sel[order]
        c, s_ = math.cos(st.psi), math.sin(st.psi)
        dx, dy = picked[:, 0] - st.x, picked[:, 1] - st.y
        m = rows.shape[0]
        poses[:m, 0] = dx * c + dy * s_
        poses[:m, 1] = dy * c - dx * s_
        poses[:m, 2] = np.remainder(picked[:, 2] - st.psi + math.pi, 2.0 * math.pi) - math.pi
        poses[:m, 3] = picked[:, 3]
        # attribution history: the rows with the lateral position from the right edge
        rows[:, 2] += lane_right
        keep = order.tolist()
        ids = tuple([nb.ids[idx_list[j]] for j in keep])
        types = tuple([det.type_id[j] for j in keep])
        self._history.append(_HistoryEntry(t_s, ids, rows, ego_lat, ego_v_long, types))
        return out, poses

    def _road_coords(
        self,
        st: VehicleState,
        lp: LanePoint,
        lane: LaneInfo,
        sel: NDArray[np.float64],
        det: Any,
        ego_lat: float,
    ) -> tuple[NDArray[np.float64], ...]:
        """(s_gap, d, v_long, v_lat) of the selected vehicles in the ego lane's road frame."""
        num = det.num
        coord_e = self._ego_route_coord(lp)
        lane_right = lane.centre_offset + lane.half_width  # ego lane centre from the right edge
        lane_index = self.road.lane_index
        li = np.array([lane_index.get(x, -1) for x in det.lane_id], dtype=np.intp)
        # on an edge of the ego route: SUMO's lane position (front bumper -> centre) and offset
        coords = self._lane_base[li] + num[:, 0] - 0.5 * sel[:, 4]
        d = self._lane_right[li] + num[:, 1] - lane_right
        v_long = sel[:, 3]
        v_lat = num[:, 2]
        if coord_e is None:
            coords[:] = math.nan
        off = np.isnan(coords)
        if not off.any():
            s_gap = self._route_gaps(coords, coord_e, lane.index)
            far = self._beyond_chord(s_gap, sel, st)
            if not far.any():
                return s_gap, d, v_long, v_lat
        v_long, v_lat = v_long.copy(), v_lat.copy()
        s_gap = np.zeros(sel.shape[0])
        rel = np.zeros(sel.shape[0])  # heading relative to the lane measured against
        for k in np.flatnonzero(off).tolist():
            self._neighbour_by_projection(k, sel[k], st, lp, ego_lat, coords, s_gap, d)
            rel[k] = self._proj_rel_heading
        on_route = ~np.isnan(coords)
        if on_route.any():
            assert coord_e is not None
            s_gap[on_route] = self._route_gaps(coords[on_route], coord_e, lane.index)
            # A route that comes back past its own start (an open route whose last edge is the
            # reverse of its first, a detour round a block) puts cars beside the ego at route
            # coordinates far behind or ahead: where the arc length disagrees with the
            # distance, the car is measured in the ego lane's local frame, as off the route.
            for k in np.flatnonzero(on_route & self._beyond_chord(s_gap, sel, st)).tolist():
                s_gap[k], d[k], rel[k] = _local_frame(sel[k], st, lp, ego_lat)
                off[k] = True
        v_long[off] = sel[off, 3] * np.cos(rel[off])
        v_lat[off] = sel[off, 3] * np.sin(rel[off])
        d[off] -= lane_right
        return s_gap, d, v_long, v_lat

    @staticmethod
    def _beyond_chord(
        s_gap: NDArray[np.float64], sel: NDArray[np.float64], st: VehicleState
    ) -> NDArray[np.bool_]:
        """Rows within ``ROUTE_GAP_NEAR_M`` of the ego whose route arc length from it exceeds
        ``ROUTE_GAP_CHORD_FACTOR`` times their straight-line distance plus
        ``ROUTE_GAP_SLACK_M``: a car that close is not that far along the road (a half circle
        is 1.57 times its diameter), so its route coordinate belongs to another pass of the
        route by the same place. Cars further away keep their route coordinates (on a circuit,
        the far side of the loop is no car beside the ego)."""
        chord = np.hypot(sel[:, 0] - st.x, sel[:, 1] - st.y)
        return (chord < ROUTE_GAP_NEAR_M) & (
            np.abs(s_gap) > ROUTE_GAP_CHORD_FACTOR * chord + ROUTE_GAP_SLACK_M
        )

    def _route_gaps(
        self, coords: NDArray[np.float64], coord_e: float | None, lane_index: int
    ) -> NDArray[np.float64]:
        """Arc lengths [m] along the ego lane index's centreline from the ego (route coordinate
        ``coord_e``) to ``coords``; wrapped to half a lap on a loop."""
        knots, arcs, loop = self._arc_map(lane_index)
        ce = 0.0 if coord_e is None else coord_e  # never None here: coords are NaN without it
        length = self.route.length
        if self.route.closed:
            coords, ce = coords % length, ce % length
        arc = np.interp(np.concatenate((coords, (ce,))), knots, arcs)  # one call for both
        gap = arc[:-1] - arc[-1]
        if self.route.closed:
            gap = (gap + 0.5 * loop) % loop - 0.5 * loop
        return gap

    def _neighbour_by_projection(
        self,
        k: int,
        row: NDArray[np.float64],
        st: VehicleState,
        lp: LanePoint,
        ego_lat: float,
        coords: NDArray[np.float64],
        s_gap: NDArray[np.float64],
        d: NDArray[np.float64],
    ) -> None:
        """Road coordinates of neighbour ``k`` (packed ``row``) on a junction-internal or
        off-route lane, from the Road's projection: a route coordinate into ``coords[k]`` where
        its lane is on the route, else ``s_gap[k]`` in the ego lane's local frame; its lateral
        position from the right edge into ``d[k]``; its heading relative to its lane's (or the
        ego lane's) in ``_proj_rel_heading``."""
        x, y, h = float(row[0]), float(row[1]), float(row[2])
        q = self.road.project(x, y)
        qi = self.road.lanes[q.lane]
        c = self.road.route_coordinate(self.route, q.lane, q.s)
        if c is not None and self._ego_route_coord(lp) is not None:
            coords[k] = c - q.s + q.s / self._lane_scale[q.lane]
            d[k] = qi.centre_offset + qi.half_width + q.lateral
            self._proj_rel_heading = h - q.heading
        else:  # off the route: the ego lane's local frame
            s_gap[k], d[k], self._proj_rel_heading = _local_frame(row, st, lp, ego_lat)

    def _attribute(self, nb: Neighbours, hit: int) -> dict[str, Any]:
        """Kind, other vehicle and fault of this step's collision (drl_safety.env.attribution).

        The other vehicle is the one our footprint check found overlapping, else the one SUMO's
        collision list pairs with the ego.
        """
        other: str | None = nb.ids[hit] if hit >= 0 else None
        other_type: str | None = None
        if other is None:
            for c in self.sim.collisions():
                if c.collider == EGO_ID and c.victim != EGO_ID:
                    other, other_type = c.victim, c.victim_type
                elif c.victim == EGO_ID and c.collider != EGO_ID:
                    other, other_type = c.collider, c.collider_type
                if other is not None:
                    break
        if other is None:
            return {**_NO_COLLISION, "collision_kind": "unknown", "ego_at_fault": True}
        p = self.params
        history: list[RelState] = []
        for e in self._history:
            if other not in e.ids:
                continue
            j = e.ids.index(other)
            r = e.rows[j]
            if other_type is None and e.types:
                other_type = e.types[j]
            history.append(
                RelState(
                    t_s=e.t_s,
                    s_gap=float(r[1]),
                    ego_lat=e.ego_lat,
                    other_lat=float(r[2]),
                    ego_v_long=e.ego_v_long,
                    other_v_long=float(r[3]),
                    rel_heading=float(r[8]),
                    ego_length=p.length,
                    ego_width=p.width,
                    other_length=float(r[5]),
                    other_width=float(r[6]),
                    other_decel=float(r[7]),
                )
            )
        if other_type is None:
            other_type = self.sim.vehicle_type(other) if self.sim.has_vehicle(other) else None
        res: Attribution = classify(history)
        return {
            "collision_kind": res.kind,
            "collision_other_id": other,
            "collision_other_type": other_type,
            "ego_at_fault": res.ego_at_fault,
            "collision_reason": res.reason,
        }

    def _advance_route(self, lp: LanePoint, first: bool, vx: float) -> None:
        """Move the route coordinate to ``lp`` and add the progress (not at a reset)."""
        coord = self.road.route_coordinate(self.route, lp.lane, lp.s)
        if coord is not None and self._coord is not None and not first:
            delta = coord - self._coord
            if self.route.closed:
                delta = (delta + 0.5 * self.route.length) % self.route.length - (
                    0.5 * self.route.length
                )
            if abs(delta) < 10.0 * max(vx, 5.0) * self.config.step_length:
                self._distance += delta
        if coord is not None:
            self._coord = coord

    # ----------------------------------------------------------------------------- judge
    def _observe(self, frame: StepFrame) -> Obs:
        """The TORCS/SCR sensors and the lane observations of the frame.

        One fresh float32 buffer a step (drl_safety.env.obs_buffer), filled in a few calls;
        every key is a view of its own part of it.
        """
        st = self.state
        assert st is not None
        x, y, h = st.x, st.y, st.psi
        lay = self._obs_layout
        buf = lay.new()
        if frame.on_road:
            buf[lay.rays] = self._rangefinders(x, y, h)[self._ray_pick]
        else:
            buf[lay.rays] = -1.0
        buf[lay.opponents] = opponent_sectors(x, y, h, frame.neighbours.xy, self._range)[0]
        lane, lane_err, lp = frame.lane, frame.lane_err, frame.lane_point
        values = [*st.wheel_speeds, lane_err, frame.track_pos, st.vx, st.vy, st.rpm]
        values += (lp.lateral, lane_err, lane.width, lane.speed, frame.safe_speed)
        values.append(st.vx / lane.speed if lane.speed > 0.0 else 0.0)  # speedRatio
        values += self.curvature_ahead.values(self._coord or 0.0, lane.index)
        values += self.path_ahead.values(lp, x, y, h)
        buf[lay.values] = values
        np.multiply(
            buf[lay.curvature], np.float32(st.vx * st.vx / self._grip), out=buf[lay.lat_accel]
        )
        obs = lay.views(buf)
        obs[NEIGHBOURS_KEY] = (
            frame.neighbours_obs
            if frame.neighbours_obs is not None
            else np.zeros(NEIGHBOURS_SHAPE, np.float32)
        )
        obs[NEIGHBOUR_POSES_KEY] = (
            frame.poses_obs
            if frame.poses_obs is not None
            else np.zeros(NEIGHBOUR_POSES_SHAPE, np.float32)
        )
        obs[SIGNAL_DISTANCE_KEY], obs[SIGNAL_STATE_KEY] = signal_obs(frame.signal)
        obs[LANE_CHOICE_KEY] = self.lane_choices(lp.lane)
        obs[TURN_AHEAD_KEY] = self.turn_ahead(lp)
        obs[PATH_AHEAD_KEY] = lay.path(buf)
        self.last_obs = obs
        return obs

    def _reward(self, frame: StepFrame) -> tuple[float, dict[str, float]]:
        """The step's reward (0 at a reset) and its named terms."""
        terms = self._reward_terms(frame)
        return (0.0 if frame.first else float(sum(terms.values()))), terms

    def _reward_terms(self, frame: StepFrame) -> dict[str, float]:
        """Named reward terms (their sum is the reward), in the paper's scale (km/h / 150).

        ``gym_torcs_limit`` is ``gym_torcs`` with the speed term capped at the lane's speed
        limit: no reward for speeding, so a policy learns to hold the limit.
        """
        name = self.config.reward
        if name == "paper":
            return {"speed_along_axis": frame.v_axis * REWARD_SCALE}
        assert self.state is not None
        vx, angle = self.state.vx, frame.lane_err
        if name == "lane_limit":
            cfg = self.config
            return lane_limit_terms(
                frame.v_axis,
                frame.lane.speed,
                frame.lane_point.lateral,
                vx,
                angle,
                self.state.ay,
                self._grip,
                speeding_weight=cfg.reward_speeding_weight,
                lane_offset_weight=cfg.reward_lane_offset_weight,
                lateral_weight=cfg.reward_lateral_weight,
                lateral_free=cfg.reward_lateral_free,
                steering_change=abs(self._steer_cmd - self._steer_prev),
                steering_weight=cfg.reward_steering_weight,
            )
        if name in ("gym_torcs", "gym_torcs_limit"):
            along = vx * math.cos(angle)
            if name == "gym_torcs_limit":
                along = min(along, frame.lane.speed)
            return {
                "speed_along_axis": along * REWARD_SCALE,
                "lateral_speed_penalty": -abs(vx * math.sin(angle)) * REWARD_SCALE,
                "off_centre_penalty": -abs(vx * frame.track_pos) * REWARD_SCALE,
            }
        # progress: route distance gained this step, as a speed
        gained = 0.0 if frame.first else frame.gained_m / self.config.step_length * REWARD_SCALE
        return {"progress": gained}

    def _off_route(self, st: VehicleState, located: LanePoint) -> bool:
        """Whether the ego's centre is on a normal lane that is not on its route (a wrong turn
        at a junction: the route's lanes are elsewhere). Searched only where the nearest route
        lane ``located`` is more than half a lane away (on the built-in roads only the highway's
        on-ramp is off the routes)."""
        near = self.road.lanes[located.lane]
        if abs(located.lateral) <= 0.5 * near.width + OFF_ROUTE_MARGIN_M:
            return False
        q = self.road.project(st.x, st.y)
        lane = self.road.lanes[q.lane]
        return (
            q.lane not in self.route.lanes
            and not lane.internal
            and abs(q.lateral) <= 0.5 * lane.width
        )

    def _terminated(self, frame: StepFrame) -> str | None:
        """Why the episode ends at this step (collision, off_road, left_route, backwards,
        stalled), or None."""
        if frame.first:
            return None
        assert self.state is not None
        timeout = self.config.stall_timeout_s
        if frame.collided:
            return "collision"
        if not frame.on_road:
            return "off_road"
        if frame.left_route:
            return "left_route"
        if math.cos(frame.lane_err) < 0.0 and self.state.vx > 0.5:
            return "backwards"
        if timeout is not None and frame.stall_steps * self.config.step_length >= timeout - 1e-9:
            return "stalled"
        return None

    def _truncated(self, frame: StepFrame) -> str | None:
        """Why the episode is cut short (time_limit, end_of_road), or None."""
        if self._steps >= self.config.max_steps:
            return "time_limit"
        return "end_of_road" if frame.end_of_road else None

    def _info(
        self,
        frame: StepFrame,
        reward: float,
        terms: dict[str, float],
        termination: str | None,
        truncation: str | None,
    ) -> dict[str, Any]:
        """The step's report (keys of docs/ARCHITECTURE.md)."""
        st = self.state
        assert st is not None
        lane = frame.lane
        info: dict[str, Any] = {
            "termination": termination,
            "truncated_reason": truncation,
            "reward": reward,
            "reward_terms": terms,
            "sim_time_s": self.sim.time_s,
            "step": self._steps,
            "distance_m": self._distance,
            "laps": int(self._distance // self.route.length) if self.route.closed else 0,
            "speed_mps": math.hypot(st.vx, st.vy),
            "speed_along_axis_mps": frame.v_axis,
            "x": st.x,
            "y": st.y,
            "heading": st.psi,
            "edge_id": lane.edge_id,
            "lane_index": lane.sumo_index,
            "lane_offset_m": frame.lane_point.lateral,
            "min_gap_m": frame.gap_m,
            "min_ttc_s": frame.ttc_s,
            "lat_accel_mps2": st.ay,
            "long_accel_mps2": st.ax,
            "collision": frame.collided,
            "off_road": not frame.on_road,
            "n_opponents": len(frame.neighbours.ids),
            "end_of_road": frame.end_of_road,
            "signal_state": None if frame.signal is None else frame.signal.state,
            "signal_distance_m": math.inf if frame.signal is None else frame.signal.distance_m,
            "red_light_entry": frame.red_light_entry,
        }
        info.update(frame.attribution or _NO_COLLISION)
        self.last_info = info
        return info

    # ----------------------------------------------------------------------------- world
    def _follow_sumo(self, st: VehicleState, x: float, y: float, h: float, speed: float) -> None:
        """Copy SUMO's pose of a SUMO-driven ego into our state (rpm/wheels from the speed)."""
        dt = self.config.step_length
        st.ay = speed * wrap_angle(h - st.psi) / dt
        st.ax = (speed - st.vx) / dt
        st.r = wrap_angle(h - st.psi) / dt
        st.x, st.y, st.psi, st.vx, st.vy = x, y, h, speed, 0.0
        # drivetrain consistent with the speed; with our car's acceleration, in the gear our
        # gearbox would be in along SUMO's speeds (its acceleration depends on it)
        gear = self.model.road_gear(st.gear, speed) if self.config.sumo_accel == "ego" else None
        fresh = self.model.reset(x, y, h, speed, gear=gear)
        st.wheel_speeds, st.rpm, st.gear = fresh.wheel_speeds, fresh.rpm, fresh.gear

    def _interactions(
        self,
        st: VehicleState,
        nb: Neighbours,
    ) -> tuple[float, float, bool, int]:
        """Min footprint gap [m], min time-to-collision [s], whether the ego collided, and the
        index in ``nb`` of the vehicle whose footprint overlaps the ego's (nearest; -1: none).

        Gaps use the ego-frame separation of the two footprints, exact for parallel vehicles
        (drl_safety.env.gaps, with the TTC of the vehicles in the ego's path that close in on
        it); pairs closer than ``CONTACT_CHECK_M`` get the exact oriented-rectangle (SAT) test
        and distance.
        """
        if nb.xy.shape[0] == 0:
            return math.inf, math.inf, self.sim.ego_collided(), -1
        p = self.params
        ego = (st.x, st.y, st.psi, st.vx, p.length, p.width)
        gaps, ttc = parallel_gaps(ego, nb.xy, nb.heading, nb.speed, nb.length, nb.width)
        collided = False
        hit = -1
        near = (gaps < CONTACT_CHECK_M).nonzero()[0]
        if near.size:
            ego_r = rect_corners(
                np.array(st.x),
                np.array(st.y),
                np.array(st.psi),
                np.array(p.length),
                np.array(p.width),
            )
            opp_r = rect_corners(
                nb.xy[near, 0], nb.xy[near, 1], nb.heading[near], nb.length[near], nb.width[near]
            )
            gaps[near] = rect_distances(ego_r, opp_r)
            overlap = rects_overlap(ego_r, opp_r)
            if self.config.ego_driver == "sumo":  # SUMO's driver: SUMO's collisions are its
                overlap[:] = False  # (it lets cars wait overlapping inside a junction)
            collided = bool(overlap.any())
            if collided:
                hits = near[overlap]
                dx, dy = nb.xy[hits, 0] - st.x, nb.xy[hits, 1] - st.y
                hit = int(hits[np.argmin(np.hypot(dx, dy))])
        if not collided and self.sim.ego_collided():
            collided = self._sumo_contact(nb, gaps)  # the other: from SUMO's list
        return float(gaps.min()), ttc, collided, hit

    def _sumo_contact(self, nb: Neighbours, gaps: NDArray[np.float64]) -> bool:
        """Whether a collision SUMO reported for the ego is a contact.

        SUMO's own driver: SUMO's word. Our ego: SUMO's check without the sublane model is one
        lane at a time (positions along the lane, lateral positions ignored), so it also flags a
        car that shares a lane with the ego while apart across it: a car in a continuous lane
        change (``lane_change_duration_s``) has a shadow in the next lane, and our ego, placed
        with ``moveToXY``, straddles lanes. Such a report counts only where the two footprints
        are within ``SUMO_CONTACT_TOL_M`` (SUMO's bumper-to-bumper check flags gaps that the
        footprints see as a few centimetres), or where the other vehicle is not among the
        neighbours (nothing to check it against)."""
        if self.config.ego_driver == "sumo":
            return True
        partners = [
            c.victim if c.collider == EGO_ID else c.collider
            for c in self.sim.collisions()
            if EGO_ID in (c.collider, c.victim)
        ]
        return sumo_contact_confirmed(partners, nb.ids, gaps)

    # ----------------------------------------------------------------------------- misc
    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode != "rgb_array":
            return None
        from drl_safety.env.render import render_frame

        return render_frame(self)

    def close(self) -> None:
        self.sim.close()
        self.state = None
