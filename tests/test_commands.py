"""Action modes (drl_safety.controllers.commands): the conversion by hand, a policy that
records its mode, and the lat_accel_speed mode driving a real SUMO circle."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from drl_safety.agents import DDPGAgent, DDPGConfig
from drl_safety.agents.checkpoint import export_policy
from drl_safety.controllers.commands import (
    ACTION_MODES,
    LatAccelSpeedCommands,
    check_action_mode,
    wheel_angle_for,
)
from drl_safety.controllers.ddpg_policy import DDPGPolicy
from drl_safety.controllers.shield import EgoLimits, steady_lat_accel
from drl_safety.errors import CheckpointError, ConfigError
from drl_safety.experiments.training import TrainConfig

LIM = EgoLimits()  # L 2.7 m, lock 0.366519 rad, grip 7.848 m/s^2, K 0.00241975 rad/(m/s^2)


def test_lateral_output_is_the_single_track_wheel_angle_by_hand() -> None:
    c = LatAccelSpeedCommands(LIM)
    # u 0.5 at 25 m/s: a = 3.924 m/s^2; delta = atan(2.7 * 3.924 / 625) + K * 3.924
    # = 0.0169501 + 0.0094953 = 0.0264454 rad = 0.072152 of full lock.
    assert c.steering(0.5, 25.0) == pytest.approx(0.072152, abs=1e-6)
    assert c.steering(-0.5, 25.0) == pytest.approx(-0.072152, abs=1e-6)
    assert c.steering(0.0, 25.0) == 0.0
    # At walking pace the grip needs more than full lock: clipped.
    assert c.steering(1.0, 3.0) == 1.0
    # Out-of-range outputs are clipped to +-1 first.
    assert c.steering(7.0, 25.0) == c.steering(1.0, 25.0)
    # The inverse of the shield's steady state.
    for v, a in ((10.0, 2.0), (30.0, -6.0)):
        assert steady_lat_accel(v, wheel_angle_for(v, a, LIM), LIM) == pytest.approx(a)


def test_speed_output_is_a_target_over_the_limit_held_proportionally() -> None:
    c = LatAccelSpeedCommands(LIM)
    assert c.target_speed(1.0, 25.0) == pytest.approx(27.5)  # 1.1 x the limit
    assert c.target_speed(-1.0, 25.0) == 0.0
    assert c.target_speed(2.0 * 0.9 / 1.1 - 1.0, 25.0) == pytest.approx(22.5)
    # 20 m/s towards 22.5: want 1.5 x 2.5 = 3.75 m/s^2 of 3.982 at full throttle: 0.94173.
    assert c.acceleration(2.0 * 0.9 / 1.1 - 1.0, 20.0, 25.0) == pytest.approx(3.75 / 3.982)
    # 20 m/s towards 13.75: 9.375 m/s^2 of braking, more than the 9.0555 at full brake.
    assert c.acceleration(0.0, 20.0, 25.0) == -1.0
    # 20 m/s towards 19: 1.5 m/s^2, the brake command interpolated in the table (0.4821 per
    # 1/20 of the pedal): 1.5 / 0.4821 / 20 = 0.15557.
    u = 2.0 * 19.0 / 27.5 - 1.0
    assert c.acceleration(u, 20.0, 25.0) == pytest.approx(-1.5 / 0.4821 / 20.0, abs=2e-4)


def _straight_lane_obs(speed: float, curvature_ahead: list[float]) -> dict[str, np.ndarray]:
    """A car at ``speed`` on its lane centre, heading along it, under a 25 m/s limit."""
    return {
        "speedX": np.array([speed]),
        "speedY": np.array([0.0]),
        "laneHeadingError": np.array([0.0]),
        "laneOffset": np.array([0.0]),
        "laneWidth": np.array([3.5]),
        "speedLimit": np.array([25.0]),
        "curvatureAhead": np.array(curvature_ahead),
    }


def test_curve_speed_cap_by_hand() -> None:
    from drl_safety.controllers.commands import LatAccelSpeedConfig

    c = LatAccelSpeedCommands(LIM, LatAccelSpeedConfig(curve_lat_accel_fraction=0.5))
    # a_lat = 0.5 x 7.848 = 3.924 m/s^2. R 100 m seen at the 100 m sample: the curve may begin
    # right after the 50 m sample; at 15 m/s the speed law lags by 15 / 1.5 = 10 m, so 40 m at
    # 2 m/s^2: sqrt(3.924 x 100 + 2 x 2 x 40) = sqrt(552.4) = 23.5032 m/s.
    assert c.curve_speed(np.array([0.0, 0.0, 0.0, 0.01, 0.0]), 15.0) == pytest.approx(
        23.5032, abs=1e-4
    )
    # R 50 m (either sign) under the car: sqrt(3.924 x 50) = 14.0071 m/s, the tighter wins.
    assert c.curve_speed(np.array([-0.02, 0.0, 0.0, 0.01, 0.0]), 15.0) == pytest.approx(
        14.0071, abs=1e-4
    )
    assert c.curve_speed(np.zeros(5), 15.0) == math.inf  # straight: no cap
    obs = _straight_lane_obs(15.0, [0.0, 0.0, 0.0, 0.01, 0.0])
    # Output +1 asks for 27.5 m/s; capped at 23.5032: 1.5 x 8.5032 = 12.75 m/s^2, full throttle.
    assert c(np.array([0.0, 1.0]), obs)[1] == 1.0
    # Under the car: capped at 14.0071, 1.5 x 0.9929 = 1.49 m/s^2 of braking asked.
    obs["curvatureAhead"] = np.array([0.02, 0.02, 0.0, 0.0, 0.0])
    assert c(np.array([0.0, 1.0]), obs)[1] == pytest.approx(
        c.acceleration(1.0, 15.0, 25.0, 14.0071), abs=1e-5
    )
    assert c(np.array([0.0, 1.0]), obs)[1] < 0.0
    # A target already below the cap is the learner's own; off (the default) ignores curves.
    slow = 2.0 * 10.0 / 27.5 - 1.0
    assert (
        c(np.array([0.0, slow]), obs)[1]
        == LatAccelSpeedCommands(LIM)(np.array([0.0, slow]), obs)[1]
    )
    assert LatAccelSpeedCommands(LIM)(np.array([0.0, 1.0]), obs)[1] == 1.0
    del obs["curvatureAhead"]
    with pytest.raises(KeyError, match="curvatureAhead"):
        c(np.array([0.0, 1.0]), obs)
    with pytest.raises(ConfigError, match="curve_lat_accel_fraction"):
        LatAccelSpeedConfig(curve_lat_accel_fraction=1.5)
    with pytest.raises(ConfigError, match=r"action_curve_lat_accel_fraction.*lat_accel_speed"):
        TrainConfig(action_curve_lat_accel_fraction=0.7)
    on = TrainConfig(action_mode="lat_accel_speed", action_curve_lat_accel_fraction=0.7)
    assert on.action_config["curve_lat_accel_fraction"] == 0.7
    assert (
        "curve_lat_accel_fraction" not in TrainConfig(action_mode="lat_accel_speed").action_config
    )


def test_curvature_feedforward_by_hand() -> None:
    from drl_safety.controllers.commands import LatAccelSpeedConfig

    c = LatAccelSpeedCommands(LIM, LatAccelSpeedConfig(curvature_feedforward=True))
    plain = LatAccelSpeedCommands(LIM)
    obs = _straight_lane_obs(20.0, [0.01, 0.0, 0.0, 0.0, 0.0])
    # R 100 m at 20 m/s needs 4 m/s^2: output 0 asks for exactly that, as a plain output of
    # 4 / 7.848 = 0.50968 would.
    assert c(np.array([0.0, 0.0]), obs)[0] == pytest.approx(
        plain(np.array([4.0 / 7.848, 0.0]), obs)[0], abs=1e-6
    )
    # Output +0.5 adds 3.924: 7.924 is clipped to the output's range, 7.848 (plain +1).
    assert c(np.array([0.5, 0.0]), obs)[0] == pytest.approx(plain(np.array([1.0, 0.0]), obs)[0])
    # On a straight it is the plain mode.
    obs["curvatureAhead"] = np.zeros(5)
    assert c(np.array([0.3, 0.0]), obs)[0] == plain(np.array([0.3, 0.0]), obs)[0]
    with pytest.raises(ConfigError, match=r"action_curvature_feedforward.*lat_accel_speed"):
        TrainConfig(action_curvature_feedforward=True)
    on = TrainConfig(action_mode="lat_accel_speed", action_curvature_feedforward=True)
    assert on.action_config["curvature_feedforward"] is True


def test_modes_are_checked_by_name() -> None:
    assert check_action_mode("direct") == "direct" and "lat_accel_speed" in ACTION_MODES
    with pytest.raises(ConfigError, match=r"action_mode.*steer_angle"):
        check_action_mode("steer_angle")
    with pytest.raises(ConfigError, match="action_mode"):
        TrainConfig(action_mode="speedy")
    with pytest.raises(ValueError, match="2 finite"):
        LatAccelSpeedCommands()(np.array([np.nan, 0.0]), {})


def _policy(tmp_path: Path, mode: str) -> Path:
    from drl_safety.env import sensors
    from drl_safety.env.presets import preset_keys

    keys = preset_keys("lane")
    dim = sensors.flat_size(keys)
    agent = DDPGAgent(dim, 2, DDPGConfig(actor_hidden=(8, 8), critic_hidden=(8, 8)), seed=0)
    divisors = {k: float(sensors.OBS_LAYOUT[k][3]) for k in keys}
    return export_policy(
        agent,
        tmp_path / mode,
        obs_keys=keys,
        obs_normalisation={"divisors": divisors},
        action_mode=mode,
    )


def test_a_policy_applies_its_recorded_mode(tmp_path: Path) -> None:
    from drl_safety.env.spaces import observation_space

    space = observation_space()
    space.seed(3)
    obs = space.sample()
    obs.update(
        speedX=np.array([20.0], np.float32),
        speedY=np.array([0.0], np.float32),
        laneHeadingError=np.array([0.0], np.float32),
        speedLimit=np.array([25.0], np.float32),
    )
    direct = DDPGPolicy.load(_policy(tmp_path, "direct"))
    assert direct.action_mode == "direct"
    assert np.array_equal(direct.act(obs), direct.output(obs))
    folder = _policy(tmp_path, "lat_accel_speed")
    pol = DDPGPolicy.load(folder)
    u = pol.output(obs)
    want = LatAccelSpeedCommands()(u, obs)
    assert np.array_equal(pol.act(obs), want) and not np.array_equal(want, u)
    spec = json.loads((folder / "policy.json").read_text())
    # Its gains come from policy.json too: at speed_ratio_max 1.0, output +1 is the limit.
    (folder / "policy.json").write_text(
        json.dumps(dict(spec, action_config={"speed_ratio_max": 1.0}))
    )
    capped = DDPGPolicy.load(folder)
    assert capped._commands is not None and capped._commands.target_speed(1.0, 25.0) == 25.0
    (folder / "policy.json").write_text(
        json.dumps(dict(spec, action_config={"speed_ratio_max": -1.0}))
    )
    with pytest.raises(CheckpointError, match="speed_ratio_max"):
        DDPGPolicy.load(folder)
    (folder / "policy.json").write_text(json.dumps(dict(spec, action_mode="telepathy")))
    with pytest.raises(CheckpointError, match="telepathy"):
        DDPGPolicy.load(folder)


def test_a_policy_steers_as_a_share_of_its_own_cars_lock(tmp_path: Path) -> None:
    """The same lateral-acceleration output is the same wheel angle on any car, so on a car
    with 35 degrees of lock (0.610865 rad) the steering command is 0.366519 / 0.610865 = 0.6 of
    the default car's: without the car, a policy on it would steer 1.67 times too hard."""
    from drl_safety.world.vehicle import VehicleParams

    wide = VehicleParams(max_wheel_angle=0.610865)
    assert LatAccelSpeedCommands(EgoLimits.of(wide)).steering(0.5, 25.0) == pytest.approx(
        0.6 * 0.072152, abs=1e-6
    )
    folder = _policy(tmp_path, "lat_accel_speed")
    own, default = DDPGPolicy.load(folder, vehicle=wide), DDPGPolicy.load(folder)
    assert own._commands is not None and default._commands is not None
    assert own._commands.limits.max_wheel_angle_rad == 0.610865
    assert default._commands.limits == EgoLimits()


