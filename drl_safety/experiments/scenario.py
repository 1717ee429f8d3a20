"""Scenarios: one TOML file each (``scenarios/*.toml``), loaded into a validated frozen Scenario.

Everything is checked on load, before any simulation starts: unknown keys at any depth, wrong
types, NaN/inf, out-of-range values, weights not summing to 1, missing network or route files,
unknown or unconnected edges in ``ego_route`` and in event routes. Every error is a
:class:`~drl_safety.errors.ConfigError` naming the file, the key path and the value.

Each table is built with :meth:`drl_safety.config.Config.from_dict` of the dataclass it becomes
(:class:`ScenarioFile` for the top level, :class:`EgoConfig`, ``TrafficSpec``/``VType``,
the event classes, :class:`ControllerConfig`), so each value's type and bounds are declared once,
on its field; this module adds only what needs the network or several tables (edges, lane
counts, the start position against the route length, shares summing to 1).

Schema (units in the key names; ``scenarios/*.toml`` are worked examples)::

    name = "highway_dense"            # required, unique in a batch
    description = "..."               # optional
    net = "highway"                   # required: builtin network name or path to a .net.xml
    routes = "extra.rou.xml"          # optional: a SUMO route file
    begin_s = 57600.0                 # optional simulation start [s]; none: the earliest
                                      # departure in routes, else 0
    duration_s = 60.0                 # required: episode length [s] (time limit)
    step_length_s = 0.1               # optional [s]
    lane_change_duration_s = 3.0      # optional [s]: SUMO's lane changes take this long
                                      # (--lanechange.duration; default 3, as drivers' take);
                                      # 0: in one step (SUMO's own default)
    ego_route = ["h0", "h1", "h2"]    # optional edge ids; a route whose last edge leads to its
                                      # first is a loop that repeats
    seeds = 20                        # optional: a count (seeds 0..N-1) or a list of ints
    ranges_as = "stress_cut_in_left"  # optional: draw the ranges as that scenario does (a
                                      # variant that sees the same situations, seed by seed)

    [ego]                             # optional
    lane = 1                          # SUMO lane index, 0 = rightmost (sidewalks counted);
                                      # none: the rightmost lane a passenger car may use
    speed_mps = 20.0                  # start speed [m/s]
    start_pos_m = 50.0                # route coordinate of the ego's rear bumper [m]
    lateral_offset_m = 0.0            # start offset from the lane centre, left positive [m]
    random_start = false              # let the env draw the start (no events relative to ego)

    [traffic]                         # optional: generated traffic (drl_safety.world.traffic)
    density_veh_per_km_lane = 20.0
    speed_factor_mean = 1.0
    speed_factor_dev = 0.1
    lc_eagerness = 1.0                # scales SUMO's lcSpeedGain
    car_follow_model = "Krauss"
    count = 10                        # optional exact vehicle count, overrides the density
    [traffic.vtypes.car]              # vehicle mix: name -> SUMO vType attributes
    share = 0.8                       # shares must sum to 1
    length = 4.6                      # [m]; also width, max_speed, accel, decel, min_gap,
                                      # tau, sigma (drl_safety.world.traffic.VType)

    [[events]]                        # optional, any number (drl_safety.world.events)
    type = "braking_leader"           # braking_leader | cut_in | slow_vehicle | ramp_flow
    gap_m = 30.0                      # ... the event's own parameters

    [controller]                      # optional: blend weights (eqs 11-13) and gains
    alpha = 0.4
    beta = 0.3
    gamma = 0.3
    [controller.apf]                  # drl_safety.controllers.config.ApfConfig fields
    [controller.tracking]             # TrackingConfig fields
    [controller.adaptive]             # AdaptiveBlendConfig fields
    [controller.shield]               # ShieldConfig fields (the X+shield controllers)

    [vehicle]                         # optional: the ego car (drl_safety.world.vehicle.
    max_wheel_angle = 0.61            # VehicleParams fields; default: the TORCS-like car),
                                      # for the env and for every controller's model of it

Paths (``net`` when it is not a builtin name, ``routes``) resolve relative to the scenario
file, never the working directory. A ``net`` value counts as a path when it ends in ``.xml``
or contains a ``/``; otherwise it must be one of
:data:`drl_safety.world.road_networks.BUILTIN_NETS`.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import sumolib.net

from drl_safety.config import Config, param
from drl_safety.controllers.config import (
    AdaptiveBlendConfig,
    ApfConfig,
    BlendConfig,
    TrackingConfig,
)
from drl_safety.controllers.shield import ShieldConfig
from drl_safety.errors import ConfigError, DrlSafetyError
from drl_safety.experiments import ranges as rg
from drl_safety.world import events as ev
from drl_safety.world.road import EGO_VCLASS, load_road
from drl_safety.world.road_networks import BUILTIN_NETS, resolve_net
from drl_safety.world.traffic import TrafficSpec, VType
from drl_safety.world.vehicle import VehicleParams

#: Default number of seeds of a scenario (seeds 0..N-1).
DEFAULT_SEED_COUNT = 20

#: Largest accepted episode length [s] and seed count.
MAX_DURATION_S = 3600.0
MAX_SEED_COUNT = 100_000

#: Tolerance on the vehicle-type shares summing to 1.
SHARE_SUM_TOL = 1e-6

#: Keys of the ``[controller]`` table: the blend weights, then the gains' sub-tables.
_WEIGHT_KEYS = ("alpha", "beta", "gamma")
_CONTROLLER_KEYS = (*_WEIGHT_KEYS, "apf", "tracking", "adaptive", "shield")


@dataclass(frozen=True)
class EgoConfig(Config):
    """Start of the ego car (the ``[ego]`` table)."""

    lane: int | None = param(
        None,
        ge=0,
        help="SUMO's lane index on the first route edge (0 = rightmost, sidewalks counted); "
        "none: the rightmost lane that allows a passenger car",
    )
    speed_mps: float = param(0.0, ge=0.0, le=70.0, unit="m/s", help="start speed")
    start_pos_m: float = param(
        0.0,
        ge=0.0,
        unit="m",
        help="route coordinate of the ego's rear bumper (distance along the ego route from the"
        " start of its first edge, junctions included)",
    )
    lateral_offset_m: float = param(
        0.0, ge=-5.0, le=5.0, unit="m", help="start offset from the lane centre, left positive"
    )
    random_start: bool = param(False, help="the env draws the start itself")


@dataclass(frozen=True)
class ControllerConfig(Config):
    """Controller settings of a scenario: blend weights and the safety controllers' gains.

    In TOML the weights are the ``[controller]`` table's own keys (alpha, beta, gamma), the gains
    its sub-tables ``[controller.apf]``, ``[controller.tracking]``, ``[controller.adaptive]``,
    ``[controller.shield]``.
    """

    blend: BlendConfig = param(default_factory=BlendConfig, help="weights (eqs 11-13)")
    apf: ApfConfig = param(default_factory=ApfConfig, help="APF gains (eqs 16-19)")
    tracking: TrackingConfig = param(default_factory=TrackingConfig, help="eq 20 gains")
    adaptive: AdaptiveBlendConfig = param(
        default_factory=AdaptiveBlendConfig, help="risk-adaptive schedule"
    )
    shield: ShieldConfig = param(
        default_factory=ShieldConfig, help="the safety layer of the X+shield controllers"
    )


@dataclass(frozen=True)
class ScenarioFile(Config):
    """The top level of a scenario TOML file, as written (files not yet resolved, sub-tables
    that need the network not yet built): see the module docstring for the schema."""

    name: str = param(help="unique in a batch; a file-name-safe string")
    net: str = param(help="builtin network name or path to a .net.xml")
    duration_s: float = param(gt=0.0, le=MAX_DURATION_S, unit="s", help="episode length")
    description: str = param("", help="free text")
    routes: str = param("", help="a SUMO route file (scenario-relative path)")
    begin_s: float | None = param(
        None, ge=0.0, unit="s", help="simulation start; none: the routes' earliest departure"
    )
    step_length_s: float = param(0.1, gt=0.0, le=1.0, unit="s", help="simulation step")
    lane_change_duration_s: float = param(
        3.0,
        ge=0.0,
        le=10.0,
        unit="s",
        help="SUMO's vehicles change lanes over this time (--lanechange.duration, its simple "
        "continuous model; 3 s by default, as drivers' changes take, 4.6 s on average in Toledo "
        "and Zohar 2007); 0: in one step, SUMO's own default",
    )
    ego_route: tuple[str, ...] | None = param(None, help="edge ids; none: the env's default")
    seeds: int | tuple[int, ...] = param(
        DEFAULT_SEED_COUNT, help="a count N (seeds 0..N-1) or a list of distinct ints >= 0"
    )
    ranges_as: str = param(
        "",
        help="draw the ranges under this scenario name instead of its own: a variant (other "
        "world settings, same ranges in the same order) then sees the same situations, seed by "
        "seed, for a paired comparison",
    )
    ego: EgoConfig = param(default_factory=EgoConfig, help="[ego] table")
    traffic: Mapping[str, Any] | None = param(None, help="[traffic] table (TrafficSpec)")
    events: list[Mapping[str, Any]] = param(default_factory=list, help="[[events]]")
    controller: Mapping[str, Any] = param(default_factory=dict, help="[controller] table")
    vehicle: VehicleParams = param(
        default_factory=VehicleParams, help="[vehicle] table: the ego car (VehicleParams)"
    )

    def check(self) -> None:
        """The name, one step at least, and the seeds."""
        name = self.name
        if not name or any(c in name for c in '/\\:*?"<>|') or name != name.strip():
            raise self.fail("name", "must be a non-empty file-name-safe string")
        if self.duration_s < self.step_length_s:
            raise self.fail("duration_s", f"shorter than one step ({self.step_length_s} s)")
        if isinstance(self.seeds, int):
            if not 1 <= self.seeds <= MAX_SEED_COUNT:
                raise self.fail("seeds", f"must be in [1, {MAX_SEED_COUNT}]")
            return
        for i, seed in enumerate(self.seeds):
            if seed < 0:
                raise self.fail(f"seeds[{i}]", "must be >= 0", seed)
        if len(set(self.seeds)) != len(self.seeds):
            raise self.fail("seeds", "seeds must be distinct", list(self.seeds))

    @property
    def draw_name(self) -> str:
        """The scenario name the ranges are drawn under (``ranges_as``, else ``name``)."""
        return self.ranges_as or self.name

    @property
    def seed_list(self) -> tuple[int, ...]:
        """The seeds: 0..N-1 for a count N, else the list given."""
        return tuple(range(self.seeds)) if isinstance(self.seeds, int) else self.seeds


@dataclass(frozen=True)
class EventSpec:
    """A validated event: its ``type`` and constructor arguments (see drl_safety.world.events)."""

    type: str
    params: Mapping[str, Any]

    def build(self) -> ev.Event:
        """A fresh event object (events keep per-episode state, so each env gets its own)."""
        event: ev.Event = ev.EVENT_TYPES[self.type](**self.params)
        return event


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (see the module docstring for the TOML schema).

    source: the TOML file. net_file / route_file: absolute paths. duration_s, step_length_s:
    episode length and simulation step [s]. ego_route: edge ids or None (the env's default).
    placement: where the ego starts along its route, or None without a fixed ego route.
    """

    name: str
    source: Path
    description: str
    net_file: Path
    route_file: Path | None
    duration_s: float
    step_length_s: float
    ego_route: tuple[str, ...] | None
    ego: EgoConfig
    traffic: TrafficSpec | None
    events: tuple[EventSpec, ...]
    controller: ControllerConfig
    seeds: tuple[int, ...]
    placement: ev.EgoPlacement | None
    ranges: tuple[rg.ValueRange, ...] = ()
    document: Mapping[str, Any] | None = None
    begin_s: float | None = None  # simulation start [s]; None: the env's default
    lane_change_duration_s: float = 3.0  # SUMO's --lanechange.duration [s]; 0: one step
    ranges_as: str = ""  # the name the ranges are drawn under; "": ``name``
    vehicle: VehicleParams = dataclasses.field(default_factory=VehicleParams)  # the ego car

    @property
    def draw_name(self) -> str:
        """The scenario name the ranges are drawn under (``ranges_as``, else ``name``)."""
        return self.ranges_as or self.name

    def for_seed(self, seed: int) -> Scenario:
        """The scenario of episode ``seed``: itself without ranges, else with every range
        drawn for that seed (:mod:`drl_safety.experiments.ranges`; validated on load)."""
        if not self.ranges or self.document is None:
            return self
        doc = rg.substitute(self.document, self.ranges, rg.draw(self.ranges, seed, self.draw_name))
        return _parse_concrete(doc, self.source)

    @property
    def max_steps(self) -> int:
        """Number of steps of the time limit: duration_s / step_length_s, rounded."""
        return max(1, round(self.duration_s / self.step_length_s))

    def make_events(self) -> list[ev.Event]:
        """Fresh event objects for one env."""
        return [spec.build() for spec in self.events]


