"""The only module that talks to SUMO (through libsumo, one simulation per process).

It converts SUMO's conventions into ours: SUMO positions are the FRONT BUMPER and angles are
navigational degrees (0 = north, clockwise); here positions are footprint CENTRES and headings
radians counter-clockwise from +x.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import libsumo
import numpy as np

from drl_safety.errors import SumoError
from drl_safety.world.geometry import FloatArray

#: ``Sim.ego_safe_speed`` without a leader [m/s]: above any speed the ego reaches.
NO_LEADER_SAFE_SPEED_MPS = 100.0

EGO_ID = "ego"
EGO_TYPE = "ego_type"
_VARS = (
    libsumo.VAR_POSITION,
    libsumo.VAR_ANGLE,
    libsumo.VAR_SPEED,
    libsumo.VAR_LENGTH,
    libsumo.VAR_WIDTH,
    # for the road-coordinate ``neighbours`` (read for the nearest vehicles only)
    libsumo.VAR_LANE_ID,
    libsumo.VAR_LANEPOSITION,
    libsumo.VAR_LANEPOSITION_LAT,
    libsumo.VAR_SPEED_LAT,
    libsumo.VAR_TYPE,
)
# the numeric variables of _VARS read for every neighbour, in Neighbours' column order
_NUM_VARS = (
    libsumo.VAR_POSITION,
    libsumo.VAR_ANGLE,
    libsumo.VAR_SPEED,
    libsumo.VAR_LENGTH,
    libsumo.VAR_WIDTH,
    libsumo.VAR_LANEPOSITION,
    libsumo.VAR_LANEPOSITION_LAT,
    libsumo.VAR_SPEED_LAT,
)
MATCH_THRESHOLD_M = 8.0  # moveToXY lane-search radius [m]; SUMO's default of 100 m costs more
_active: list[Sim] = []  # libsumo allows one simulation per process


def sumo_binary(name: str = "sumo") -> str:
    """Path of a SUMO binary: $SUMO_HOME/bin first (if set), else the eclipse-sumo package."""
    home = os.environ.get("SUMO_HOME")
    if home and (Path(home) / "bin" / name).exists():
        return str(Path(home) / "bin" / name)
    import sumo  # the eclipse-sumo wheel

    return str(Path(sumo.SUMO_HOME) / "bin" / name)


def sumo_version() -> str:
    """SUMO's version string, e.g. ``"1.28.0"``."""
    return str(libsumo.__version__) if hasattr(libsumo, "__version__") else "unknown"


def nav_to_heading(angle_deg: float) -> float:
    """SUMO navigational degrees (0 north, clockwise) -> heading [rad] CCW from +x."""
    return math.radians(90.0 - angle_deg)


def heading_to_nav(heading: float) -> float:
    """Heading [rad] CCW from +x -> SUMO navigational degrees."""
    return (90.0 - math.degrees(heading)) % 360.0


@dataclass(slots=True)
class Neighbours:
    """Vehicles around the ego (ego excluded), as arrays: centres, headings, sizes, speeds."""

    ids: tuple[str, ...]
    xy: FloatArray  # (M, 2) footprint centres [m]
    heading: FloatArray  # (M,) [rad]
    speed: FloatArray  # (M,) [m/s]
    length: FloatArray  # (M,) [m]
    width: FloatArray  # (M,) [m]
    # SUMO's raw subscription values of each vehicle (same order as ``ids``), read lazily by
    # :meth:`Sim.lane_details` for the few vehicles that need them
    raw: tuple[dict[int, Any], ...] = ()
    # (M, 6): the columns above side by side (centre x, y, heading, speed, length, width)
    packed: FloatArray | None = None
    # (M, 3): SUMO's lane position, lateral lane offset and lateral speed (for lane_details)
    lane_num: FloatArray | None = None