@pytest.mark.sumo
def test_lat_accel_speed_holds_a_target_speed_and_the_circle_in_sumo(env_factory) -> None:
    """Outputs chosen by hand (the circle's lateral acceleration v^2 kappa plus a lane-offset
    correction; a target of 90 % of the limit): the car settles at the target speed within
    2 % and stays within 0.3 m of its lane centre: the conversion drives the real env."""
    pytest.importorskip("libsumo")
    env = env_factory("circle", ego_speed=5.0, max_steps=600)
    commands = LatAccelSpeedCommands()
    obs, _ = env.reset(seed=0)
    u_speed = 2.0 * 0.9 / commands.cfg.speed_ratio_max - 1.0
    speeds, offsets = [], []
    for _ in range(600):
        v = float(obs["speedX"][0])
        kappa = float(obs["curvatureAhead"][0])
        heading = -float(obs["laneHeadingError"][0])  # car minus lane, left +
        a = v * v * kappa - 1.0 * float(obs["laneOffset"][0]) - 4.0 * v * math.sin(heading)
        u_lat = a / LIM.lateral_accel_max_mps2
        obs, _, terminated, truncated, info = env.step(commands([u_lat, u_speed], obs))
        assert not terminated, info.get("termination")
        speeds.append(float(obs["speedX"][0]) / float(obs["speedLimit"][0]))
        offsets.append(abs(float(obs["laneOffset"][0])))
        if truncated:
            break
    assert np.median(speeds[-200:]) == pytest.approx(0.9, abs=0.02)
    assert max(offsets[-200:]) < 0.3