@functools.lru_cache(maxsize=16)
def _read_net(path: str, mtime_ns: int) -> sumolib.net.Net:
    """Read a SUMO network (cached per file version; ``mtime_ns`` keys the cache)."""
    del mtime_ns
    return sumolib.net.readNet(path)


def read_net(path: Path) -> sumolib.net.Net:
    """The sumolib network of ``path`` (cached until the file changes)."""
    return _read_net(str(path), path.stat().st_mtime_ns)


def _resolve_file(source: str, key: str, value: str, base: Path) -> Path:
    """``value`` resolved against the scenario folder ``base``; it must be an existing file."""
    path = (base / value).resolve()
    if not path.is_file():
        raise ConfigError(
            source, key, value, f"file not found: {path} (paths are relative to {base})"
        )
    return path


def _resolve_net(source: str, value: str, base: Path) -> Path:
    """The network file named by the ``net`` key (builtin name or scenario-relative path)."""
    looks_like_path = value.endswith(".xml") or "/" in value or os.sep in value
    if not looks_like_path and value not in BUILTIN_NETS:
        raise ConfigError(
            source,
            "net",
            value,
            f"not a builtin network ({', '.join(BUILTIN_NETS)}) nor a .xml path",
        )
    candidate = value if not looks_like_path else str(_resolve_file(source, "net", value, base))
    try:
        return resolve_net(candidate)
    except DrlSafetyError as err:
        raise ConfigError(source, "net", value, str(err)) from None


