"""The env's configuration: one frozen, validated :class:`EnvConfig` (see :mod:`drl_safety.config`).

``SumoDrivingEnv(config=EnvConfig(...))`` and the keyword form ``SumoDrivingEnv(net_file=...,
ego_speed=...)`` (also through ``gym.make``) build the same config; either way every value is
checked here, before SUMO starts, and a bad one raises a ConfigError naming its key and value.
What needs the road (the start lane exists, the route is connected) is checked when the env
loads the network.
"""

from __future__ import annotations

import typing
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from drl_safety.config import Config, param
from drl_safety.env.rewards import (
    LANE_OFFSET_WEIGHT,
    LATERAL_FREE,
    LATERAL_WEIGHT,
    SPEEDING_WEIGHT,
    STEERING_WEIGHT,
)
from drl_safety.env.sensors import SensorConfig
from drl_safety.errors import ConfigError
from drl_safety.world.events import Event
from drl_safety.world.traffic import TrafficSpec
from drl_safety.world.vehicle import VehicleParams

#: The rewards (``SumoDrivingEnv._reward``): the paper's speed along the lane axis, gym_torcs's
#: with lateral and off-centre penalties, the same capped at the speed limit, route progress,
#: and lane_limit (drl_safety.env.rewards: the lane centre at the limit within the grip).
Reward = Literal["paper", "gym_torcs", "gym_torcs_limit", "progress", "lane_limit"]
REWARDS: tuple[str, ...] = typing.get_args(Reward)

#: Who drives the ego: our vehicle model (the actions) or SUMO's own driver model.
EgoDriver = Literal["python", "sumo"]

#: The maximum acceleration of SUMO's driver (``ego_driver="sumo"``): its vType's, or our car's
#: (:meth:`drl_safety.world.vehicle.VehicleModel.full_throttle_accel`, set on it every step).
SumoAccel = Literal["vtype", "ego"]

#: Which SUMO braking the ``neighbours`` observation's ``decel`` column reports: ``decel`` (what
#: SUMO's own drivers assume of a leader) or ``emergencyDecel`` (the worst case).
NeighbourDecel = Literal["decel", "emergencyDecel"]

#: SUMO options the env sets itself (sim.Sim.start) -> the EnvConfig key to use instead.
_OWN_SUMO_OPTIONS = {
    "-b": "begin_s",
    "--begin": "begin_s",
    "--step-length": "step_length",
    "--seed": "a reset seed",
    "-n": "net_file",
    "--net-file": "net_file",
}

#: The sensor fields of EnvConfig -> those of SensorConfig.
_SENSOR_KEYS = {"sensor_preset": "track_preset", "track_angles_deg": "track_angles_deg"}


