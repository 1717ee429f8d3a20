"""EnvConfig: one validated config for the env, the same whether given whole or as keywords."""

from __future__ import annotations

import typing

import gymnasium as gym
import pytest

import drl_safety
from drl_safety.env.config import REWARDS, EnvConfig, Reward
from drl_safety.errors import ConfigError
from drl_safety.world.traffic import TrafficSpec


def test_reward_literal_lists_every_reward_once() -> None:
    assert REWARDS == typing.get_args(Reward)
    assert set(REWARDS) == {"paper", "gym_torcs", "gym_torcs_limit", "progress", "lane_limit"}


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("reward", "fast"),
        ("ego_driver", "human"),
        ("render_mode", "human"),
        ("step_length", 0.0),
        ("step_length", 2.0),
        ("max_steps", 0),
        ("max_steps", 10.5),
        ("ego_speed", -1.0),
        ("ego_speed", float("nan")),
        ("ego_lane", -1),
        ("stall_timeout_s", 0.0),
        ("focus_deg", 100.0),
        ("sensor_preset", "nope"),
        ("track_angles_deg", (0.0, 1.0)),
        ("random_start", "yes"),
    ],
)
def test_bad_values_name_key_and_value(key: str, value: object) -> None:
    with pytest.raises(ConfigError) as err:
        EnvConfig(**{key: value})
    assert err.value.key_path == key
    assert err.value.source == "EnvConfig"
    assert repr(value) in str(err.value) or str(value) in str(err.value)


def test_cross_field_rule() -> None:
    with pytest.raises(ConfigError, match="ego_speed_max"):
        EnvConfig(ego_speed=10.0, ego_speed_max=5.0)
    assert EnvConfig(ego_speed=10.0, ego_speed_max=10.0).ego_speed_max == 10.0


def test_values_are_coerced_and_frozen() -> None:
    cfg = EnvConfig(ego_speed=20, ego_route=["a", "b"], events=[], sumo_args=["--x"])
    assert cfg.ego_speed == 20.0 and isinstance(cfg.ego_speed, float)
    assert cfg.ego_route == ("a", "b") and cfg.events == () and cfg.sumo_args == ("--x",)
    with pytest.raises(AttributeError):
        cfg.ego_speed = 1.0  # type: ignore[misc]
    assert cfg.replace(max_steps=5).max_steps == 5
    assert EnvConfig.from_dict(cfg.to_dict()) == cfg


def test_env_validates_before_loading_anything() -> None:
    from drl_safety.env.driving_env import SumoDrivingEnv

    # a bad value wins over a missing network: nothing is loaded, SUMO never starts
    with pytest.raises(ConfigError) as err:
        SumoDrivingEnv("no_such_net", step_length=0.0)
    assert (err.value.source, err.value.key_path, err.value.value) == (
        "SumoDrivingEnv",
        "step_length",
        0.0,
    )
    with pytest.raises(ConfigError, match="unknown key; valid keys: net_file"):
        SumoDrivingEnv("train_circuit", ego_sped=3.0)
    with pytest.raises(ConfigError, match="config"):
        SumoDrivingEnv(config={"net_file": "highway"})  # type: ignore[arg-type]


@pytest.mark.sumo
def test_config_and_keywords_build_the_same_env(env_factory) -> None:
    spec = TrafficSpec(count=5)
    kw = {"ego_speed": 20.0, "ego_lane": 1, "traffic": spec, "reward": "gym_torcs"}
    a = env_factory("highway", **kw)
    b = env_factory(config=EnvConfig(net_file="highway", **kw))
    c = env_factory(config=EnvConfig(net_file="highway"), **kw)  # keywords override a config
    assert a.config == b.config == c.config
    assert a.config.reward == "gym_torcs" and a.route == b.route


@pytest.mark.sumo
def test_gym_make_accepts_config_and_keywords() -> None:
    cfg = EnvConfig(net_file="straight_3lane", ego_speed=10.0, max_steps=7)
    for env in (
        gym.make(drl_safety.ENV_ID, config=cfg),
        gym.make(drl_safety.ENV_ID, net_file="straight_3lane", ego_speed=10.0, max_steps=7),
    ):
        try:
            assert env.unwrapped.config == cfg  # type: ignore[attr-defined]
        finally:
            env.close()


@pytest.mark.sumo
def test_last_obs_and_info_are_public(env_factory) -> None:
    env = env_factory("straight_3lane", ego_speed=10.0)
    obs, info = env.reset(seed=0)
    assert env.last_obs is obs and env.last_info is info
    obs, *_, info = env.step([0.0, 0.0])
    assert env.last_obs is obs and env.last_info is info