def _check_route(source: str, key: str, net: sumolib.net.Net, edges: Sequence[str]) -> None:
    """Check that the edges exist (normal edges) and each leads to the next."""
    for i, edge_id in enumerate(edges):
        if not net.hasEdge(edge_id) or net.getEdge(edge_id).getFunction() == "internal":
            names = sorted(e.getID() for e in net.getEdges())
            listed = ", ".join(names[:12]) + (", ..." if len(names) > 12 else "")
            raise ConfigError(
                source, f"{key}[{i}]", edge_id, f"no such edge in the network (edges: {listed})"
            )
        if i > 0 and net.getEdge(edge_id) not in net.getEdge(edges[i - 1]).getOutgoing():
            raise ConfigError(
                source,
                f"{key}[{i}]",
                edge_id,
                f"not reachable from the previous edge {edges[i - 1]!r}",
            )


def _placement(
    source: str, net_file: Path, route: tuple[str, ...], ego: EgoConfig, ego_length: float
) -> ev.EgoPlacement:
    """The ego's start on its route, in the env's route coordinates (drl_safety.world.road)."""
    road = load_road(net_file)
    try:
        r = road.make_route(route)
    except DrlSafetyError as err:
        raise ConfigError(source, "ego_route", list(route), str(err)) from None
    limit = r.length if r.closed else r.length - ego_length
    if ego.start_pos_m >= limit:
        raise ConfigError(
            source,
            "ego.start_pos_m",
            ego.start_pos_m,
            f"the ego route is {r.length:.1f} m long; the ego must start before {limit:.1f} m",
        )
    return ev.EgoPlacement(
        route=route,
        lanes=tuple(len(road.edge_lanes[e]) for e in route),
        edge_starts_m=tuple(r.edge_start[e] for e in route),
        edge_lengths_m=tuple(float(road.net.getEdge(e).getLength()) for e in route),
        route_length_m=r.length,
        loop=r.closed,
        lane=0 if ego.lane is None else ego.lane,
        start_pos_m=ego.start_pos_m,
        ego_length_m=ego_length,
    )