@pytest.mark.sumo
def test_curve_speed_cap_holds_the_circle_at_its_share_of_the_grip_in_sumo(env_factory) -> None:
    """Output +1 asks for the limit (13.89 m/s, 0.25 of the grip on the R 100 m circle); with
    the cap at 0.15 of the cornering limit the car settles at sqrt(0.15 a_max / kappa) instead,
    kappa the lane's own curvature from ``curvatureAhead`` (about 10.9 m/s)."""
    pytest.importorskip("libsumo")
    from drl_safety.controllers.commands import LatAccelSpeedConfig

    env = env_factory("circle", ego_speed=5.0, max_steps=600)
    cfg = LatAccelSpeedConfig(speed_ratio_max=1.0, curve_lat_accel_fraction=0.15)
    commands = LatAccelSpeedCommands(LIM, cfg)
    obs, _ = env.reset(seed=0)
    speeds, expected = [], []
    for _ in range(600):
        v = float(obs["speedX"][0])
        kappa = float(obs["curvatureAhead"][0])
        heading = -float(obs["laneHeadingError"][0])
        a = v * v * kappa - 1.0 * float(obs["laneOffset"][0]) - 4.0 * v * math.sin(heading)
        obs, _, terminated, truncated, info = env.step(
            commands([a / LIM.lateral_accel_max_mps2, 1.0], obs)
        )
        assert not terminated, info.get("termination")
        speeds.append(float(obs["speedX"][0]))
        expected.append(math.sqrt(0.15 * LIM.lateral_accel_max_mps2 / abs(kappa)))
        if truncated:
            break
    assert np.median(speeds[-200:]) == pytest.approx(np.median(expected[-200:]), rel=0.03)
    assert np.median(speeds[-200:]) < 0.85 * float(obs["speedLimit"][0])


