"""Generated opponent traffic: SUMO vehicles spread along the ego route at a given density.

The vehicles are driven by SUMO's own car-following (``car_follow_model``, passed to SUMO as
``--carfollow.model``) and lane-change models. On a closed loop they circulate for ever; on an
open road an inflow at the route start keeps the density (flow = density x mean speed).

No vehicle appears from nowhere. SUMO keeps a vehicle it cannot insert (its place taken, or
no safe speed there) pending and inserts it later, wherever its place frees up; for the
initial vehicles that is anywhere along the route, in the middle of the traffic and beside the
ego, which SUMO sees in one lane only (until 2026-12-18 the initial vehicles departed at their
desired speed, so in dense scenarios most of them, up to 430 of 460 on ``highway_dense``, were
pending and materialised during the episode, causing the side-swipes of a straddling ego that
the attribution called the other car's). So the initial vehicles depart at the highest speed
that is safe where they are (SUMO's ``departSpeed="max"``), those SUMO still cannot insert at
the first step are removed (:meth:`TrafficGenerator.drop_uninserted`; the env reports the
count inserted as ``info["n_traffic_inserted"]``), and the inflow queues at most one vehicle
per entry lane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drl_safety.config import Config, param
from drl_safety.world.events import LOOP_REPEATS
from drl_safety.world.road import Road, Route
from drl_safety.world.sim import Sim

CAR_FOLLOW_MODELS = (
    "Krauss",
    "KraussPS",
    "KraussOrig1",
    "IDM",
    "IDMM",
    "EIDM",
    "ACC",
    "CACC",
    "W99",
    "Wiedemann",
    "BKerner",
    "SmartSK",
    "Daniel1",
    "PWagner2009",
)


@dataclass(frozen=True)
class VType(Config):
    """An opponent vehicle type (SUMO vType attributes, SI units)."""

    name: str = param("car", help="type name (the TOML table name in [traffic.vtypes.NAME])")
    share: float = param(1.0, gt=0.0, help="fraction of vehicles of this type")
    length: float = param(4.6, gt=0.0, unit="m", help="vehicle length")
    width: float = param(1.8, gt=0.0, unit="m", help="vehicle width")
    max_speed: float = param(55.0, gt=0.0, unit="m/s", help="maximum speed")
    accel: float = param(2.6, gt=0.0, unit="m/s^2", help="maximum acceleration")
    decel: float = param(4.5, gt=0.0, unit="m/s^2", help="comfortable deceleration")
    min_gap: float = param(2.5, ge=0.0, unit="m", help="standstill gap")
    tau: float = param(1.0, gt=0.0, unit="s", help="desired time headway")
    sigma: float = param(0.5, ge=0.0, le=1.0, help="driver imperfection (Krauss)")


@dataclass(frozen=True)
class TrafficSpec(Config):
    """Opponent traffic generated at reset."""

    density_veh_per_km_lane: float = param(
        10.0, ge=0.0, le=200.0, unit="veh/km/lane", help="vehicles per lane-km (jam: 200)"
    )
    speed_factor_mean: float = param(1.0, gt=0.0, le=3.0, help="mean desired speed / speed limit")
    speed_factor_dev: float = param(
        0.1, ge=0.0, le=1.0, help="standard deviation of the speed factor"
    )
    vtypes: tuple[VType, ...] = param(
        default_factory=lambda: (VType(),), help="vehicle mix (shares are normalised)"
    )
    lc_eagerness: float = param(
        1.0, ge=0.0, le=100.0, help="scales SUMO's lcSpeedGain (0 = never overtake)"
    )
    car_follow_model: str = param(
        "Krauss", choices=CAR_FOLLOW_MODELS, help="SUMO car-following model"
    )
    count: int | None = param(None, ge=0, help="exact number of vehicles; overrides the density")
    clear_zone_m: float = param(
        20.0, ge=0.0, unit="m", help="no opponent this close (route distance) to the ego start"
    )
    clear_headway_s: float = param(
        1.0,
        ge=0.0,
        unit="s",
        help="ahead of the ego start, no opponent within this headway plus the stopping"
        " distance at the ego's start speed (braking at clear_decel_mps2)",
    )
    clear_decel_mps2: float = param(
        4.5, gt=0.0, unit="m/s^2", help="braking of that stopping distance (SUMO's car decel)"
    )
    inflow: bool = param(True, help="open roads: keep inserting vehicles at the route start")

    def sumo_args(self) -> list[str]:
        """SUMO command-line options this traffic needs."""
        return ["--carfollow.model", self.car_follow_model, "--eager-insert", "true"]


class TrafficGenerator:
    """Places the vehicles of a :class:`TrafficSpec` and, on open roads, keeps them coming."""

    def __init__(self, spec: TrafficSpec, road: Road, route: Route) -> None:
        self.spec = spec
        self.road = road
        self.route = route
        self._n = 0
        self._inflow_acc = 0.0
        self._routes: dict[str, str] = {}
        self._initial: list[str] = []
        self._queued: list[str] = []  # inflow vehicles SUMO has not inserted yet

    def _route_from(self, sim: Sim, edge_pos: int) -> str:
        edges = list(self.route.edges)
        key = edges[edge_pos]
        rid = self._routes.get(key)
        if rid is None:
            if self.route.closed:
                rot = edges[edge_pos:] + edges[:edge_pos]
                seq = rot * LOOP_REPEATS
            else:
                seq = edges[edge_pos:]
            rid = f"opp_route_{edge_pos}"
            sim.add_route(rid, seq)
            self._routes[key] = rid
        return rid

    def clear_ahead_m(self, ego_speed: float) -> float:
        """Route distance ahead of the ego start kept free of opponents [m].

        At least ``clear_zone_m``; more where the ego, at its start speed, needs more to stop
        behind a standing car at ``clear_decel_mps2`` after ``clear_headway_s``: the initial
        vehicles depart at the speed safe behind their leaders, which may be a standstill,
        and a start that no brake can save is no test of a driver.
        """
        spec = self.spec
        v = max(ego_speed, 0.0)
        stop_m = v * spec.clear_headway_s + v * v / (2.0 * spec.clear_decel_mps2)
        return max(spec.clear_zone_m, stop_m)

    def populate(
        self, sim: Sim, rng: np.random.Generator, ego_coord: float, ego_speed: float = 0.0
    ) -> int:
        """Add the initial vehicles (inserted at the next step); returns how many were added.

        No vehicle within ``clear_zone_m`` behind the ego start ``ego_coord`` (route
        coordinate) or within :meth:`clear_ahead_m` ahead of it. Call :meth:`drop_uninserted`
        after that step.
        """
        spec = self.spec
        lc = 1.0 * spec.lc_eagerness
        for vt in spec.vtypes:
            sim.copy_vtype(
                "DEFAULT_VEHTYPE",
                f"opp_{vt.name}",
                length=vt.length,
                width=vt.width,
                maxSpeed=vt.max_speed,
                accel=vt.accel,
                decel=vt.decel,
                minGap=vt.min_gap,
                tau=vt.tau,
                imperfection=vt.sigma,
                speedFactor=spec.speed_factor_mean,
                speedDev=spec.speed_factor_dev,
                lcSpeedGain=lc,
            )
        shares = np.array([v.share for v in spec.vtypes], dtype=float)
        self._p = shares / shares.sum()
        edges = self.route.edges
        lane_counts = [len(self.road.edge_lanes[e]) for e in edges]
        lengths = [self.road.net.getEdge(e).getLength() for e in edges]
        lane_km = sum(n * ln for n, ln in zip(lane_counts, lengths, strict=True)) / 1000.0
        n = spec.count if spec.count is not None else round(spec.density_veh_per_km_lane * lane_km)
        # candidate slots: every (edge, lane) at spacing >= 8 m, sampled without replacement
        ahead_m = self.clear_ahead_m(ego_speed)
        slots = []
        for k, (e, nl, ln) in enumerate(zip(edges, lane_counts, lengths, strict=True)):
            start = self.route.edge_start[e]
            for pos in np.arange(6.0, ln - 6.0, 8.0):
                d = start + pos - ego_coord  # ahead of the ego start positive
                if self.route.closed:  # the shorter way round, ahead or behind
                    d = (d + 0.5 * self.route.length) % self.route.length - 0.5 * self.route.length
                if -spec.clear_zone_m < d < ahead_m:
                    continue
                for lane in range(nl):
                    slots.append((k, lane, float(pos)))
        n = min(n, len(slots))
        chosen = rng.choice(len(slots), size=n, replace=False) if n else np.zeros(0, int)
        self._initial = []
        # front to back: each vehicle departs at the speed safe behind the ones already in
        # (back to front, the one behind would already drive too fast for the one ahead)
        for idx in sorted((int(i) for i in chosen), reverse=True):
            k, lane, pos = slots[idx]
            # SUMO's lane index of the k-th car lane (sidewalks and bike lanes are not slots)
            sumo_lane = self.road.lanes[self.road.edge_lanes[edges[k]][lane]].sumo_index
            self._initial.append(self._add(sim, rng, k, sumo_lane, pos, depart_speed="max"))
        return n

    def drop_uninserted(self, sim: Sim) -> int:
        """Remove the initial vehicles SUMO did not insert at the first step; how many were.

        Left pending they would appear later at their place on the route, beside whatever
        moved there in the meantime.
        """
        pending = set(sim.pending_vehicle_ids())
        dropped = [veh for veh in self._initial if veh in pending]
        for veh in dropped:
            sim.remove_vehicle(veh)
        inserted = len(self._initial) - len(dropped)
        self._initial = []
        return inserted

    def _add(
        self,
        sim: Sim,
        rng: np.random.Generator,
        edge_pos: int,
        lane: int | str,
        pos: float | str,
        depart_speed: float | str,
    ) -> str:
        vt = self.spec.vtypes[int(rng.choice(len(self._p), p=self._p))]
        veh_id = f"opp{self._n}"
        sim.add_vehicle(
            veh_id,
            self._route_from(sim, edge_pos),
            type_id=f"opp_{vt.name}",
            depart_lane=lane,
            depart_pos=pos,
            depart_speed=depart_speed,
        )
        self._n += 1
        return veh_id

    def step(self, sim: Sim, rng: np.random.Generator, dt: float) -> None:
        """Open roads: Poisson-free deterministic inflow keeping the density at the entry.

        While the entry is full the vehicles due wait: at most one per entry lane is queued
        at SUMO and the count due is capped at that, so a saturated entry builds no backlog
        that would pour in later.
        """
        if self.route.closed or not self.spec.inflow or self.spec.count is not None:
            return
        e0 = self.route.edges[0]
        lanes = self.road.edge_lanes[e0]
        v = self.road.lanes[lanes[0]].speed * self.spec.speed_factor_mean
        rate = self.spec.density_veh_per_km_lane / 1000.0 * v * len(lanes)  # [veh/s]
        if self._queued:
            pending = set(sim.pending_vehicle_ids())
            self._queued = [veh for veh in self._queued if veh in pending]
        self._inflow_acc = min(self._inflow_acc + rate * dt, float(len(lanes)))
        while self._inflow_acc >= 1.0 and len(self._queued) < len(lanes):
            self._inflow_acc -= 1.0
            self._queued.append(self._add(sim, rng, 0, "random", "base", depart_speed="max"))