def _check_ego(
    source: str, ego: EgoConfig, net: sumolib.net.Net, route: tuple[str, ...] | None
) -> EgoConfig:
    """The ``[ego]`` start checked against the first route edge (when there is a route): the
    lane exists and allows the ego (a passenger car); without a lane, the rightmost that does.
    Returns the start with its lane resolved (unchanged without a route)."""
    if route is None:
        return ego
    edge = net.getEdge(route[0])
    lanes = edge.getLanes()
    ok = [ln.getIndex() for ln in lanes if ln.allows(EGO_VCLASS)]
    if ego.lane is not None and ego.lane >= len(lanes):
        raise ConfigError(source, "ego.lane", ego.lane, f"edge {route[0]!r} has {len(lanes)} lanes")
    if ego.lane is not None and ego.lane not in ok:
        lane = lanes[ego.lane]
        raise ConfigError(
            source,
            "ego.lane",
            ego.lane,
            f"lane {lane.getID()!r} of edge {route[0]!r} allows only "
            f"{sorted(lane.getPermissions())}, not the ego's {EGO_VCLASS!r}; lanes that do: {ok}",
        )
    if not ok:
        raise ConfigError(
            source, "ego_route", list(route), f"edge {route[0]!r} has no lane for {EGO_VCLASS!r}"
        )
    index = ok[0] if ego.lane is None else ego.lane
    half_width = 0.5 * edge.getLane(index).getWidth()
    if abs(ego.lateral_offset_m) > half_width:
        raise ConfigError(
            source,
            "ego.lateral_offset_m",
            ego.lateral_offset_m,
            f"must be within the start lane's half width ({half_width:.2f} m)",
        )
    return dataclasses.replace(ego, lane=index)