@dataclass(frozen=True, slots=True)
class LaneDetails:
    """SUMO's lane view of some vehicles (from the context subscription), plus their braking."""

    lane_id: tuple[str, ...]  # SUMO lane id (":..." for junction-internal lanes)
    lane_pos: FloatArray  # (K,) FRONT-bumper position along the lane [m] (SUMO's lanePosition)
    lane_lat: FloatArray  # (K,) lateral offset from the lane centre, left positive [m]
    speed_lat: FloatArray  # (K,) lateral speed, left positive [m/s]
    type_id: tuple[str, ...]  # vType id
    decel: FloatArray  # (K,) SUMO ``decel`` [m/s^2]
    emergency_decel: FloatArray  # (K,) SUMO ``emergencyDecel`` [m/s^2]
    num: FloatArray  # (K, 5): lane_pos, lane_lat, speed_lat, decel, emergency_decel


@dataclass(frozen=True, slots=True)
class Collision:
    """One collision SUMO reported in the last step (its collider hit its victim)."""

    collider: str
    victim: str
    collider_type: str
    victim_type: str
    kind: str  # SUMO's collision type, e.g. "collision", "frontal", "junction"


_EMPTY = Neighbours((), np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0))


class Sim:
    """A SUMO simulation with our ego vehicle, started in :meth:`start`, ended in :meth:`close`."""

    def __init__(self, context_range_m: float) -> None:
        """``context_range_m``: radius [m] around the ego within which :meth:`neighbours` sees
        vehicles (the env passes its sensor range)."""
        self.running = False
        self.preempted = False  # another Sim of this process closed this one's simulation
        self.begin_s = 0.0  # simulation time at the start [s]
        self.step_length = 0.1
        self.ego_length = 4.6
        self.context_range_m = float(context_range_m)
        self._vtype_decel: dict[str, tuple[float, float]] = {}  # vType -> (decel, emergency)
        self._decel_override: dict[str, tuple[float, float]] = {}  # vehicle -> set_decel's
        self._ego_speed_set = False  # place_ego_on_lane holds the ego's speed
        self.has_signals = False  # the net has traffic lights (read at start)
        self._signal_links: dict[str, tuple[str, ...]] | None = None

    # ----------------------------------------------------------------------------- lifecycle
    def start(
        self,
        net_file: Path,
        route_files: Sequence[Path] = (),
        *,
        seed: int,
        step_length: float = 0.1,
        extra_args: Sequence[str] = (),
        begin_s: float = 0.0,
    ) -> None:
        """Start SUMO on ``net_file`` at ``begin_s`` (teleporting off, collisions kept and
        reported).

        libsumo allows one simulation per process: a simulation another :class:`Sim` of this
        process still has open is closed first (that Sim is then :attr:`preempted`, and its
        env must be reset before it steps again), as gymnasium's ``check_env`` needs.
        """
        if self.running:
            self.close()
        for other in list(_active):
            other.close()
            other.preempted = True
        self.preempted = False
        args = [
            sumo_binary(),
            "-n",
            str(net_file),
            "--step-length",
            repr(float(step_length)),
            "--seed",
            str(int(seed)),
            "--time-to-teleport",
            "-1",
            "--collision.action",
            "warn",
            "--collision.check-junctions",
            "true",
            "--collision.mingap-factor",
            "0",
            "--no-step-log",
            "true",
            "--no-warnings",
            "true",
            "--duration-log.disable",
            "true",
            "--begin",
            repr(float(begin_s)),
        ]
        if route_files:
            args += ["-r", ",".join(str(p) for p in route_files)]
        args += list(extra_args)
        try:
            libsumo.start(args)
        except Exception as exc:
            raise SumoError(f"SUMO failed to start with {args[1:]}: {exc}") from exc
        _active.append(self)
        self.running = True
        self._vtype_decel.clear()
        self._decel_override.clear()
        self.step_length = float(step_length)
        self.begin_s = float(begin_s)
        self.has_signals = libsumo.trafficlight.getIDCount() > 0
        self._signal_links = None

    def close(self) -> None:
        """End the simulation. Idempotent."""
        if self.running:
            try:
                libsumo.close()
            finally:
                self.running = False
                if self in _active:
                    _active.remove(self)

    @property
    def time_s(self) -> float:
        """Current simulation time [s]."""
        return float(libsumo.simulation.getTime())

    def step(self) -> None:
        """Advance SUMO by one step."""
        try:
            libsumo.simulationStep()
        except libsumo.TraCIException as exc:
            raise SumoError(f"SUMO step failed at t={self.time_s}: {exc}") from exc

    # ----------------------------------------------------------------------------- ego
    def add_ego(
        self,
        edges: Sequence[str],
        *,
        lane: int,
        x: float,
        y: float,
        heading: float,
        speed: float,
        length: float,
        width: float,
        sumo_driven: bool = False,
    ) -> None:
        """Insert the ego at a centre pose; SUMO sees it from the next step on.

        With ``sumo_driven`` SUMO's own car-following and lane-change models drive it along
        ``edges``; otherwise speed and lane-change modes are off and :meth:`place_ego` moves it.
        """
        libsumo.route.add("ego_route", list(edges))
        libsumo.vehicletype.copy("DEFAULT_VEHTYPE", EGO_TYPE)
        libsumo.vehicletype.setLength(EGO_TYPE, length)
        libsumo.vehicletype.setWidth(EGO_TYPE, width)
        libsumo.vehicletype.setColor(EGO_TYPE, (30, 90, 255, 255))
        try:
            libsumo.vehicle.add(
                EGO_ID,
                "ego_route",
                typeID=EGO_TYPE,
                departLane=str(lane),
                departPos="base",
                departSpeed=f"{max(speed, 0.0):.6f}",
            )
        except libsumo.TraCIException as exc:
            raise SumoError(
                f"SUMO refused the ego on lane {lane} of edge {edges[0]!r}: {exc}"
            ) from exc
        self.ego_length = length
        self._ego_speed_set = False
        if sumo_driven:
            # SUMO draws each car's speed factor from its vType (DEFAULT_VEHTYPE: mean 1, dev
            # 0.1), so SUMO's driver would cruise at 0.8-1.2 of the limit by chance; it drives
            # at the limit, as the learned driver is asked to (README, "SUMO's driver"). Set on
            # the car, not the type: a type without deviation makes SUMO refuse any departure
            # above the limit (the training starts and some scenarios do).
            libsumo.vehicle.setSpeedFactor(EGO_ID, 1.0)
        else:
            libsumo.vehicle.setSpeedMode(EGO_ID, 0)
            libsumo.vehicle.setLaneChangeMode(EGO_ID, 0)
        self.place_ego(x, y, heading)
        libsumo.vehicle.subscribeContext(
            EGO_ID, libsumo.CMD_GET_VEHICLE_VARIABLE, self.context_range_m, list(_VARS)
        )

    def place_ego(self, x: float, y: float, heading: float) -> None:
        """Put the ego's footprint centre at ``(x, y)`` with ``heading``; applied at the next step.

        Free placement (``moveToXY``, keepRoute=2: mapped to the nearest lane with its lateral
        offset; keepRoute=1 costs ~30x on long looping routes). SUMO derives the ego's speed
        from the distance moved in the step (unless :meth:`place_ego_on_lane` set one).
        """
        half = 0.5 * self.ego_length
        fx = x + half * math.cos(heading)
        fy = y + half * math.sin(heading)
        angle = heading_to_nav(heading)
        try:
            # a small match radius makes SUMO's lane search several times cheaper
            libsumo.vehicle.moveToXY(
                EGO_ID, "", -1, fx, fy, angle, keepRoute=2, matchThreshold=MATCH_THRESHOLD_M
            )
        except libsumo.TraCIException:
            libsumo.vehicle.moveToXY(EGO_ID, "", -1, fx, fy, angle, keepRoute=2)

    def keep_ego_route(self, edges: Sequence[str]) -> bool:
        """Give the ego back the route ``edges`` (from its current edge on) where a free
        placement (``moveToXY`` keepRoute=2) replaced it: SUMO maps the ego to the nearest
        lane and routes it from there, by its current edge alone or, from an edge off the route
        (a junction's corner, seen on the town), by that edge and the best one on to where the
        ego is, and lets it arrive, i.e. drops it, at that route's end. True once the ego is
        on a normal edge of ``edges`` with SUMO's remaining route ``edges``' remainder from
        there (set here if it was not); False on an internal lane, off ``edges``, or where SUMO
        refused the route (the caller checks again after the next step)."""
        road = libsumo.vehicle.getRoadID(EGO_ID)
        if not road or road.startswith(":"):
            return False
        index = libsumo.vehicle.getRouteIndex(EGO_ID)
        current = list(libsumo.vehicle.getRoute(EGO_ID)[index:])
        if road not in edges:
            # Off the route (a controller that turned the wrong way): SUMO's route ends with
            # this edge, so aim it back at the route's last edge (where one leads there).
            if len(current) <= 1:
                with contextlib.suppress(libsumo.TraCIException):
                    libsumo.vehicle.changeTarget(EGO_ID, edges[-1])
            return False
        rest = list(edges[list(edges).index(road) :])
        if current == rest[: len(current)] and (len(current) > 1 or len(rest) == 1):
            return True  # SUMO still follows the route (a loop's later lap: its own remainder)
        try:
            libsumo.vehicle.setRoute(EGO_ID, rest)
        except libsumo.TraCIException:
            # SUMO refuses where its idea of the current edge is not the route's (seen once
            # on bologna/acosta: "current edge '58[1]' not found in new route"); the ego keeps
            # its route, the next check retries.
            return False
        return True

    def place_ego_on_lane(self, lane_id: str, front_pos: float, speed: float) -> bool:
        """Put the ego on lane ``lane_id`` (its centre) with its front bumper at ``front_pos``
        [m, SUMO lane position] at the END of the next step, moving at ``speed`` [m/s].

        ``moveTo`` inserts the ego at once, ``speed * step_length`` behind ``front_pos``, and
        ``setSpeed`` (speed mode 0: applied exactly) carries it there in the step, so SUMO's
        traffic plans the step with the ego on that lane, at its position and speed at the
        step's start: it is a leader for the cars behind it on the lane and a neighbour for
        lane changers. False (nothing changed) where the start lies before the lane's start or
        the lane is not on the ego's SUMO route; the caller then uses :meth:`place_ego`.
        """
        start = front_pos - speed * self.step_length
        if start < 0.0:
            return False
        v = libsumo.vehicle
        try:
            v.moveTo(EGO_ID, lane_id, start)
        except libsumo.TraCIException:
            return False
        v.setSpeed(EGO_ID, speed)
        self._ego_speed_set = True
        return True

    def release_ego_speed(self) -> None:
        """Undo :meth:`place_ego_on_lane`'s speed, so ``moveToXY`` derives it again."""
        if self._ego_speed_set:
            libsumo.vehicle.setSpeed(EGO_ID, -1.0)
            self._ego_speed_set = False

    def neighbours(self) -> tuple[Neighbours, tuple[float, float, float, float] | None]:
        """Vehicles within the context range of the ego, and the ego's own SUMO pose.

        One context subscription, read once per step. The ego pose is
        ``(x, y, heading, speed)`` of its centre, or None if the ego is not in SUMO.
        """
        res: dict[str, dict[int, Any]] = libsumo.vehicle.getContextSubscriptionResults(EGO_ID)
        ego = None
        if not res:
            return _EMPTY, ego
        ego_vars = res.pop(EGO_ID, None)
        if ego_vars is not None:
            ex, ey = ego_vars[libsumo.VAR_POSITION]
            h = nav_to_heading(ego_vars[libsumo.VAR_ANGLE])
            half = 0.5 * ego_vars[libsumo.VAR_LENGTH]
            ego = (
                ex - half * math.cos(h),
                ey - half * math.sin(h),
                h,
                float(ego_vars[libsumo.VAR_SPEED]),
            )
        if not res:
            return _EMPTY, ego
        ids = tuple(res)
        pos, ang, spd, lng, wid, lpos, llat, slat = _NUM_VARS
        # columns 6-8 (lane position, lateral offset, lateral speed) for lane_details
        arr = np.array(
            [
                (*v[pos], v[ang], v[spd], v[lng], v[wid], v[lpos], v[llat], v[slat])
                for v in res.values()
            ],
            dtype=float,
        )
        # packed in place: columns centre x, centre y, heading, speed, length, width
        heading = np.radians(90.0 - arr[:, 2])
        half = 0.5 * arr[:, 4]
        arr[:, 0] -= half * np.cos(heading)
        arr[:, 1] -= half * np.sin(heading)
        arr[:, 2] = heading
        return (
            Neighbours(
                ids,
                arr[:, :2],
                arr[:, 2],
                arr[:, 3],
                arr[:, 4],
                arr[:, 5],
                tuple(res.values()),
                arr[:, :6],
                arr[:, 6:],
            ),
            ego,
        )

    def lane_details(self, nb: Neighbours, idx: Sequence[int]) -> LaneDetails:
        """SUMO's lane id, lane position, lateral offset and lateral speed of the vehicles
        ``idx`` of ``nb`` (from the same subscription), and their ``decel``/``emergencyDecel``
        (read once per vType and cached; :meth:`set_decel` overrides per vehicle)."""
        raw = nb.raw
        lid, lpos, llat, slat, vtp = (
            libsumo.VAR_LANE_ID,
            libsumo.VAR_LANEPOSITION,
            libsumo.VAR_LANEPOSITION_LAT,
            libsumo.VAR_SPEED_LAT,
            libsumo.VAR_TYPE,
        )
        if not idx:
            e = np.zeros(0)
            return LaneDetails((), e, e, e, (), e, e, np.zeros((0, 5)))
        whole = idx == range(len(raw))  # every vehicle, in order: no gathering
        rows = raw if whole else [raw[i] for i in idx]
        types = tuple([v[vtp] for v in rows])
        cache = self._vtype_decel
        dd = [cache[t] if t in cache else self._read_vtype_decel(t) for t in types]
        if self._decel_override:
            over = self._decel_override
            dd = [over.get(nb.ids[i], d) for i, d in zip(idx, dd, strict=True)]
        num = np.empty((len(idx), 5))
        if nb.lane_num is not None:
            num[:, :3] = nb.lane_num if whole else nb.lane_num[idx]
        else:
            num[:, :3] = [(v[lpos], v[llat], v[slat]) for v in rows]
        num[:, 3:] = dd
        return LaneDetails(
            lane_id=tuple([v[lid] for v in rows]),
            lane_pos=num[:, 0],
            lane_lat=num[:, 1],
            speed_lat=num[:, 2],
            type_id=types,
            decel=num[:, 3],
            emergency_decel=num[:, 4],
            num=num,
        )

    def ego_safe_speed(self, speed: float, look_ahead_m: float) -> float:
        """SUMO's own safe speed for the ego at ``speed`` [m/s] behind its leader [m/s].

        The leader is SUMO's (``vehicle.getLeader`` within ``look_ahead_m``, on the ego's lane
        and its continuation); the speed is what SUMO's car-following model would allow
        (``vehicle.getFollowSpeed`` with the leader's speed and ``decel``).
        :data:`NO_LEADER_SAFE_SPEED_MPS` without a leader or with the ego not in SUMO.
        """
        try:
            leader = libsumo.vehicle.getLeader(EGO_ID, look_ahead_m)
        except libsumo.TraCIException:
            return NO_LEADER_SAFE_SPEED_MPS
        if not leader or not leader[0]:  # None, or ("", -1): no leader
            return NO_LEADER_SAFE_SPEED_MPS
        leader_id, gap = leader
        v_leader = libsumo.vehicle.getSpeed(leader_id)
        decel = libsumo.vehicle.getDecel(leader_id)
        return float(libsumo.vehicle.getFollowSpeed(EGO_ID, speed, gap, v_leader, decel, leader_id))

    # ----------------------------------------------------------------------------- signals
    def ego_next_signals(self) -> tuple[tuple[str, int, float, str], ...]:
        """SUMO's next traffic lights on the ego's route, nearest first: ``(tls id, link index,
        distance [m] from the front bumper to the stop line, link state char)``.

        One ``vehicle.getNextTLS`` call, and none at all on a net without traffic lights (so
        such nets cost nothing and behave exactly as before); empty with the ego not in SUMO.
        """
        if not self.has_signals:
            return ()
        try:
            return tuple(libsumo.vehicle.getNextTLS(EGO_ID))
        except libsumo.TraCIException:
            return ()

    def signal_states(self) -> dict[str, str]:
        """Every traffic light's current link states (``getRedYellowGreenState``), by id."""
        if not self.has_signals:
            return {}
        tls = libsumo.trafficlight
        return {t: str(tls.getRedYellowGreenState(t)) for t in tls.getIDList()}

    def signal_links(self) -> dict[str, tuple[str, ...]]:
        """Each traffic light's incoming lane per link index (the stop line is its end); read
        once per simulation."""
        if not self.has_signals:
            return {}
        if self._signal_links is None:
            tls = libsumo.trafficlight
            self._signal_links = {
                t: tuple(links[0][0] if links else "" for links in tls.getControlledLinks(t))
                for t in tls.getIDList()
            }
        return self._signal_links

    def _read_vtype_decel(self, type_id: str) -> tuple[float, float]:
        """``decel`` and ``emergencyDecel`` of a vType, read from SUMO once and cached."""
        vt = libsumo.vehicletype
        dd = (float(vt.getDecel(type_id)), float(vt.getEmergencyDecel(type_id)))
        self._vtype_decel[type_id] = dd
        return dd

    def ego_collided(self) -> bool:
        """Whether SUMO reported the ego in a collision during the last step."""
        sim = libsumo.simulation
        return sim.getCollidingVehiclesNumber() > 0 and EGO_ID in sim.getCollidingVehiclesIDList()

    def colliding_ids(self) -> tuple[str, ...]:
        """Vehicles SUMO reported in a collision during the last step."""
        return tuple(libsumo.simulation.getCollidingVehiclesIDList())

    def collisions(self) -> tuple[Collision, ...]:
        """The collisions SUMO reported in the last step (collider, victim and their types)."""
        return tuple(
            Collision(
                str(c.collider), str(c.victim), str(c.colliderType), str(c.victimType), str(c.type)
            )
            for c in libsumo.simulation.getCollisions()
        )

    def vehicle_type(self, veh_id: str) -> str:
        """The vType id of a vehicle."""
        return str(libsumo.vehicle.getTypeID(veh_id))

    # ----------------------------------------------------------------------------- traffic
    def add_route(self, route_id: str, edges: Sequence[str]) -> None:
        """Define a route (edge list)."""
        libsumo.route.add(route_id, list(edges))

    def add_vehicle(
        self,
        veh_id: str,
        route_id: str,
        *,
        type_id: str = "DEFAULT_VEHTYPE",
        depart_lane: int | str = "best",
        depart_pos: float | str = "base",
        depart_speed: float | str = "max",
    ) -> None:
        """Add a vehicle; SUMO inserts it at the next step (or later if its place is taken)."""
        libsumo.vehicle.add(
            veh_id,
            route_id,
            typeID=type_id,
            departLane=str(depart_lane),
            departPos=str(depart_pos),
            departSpeed=str(depart_speed),
        )

    def copy_vtype(self, src: str, dst: str, **params: float | str) -> None:
        """Create vehicle type ``dst`` from ``src`` and set SUMO vType attributes on it.

        Known params: maxSpeed, accel, decel, emergencyDecel, length, width, minGap, tau,
        speedFactor, speedDev, imperfection (sigma); names starting with ``lc`` are lane-change
        model parameters (e.g. lcSpeedGain).
        """
        vt = libsumo.vehicletype
        vt.copy(src, dst)
        setters = {
            "maxSpeed": vt.setMaxSpeed,
            "accel": vt.setAccel,
            "decel": vt.setDecel,
            "emergencyDecel": vt.setEmergencyDecel,
            "length": vt.setLength,
            "width": vt.setWidth,
            "minGap": vt.setMinGap,
            "tau": vt.setTau,
            "speedFactor": vt.setSpeedFactor,
            "speedDev": vt.setSpeedDeviation,
            "imperfection": vt.setImperfection,
        }
        self._vtype_decel.pop(dst, None)
        for key, value in params.items():
            if key in setters:
                setters[key](dst, float(value))
            elif key.startswith("lc"):
                vt.setParameter(dst, f"laneChangeModel.{key}", str(value))
            elif key == "color":
                continue
            else:
                raise SumoError(f"unknown vehicle type parameter {key!r} for type {dst!r}")

    def set_speed(self, veh_id: str, speed: float) -> None:
        """Hold a vehicle at ``speed`` [m/s]; -1 hands control back to SUMO."""
        libsumo.vehicle.setSpeed(veh_id, speed)

    def slow_down(self, veh_id: str, speed: float, duration_s: float) -> None:
        """Change speed linearly to ``speed`` [m/s] over ``duration_s`` [s]."""
        libsumo.vehicle.slowDown(veh_id, speed, duration_s)

    def set_ego_accel(self, accel: float) -> None:
        """Set the SUMO-driven ego's maximum acceleration [m/s^2] for its next steps (floored
        at 0: SUMO takes no negative value; where drag exceeds the drive the car only coasts)."""
        libsumo.vehicle.setAccel(EGO_ID, max(accel, 0.0))

    def set_decel(self, veh_id: str, decel: float) -> None:
        """Set a vehicle's maximum comfortable deceleration [m/s^2]."""
        libsumo.vehicle.setDecel(veh_id, decel)
        libsumo.vehicle.setEmergencyDecel(veh_id, max(decel, 9.0))
        self._decel_override[veh_id] = (float(decel), float(max(decel, 9.0)))

    def set_max_speed(self, veh_id: str, speed: float) -> None:
        """Set a vehicle's maximum speed [m/s]."""
        libsumo.vehicle.setMaxSpeed(veh_id, speed)

    def change_lane(self, veh_id: str, lane_index: int, duration_s: float) -> None:
        """Ask a vehicle to change to ``lane_index`` and stay there for ``duration_s`` [s]."""
        libsumo.vehicle.changeLane(veh_id, lane_index, duration_s)

    def set_lane_change_mode(self, veh_id: str, mode: int) -> None:
        """SUMO lane-change mode bitset (0 = no autonomous lane changes)."""
        libsumo.vehicle.setLaneChangeMode(veh_id, mode)

    def set_speed_mode(self, veh_id: str, mode: int) -> None:
        """SUMO speed mode bitset (31 = all checks, the default; 0 = none: it may collide)."""
        libsumo.vehicle.setSpeedMode(veh_id, mode)

    def vehicle_ids(self) -> tuple[str, ...]:
        """Ids of all vehicles in the simulation (the ego included)."""
        return tuple(libsumo.vehicle.getIDList())

    def pending_vehicle_ids(self) -> tuple[str, ...]:
        """Ids of the vehicles added but not yet inserted (their place was taken)."""
        return tuple(libsumo.simulation.getPendingVehicles())

    def remove_vehicle(self, veh_id: str) -> None:
        """Remove a vehicle, inserted or still pending."""
        libsumo.vehicle.remove(veh_id)

    def has_vehicle(self, veh_id: str) -> bool:
        """Whether ``veh_id`` is currently in the simulation."""
        return veh_id in libsumo.vehicle.getIDList()

    def vehicle_pose(self, veh_id: str) -> tuple[float, float, float, float]:
        """Centre ``(x, y)`` [m], heading [rad], speed [m/s] of a vehicle."""
        fx, fy = libsumo.vehicle.getPosition(veh_id)
        h = nav_to_heading(libsumo.vehicle.getAngle(veh_id))
        half = 0.5 * libsumo.vehicle.getLength(veh_id)
        return fx - half * math.cos(h), fy - half * math.sin(h), h, libsumo.vehicle.getSpeed(veh_id)

    def vehicle_lane(self, veh_id: str) -> tuple[str, int, float]:
        """Edge id, lane index and lane position [m, front bumper] of a vehicle."""
        v = libsumo.vehicle
        return v.getRoadID(veh_id), v.getLaneIndex(veh_id), v.getLanePosition(veh_id)