@pytest.mark.sumo
def test_curvature_feedforward_leaves_only_the_feedback_to_the_output_in_sumo(env_factory) -> None:
    """The circle test's law without its v^2 kappa term: with the feed-forward, the offset and
    heading feedback alone hold the R 100 m circle within 0.4 m of the lane centre (0.29
    seen); without it the same outputs run 1.26 m off it (the curve needs 1.9 m/s^2 that the
    feedback does not ask for)."""
    pytest.importorskip("libsumo")
    from drl_safety.controllers.commands import LatAccelSpeedConfig

    worst = {}
    for ff in (True, False):
        env = env_factory("circle", ego_speed=5.0, max_steps=400)
        commands = LatAccelSpeedCommands(LIM, LatAccelSpeedConfig(curvature_feedforward=ff))
        obs, _ = env.reset(seed=0)
        u_speed = 2.0 * 0.9 / commands.cfg.speed_ratio_max - 1.0
        offsets = []
        for _ in range(400):
            v = float(obs["speedX"][0])
            heading = -float(obs["laneHeadingError"][0])
            a = -1.0 * float(obs["laneOffset"][0]) - 4.0 * v * math.sin(heading)
            obs, _, terminated, truncated, _ = env.step(
                commands([a / LIM.lateral_accel_max_mps2, u_speed], obs)
            )
            offsets.append(abs(float(obs["laneOffset"][0])))
            if terminated or truncated:
                break
        worst[ff] = max(offsets[-200:])
    assert worst[True] < 0.4
    assert worst[False] > 1.0


@pytest.mark.sumo
def test_training_in_lat_accel_speed_mode_records_it_and_resume_keeps_it(
    tmp_path: Path, tiny_sumo_train_config: Path
) -> None:
    """``--action-mode lat_accel_speed`` on the real SUMO env: the exported policy says so and
    drives through the converter; a resume asking for another mode is refused by name."""
    pytest.importorskip("libsumo")
    from drl_safety.experiments.training import main

    cfg = tiny_sumo_train_config
    out = tmp_path / "run"
    args = ["--net", "straight_1lane", "--out", str(out), "--config", str(cfg), "--no-progress"]
    assert main([*args, "--steps", "150", "--action-mode", "lat_accel_speed"]) == 0
    pol = DDPGPolicy.load(out / "policy")
    assert pol.action_mode == "lat_accel_speed"
    assert pol.spec["action_names"] == ["lateral_acceleration", "target_speed"]
    assert pol.spec["training"]["train"]["action_mode"] == "lat_accel_speed"
    assert pol.spec["action_config"] == {"speed_ratio_max": 1.1, "lat_accel_fraction": 1.0}
    with pytest.raises(ConfigError, match="action_mode"):
        main([*args, "--steps", "200", "--resume", "--action-mode", "direct"])
    assert main([*args, "--steps", "200", "--resume"]) == 0