def _vtypes(source: str, tables: Any) -> tuple[VType, ...]:
    """The ``[traffic.vtypes.NAME]`` tables (default: one car type); shares must sum to 1."""
    key = "traffic.vtypes"
    if not isinstance(tables, Mapping):
        raise ConfigError(source, key, tables, "must be a table of [traffic.vtypes.NAME] tables")
    result = tuple(
        VType.from_dict(fields, source, f"{key}.{name}.", fixed={"name": name})
        for name, fields in tables.items()
    )
    if not result:
        return (VType(),)
    total = sum(v.share for v in result)
    if abs(total - 1.0) > SHARE_SUM_TOL:
        shares = [v.share for v in result]
        raise ConfigError(source, f"{key}.*.share", shares, f"shares sum to {total:g}, not 1")
    return result


def _traffic(source: str, table: Mapping[str, Any]) -> TrafficSpec:
    """The ``[traffic]`` table: a TrafficSpec whose density must be given."""
    data = dict(table)
    if "density_veh_per_km_lane" not in data:
        key = "traffic.density_veh_per_km_lane"
        raise ConfigError(source, key, None, "required key is missing")
    if "vtypes" in data:
        data["vtypes"] = _vtypes(source, data["vtypes"])
    return TrafficSpec.from_dict(data, source, "traffic.")


def _controller(source: str, table: Mapping[str, Any]) -> ControllerConfig:
    """The ``[controller]`` table: weights at its top level, gains in sub-tables."""
    for key, value in table.items():
        if key not in _CONTROLLER_KEYS:
            valid = ", ".join(_CONTROLLER_KEYS)
            raise ConfigError(
                source, f"controller.{key}", value, f"unknown key; valid keys here: {valid}"
            )
    weights = {k: table[k] for k in _WEIGHT_KEYS if k in table}
    if weights and len(weights) != len(_WEIGHT_KEYS):
        raise ConfigError(
            source, "controller.alpha,beta,gamma", weights, "give all three weights or none"
        )
    blend = BlendConfig.from_dict(weights, source, "controller.")
    gains = {k: v for k, v in table.items() if k not in _WEIGHT_KEYS}
    return ControllerConfig.from_dict(gains, source, "controller.", fixed={"blend": blend})


def _event(
    source: str,
    index: int,
    table: Mapping[str, Any],
    net: sumolib.net.Net,
    placement: ev.EgoPlacement | None,
) -> EventSpec:
    """One ``[[events]]`` table, validated by building the event once."""
    prefix = f"events[{index}]."
    kind = table.get("type")
    if "type" not in table:
        raise ConfigError(source, f"{prefix}type", None, "required key is missing")
    if not isinstance(kind, str) or kind not in ev.EVENT_TYPES:
        valid = ", ".join(ev.EVENT_TYPES)
        raise ConfigError(source, f"{prefix}type", kind, f"unknown event type; one of {valid}")
    cls = ev.EVENT_TYPES[kind]
    fields = dataclasses.fields(cls)
    fixed: dict[str, Any] = {"index": index}
    if any(f.name == "ego" for f in fields):
        if placement is None:
            raise ConfigError(
                source,
                f"{prefix}type",
                kind,
                "events placed relative to the ego need an ego_route"
                " and a fixed start (no [ego] random_start)",
            )
        fixed["ego"] = placement
    given = {k: v for k, v in table.items() if k != "type"}
    event = cls.from_dict(given, source, prefix, fixed=fixed)
    params = {f.name: getattr(event, f.name) for f in fields if f.init and f.name not in fixed}
    if "route" in params:
        _check_route(source, f"{prefix}route", net, params["route"])
    return EventSpec(kind, {**params, **fixed})