@dataclass(frozen=True)
class EnvConfig(Config):
    """Everything a :class:`~drl_safety.env.driving_env.SumoDrivingEnv` is built from."""

    net_file: str | Path = param(
        "train_circuit", help="builtin network name or the path of any SUMO .net.xml"
    )
    route_file: str | Path | None = param(None, help="SUMO .rou.xml of extra vehicles")
    ego_route: tuple[str, ...] | None = param(
        None,
        help="the ego's edge ids; None: the loop of a circuit, else the longest of the "
        "shortest no-U-turn trips from the network's entry edges",
    )
    ego_lane: int | None = param(
        None,
        ge=0,
        help="start lane: SUMO's lane index on the first route edge (0 = rightmost, sidewalks "
        "counted); None: the rightmost lane that allows the ego (a passenger car)",
    )
    ego_speed: float = param(0.0, unit="m/s", ge=0.0, help="start speed")
    ego_start_pos_m: float = param(0.0, unit="m", help="start route coordinate (rear bumper)")
    ego_lateral_offset_m: float = param(
        0.0, unit="m", help="start offset from the lane centre, left positive"
    )
    random_start: bool = param(
        False, help="uniform start along the route (half of an open road) and random lane"
    )
    ego_speed_max: float | None = param(
        None, unit="m/s", help="with random_start: start speed uniform in [ego_speed, this]"
    )
    traffic: TrafficSpec | None = param(None, help="SUMO traffic around the ego")
    events: Sequence[Event] = param((), help="scripted scenario events (world.events.Event)")
    step_length: float = param(0.1, unit="s", ge=0.005, le=1.0, help="simulation step")
    max_steps: int = param(3000, gt=0, help="steps before truncation (time_limit)")
    reward: Reward = param("paper", help="reward: " + ", ".join(REWARDS))
    reward_speeding_weight: float = param(
        SPEEDING_WEIGHT, ge=0.0, help="lane_limit: cost per m/s above the limit (progress: 1)"
    )
    reward_lane_offset_weight: float = param(
        LANE_OFFSET_WEIGHT, unit="1/m", ge=0.0, help="lane_limit: offset cost per m, x the pay"
    )
    reward_lateral_weight: float = param(
        LATERAL_WEIGHT, ge=0.0, help="lane_limit: cost per grip share above the free share"
    )
    reward_lateral_free: float = param(
        LATERAL_FREE, ge=0.0, le=1.0, help="lane_limit: share of the grip used without cost"
    )
    reward_steering_weight: float = param(
        STEERING_WEIGHT, ge=0.0, help="lane_limit: cost per unit of steering change, x the pay"
    )
    sensor_preset: str = param("gym_torcs", help="rangefinder fan: gym_torcs or scr")
    track_angles_deg: tuple[float, ...] | None = param(
        None, unit="deg", help="19 rangefinder angles, overriding the preset"
    )
    focus_deg: float = param(0.0, unit="deg", ge=-90.0, le=90.0, help="focus direction")
    vehicle: VehicleParams | None = param(None, help="ego vehicle model; None: the default")
    ego_driver: EgoDriver = param("python", help="python: the actions drive; sumo: SUMO does")
    sumo_accel: SumoAccel = param(
        "vtype",
        help="SUMO's driver only: its maximum acceleration; vtype: its vType's (2.6 m/s^2); "
        "ego: each step what our car gives at full throttle from its speed and gear",
    )
    stall_timeout_s: float | None = param(
        None, unit="s", gt=0.0, help="terminate after this long below 0.5 m/s; None: never"
    )
    render_mode: Literal["rgb_array"] | None = param(None, help="rgb_array or None")
    sumo_args: tuple[str, ...] | tuple[()] = param((), help="extra SUMO command-line arguments")
    begin_s: float | None = param(
        None,
        unit="s",
        ge=0.0,
        help="simulation start time; None: the earliest departure of route_file, else 0",
    )
    neighbour_decel: NeighbourDecel = param(
        "decel", help="braking in the neighbours observation: decel or emergencyDecel"
    )

    def __post_init__(self) -> None:
        if not isinstance(self.events, Sequence) or isinstance(self.events, str):
            raise self.fail("events", "must be a sequence of events")
        object.__setattr__(self, "events", tuple(self.events))
        super().__post_init__()

    def check(self) -> None:
        if self.ego_speed_max is not None and self.ego_speed_max < self.ego_speed:
            raise self.fail("ego_speed_max", f"must be >= ego_speed ({self.ego_speed:g} m/s)")
        if self.sumo_accel != "vtype" and self.ego_driver != "sumo":
            raise self.fail("sumo_accel", "only SUMO's driver takes it (ego_driver = 'sumo')")
        self.sensors()  # a bad fan raises, named by this config's key
        for arg in self.sumo_args:
            if arg.split("=")[0] in _OWN_SUMO_OPTIONS:
                raise self.fail(
                    "sumo_args",
                    f"{arg!r} is set by the env; use {_OWN_SUMO_OPTIONS[arg.split('=')[0]]}",
                )

    def sensors(self) -> SensorConfig:
        """The rangefinder configuration of these fields."""
        try:
            return SensorConfig(
                track_preset=self.sensor_preset,
                track_angles_deg=self.track_angles_deg,
                focus_deg=self.focus_deg,
            )
        except ConfigError as err:
            key = next((k for k, v in _SENSOR_KEYS.items() if v == err.key_path), err.key_path)
            raise self.fail(key, err.reason, err.value) from None

    @classmethod
    def build(
        cls, config: EnvConfig | None, overrides: dict[str, Any], source: str = "SumoDrivingEnv"
    ) -> EnvConfig:
        """``config`` (default: all defaults) with ``overrides`` applied, validated.

        Errors name ``source`` and the key, as the keyword arguments of the env were given.
        """
        if config is None:
            return cls.from_dict(overrides, source)
        if not isinstance(config, EnvConfig):
            raise ConfigError(source, "config", config, "must be an EnvConfig")
        if not overrides:
            return config
        return cls.from_dict({**config.__dict__, **overrides}, source)


__all__ = ["REWARDS", "EgoDriver", "EnvConfig", "NeighbourDecel", "Reward", "SumoAccel"]