def parse_scenario(data: Mapping[str, Any], source: Path) -> Scenario:
    """Validate a parsed TOML document; ``source`` is the file it came from (for errors and for
    resolving relative paths).

    A document with ranges (``gap_m = [8.0, 60.0]``, :mod:`drl_safety.experiments.ranges`) is
    validated at every one of its seeds; the Scenario returned holds the values at the middle
    of each range, and :meth:`Scenario.for_seed` gives each episode's draw.
    """
    tables = {"": ScenarioFile, "ego": EgoConfig, "traffic": TrafficSpec, "vtype": VType}
    ranges = rg.find_ranges(str(source), data, tables, ev.EVENT_TYPES)
    if not ranges:
        return _parse_concrete(data, source)
    seeds = ScenarioFile.from_dict(rg.substitute(data, ranges, [r.lo for r in ranges]), str(source))
    for seed in seeds.seed_list:
        values = rg.draw(ranges, seed, seeds.draw_name)
        try:
            _parse_concrete(rg.substitute(data, ranges, values), source)
        except ConfigError as err:
            drawn = ", ".join(f"{r.key} = {v:.6g}" for r, v in zip(ranges, values, strict=True))
            raise ConfigError(
                err.source, err.key_path, err.value, f"{err.reason} (seed {seed} draws {drawn})"
            ) from None
    middle = [(r.lo + r.hi) / 2.0 for r in ranges]
    template = _parse_concrete(rg.substitute(data, ranges, middle), source)
    return dataclasses.replace(template, ranges=tuple(ranges), document=dict(data))


def _parse_concrete(data: Mapping[str, Any], source: Path) -> Scenario:
    """:func:`parse_scenario` of a document without ranges."""
    src = str(source)
    base = source.parent.resolve()
    doc = ScenarioFile.from_dict(data, src)
    net_file = _resolve_net(src, doc.net, base)
    try:
        net = read_net(net_file)
    except Exception as err:  # sumolib raises bare exceptions on malformed XML
        raise ConfigError(
            src, "net", str(net_file), f"cannot read the SUMO network: {err}"
        ) from None
    route_file = _resolve_file(src, "routes", doc.routes, base) if doc.routes else None
    if doc.ego_route is not None:
        _check_route(src, "ego_route", net, doc.ego_route)
    ego = _check_ego(src, doc.ego, net, doc.ego_route)
    placement = None
    if doc.ego_route is not None and not ego.random_start:
        placement = _placement(src, net_file, doc.ego_route, ego, doc.vehicle.length)
    traffic = None if doc.traffic is None else _traffic(src, doc.traffic)
    events = tuple(_event(src, i, t, net, placement) for i, t in enumerate(doc.events))
    return Scenario(
        name=doc.name,
        source=source.resolve(),
        description=doc.description,
        net_file=net_file,
        route_file=route_file,
        duration_s=doc.duration_s,
        step_length_s=doc.step_length_s,
        ego_route=doc.ego_route,
        ego=ego,
        traffic=traffic,
        events=events,
        controller=_controller(src, doc.controller),
        seeds=doc.seed_list,
        placement=placement,
        begin_s=doc.begin_s,
        lane_change_duration_s=doc.lane_change_duration_s,
        ranges_as=doc.ranges_as,
        vehicle=doc.vehicle,
    )


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Load and validate one scenario TOML file."""
    source = Path(path)
    if not source.is_file():
        raise ConfigError(str(source), "<file>", str(path), "scenario file not found")
    try:
        with source.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(str(source), "<toml>", None, f"not valid TOML: {err}") from None
    return parse_scenario(data, source)


def scenario_files(paths: Iterable[str | os.PathLike[str]]) -> list[Path]:
    """Expand scenario files and folders (a folder gives its ``*.toml``, sorted by name)."""
    files: list[Path] = []
    for p in paths:
        path = Path(p)
        if path.is_dir():
            found = sorted(path.glob("*.toml"))
            if not found:
                raise ConfigError(str(path), "<folder>", str(p), "no *.toml scenario files here")
            files.extend(found)
        else:
            files.append(path)
    return files


def load_scenarios(paths: Iterable[str | os.PathLike[str]]) -> list[Scenario]:
    """Load every scenario of the given files/folders; names must be unique."""
    scenarios: list[Scenario] = []
    seen: dict[str, Path] = {}
    for path in scenario_files(paths):
        scenario = load_scenario(path)
        if scenario.name in seen:
            raise ConfigError(
                str(path), "name", scenario.name, f"the same name is used by {seen[scenario.name]}"
            )
        seen[scenario.name] = path
        scenarios.append(scenario)
    return scenarios
