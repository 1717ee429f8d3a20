"""Issue 10's learner: observation presets, curvature ahead, the lane_limit reward, the goal's
measures, training on generated roads, multi-seed runs and old checkpoints."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest

from drl_safety.controllers import make_controller
from drl_safety.controllers.constant import ConstantController
from drl_safety.controllers.ddpg_policy import DDPGPolicy
from drl_safety.env import rewards
from drl_safety.env.lookahead import CURVATURE_AHEAD_M, curvature_profile
from drl_safety.env.presets import preset_keys
from drl_safety.env.sensors import DDPG_KEYS, flat_size
from drl_safety.errors import ConfigError
from drl_safety.experiments import goal
from drl_safety.experiments.multiseed import seed_options, spread_stats
from drl_safety.experiments.runner import make_env_for
from drl_safety.experiments.scenario import load_scenario
from drl_safety.experiments.training import (
    ENV_ID,
    ROAD_EVAL_COLUMNS,
    ShieldedActions,
    TrainConfig,
    TrainerState,
    main,
    make_env,
    parse_options,
)
from drl_safety.world.road import Road
from drl_safety.world.vehicle import VehicleParams, lateral_accel_limit

S = 3.6 / 150.0  # the paper's reward scale per m/s
LANE_KEYS = (*DDPG_KEYS, "laneOffset", "laneHeadingError", "laneWidth", "speedLimit")
SMALL = """
[ddpg]
actor_hidden = [16]
critic_hidden = [16, 16]
learning_starts = 40
batch_size = 8
buffer_size = 1000
[env]
max_steps = 60
[train]
episodes_per_road = 2
train_roads = "0-2"
validation_roads = 2
validation_max_steps = 60
"""


# ------------------------------------------------------------------ presets
def test_presets_paper_is_the_papers_33_and_lane_adds_lane_inputs() -> None:
    assert preset_keys("paper") == DDPG_KEYS
    assert flat_size(preset_keys("paper")) == 33
    assert preset_keys("lane") == (*LANE_KEYS, "curvatureAhead")
    assert flat_size(preset_keys("lane")) == 33 + 4 + len(CURVATURE_AHEAD_M)
    ratios = preset_keys("lane_ratios")
    assert ratios == (*LANE_KEYS, "curvatureAhead", "speedRatio", "latAccelAhead")
    assert flat_size(ratios) == 33 + 4 + 2 * len(CURVATURE_AHEAD_M) + 1
    traffic = preset_keys("lane_traffic")
    assert traffic == (*preset_keys("lane"), "opponents", "sumoSafeSpeed")
    assert flat_size(traffic) == flat_size(preset_keys("lane")) + 36 + 1
    with pytest.raises(ConfigError, match="nope") as err:
        preset_keys("nope")
    assert err.value.key_path == "obs_preset"


def test_train_config_names_a_bad_preset_and_road_range() -> None:
    with pytest.raises(ConfigError, match="unknown observation preset") as err:
        TrainConfig(obs_preset="paperr")
    assert err.value.value == "paperr"
    with pytest.raises(ConfigError, match="4-0") as err:
        TrainConfig(train_roads="4-0")
    assert err.value.key_path == "train_roads"
    assert TrainConfig(train_roads="5-7").train_seeds == range(5, 8)
    assert TrainConfig(validation_roads=3).validation_seeds == range(10_000, 10_003)
    with pytest.raises(ConfigError, match="validation_tie_break"):
        TrainConfig(validation_tie_break="nearest")  # type: ignore[arg-type]


def test_a_splits_grip_fraction_picks_roads_built_with_it(tmp_path, monkeypatch) -> None:
    """The generator's default grip fraction (0.8) keeps the road's name; another builds the
    same seed with it (its curves may need that share of the grip at the limit, so its limits
    are at least as high) and names the file; a fraction out of (0, 1] is an error naming it."""
    from drl_safety.world import road_generator as rg

    monkeypatch.setattr(rg, "GENERATED_DIR", tmp_path)
    cfg = TrainConfig(validation_grip_fraction=0.95)
    assert cfg.road_net(10_000) == "generated:10000"  # training roads: the default
    net = Path(cfg.road_net(10_000, validation=True))
    assert net.is_file() and net.parent == tmp_path
    meta = json.loads(net.with_suffix("").with_suffix(".json").read_text())
    assert meta["grip"]["grip_fraction"] == 0.95
    default = json.loads(
        Path(rg.generated_road(10_000, cache_dir=tmp_path))
        .with_suffix("")
        .with_suffix(".json")
        .read_text()
    )
    assert default["grip"]["grip_fraction"] == 0.8
    assert meta["speed_limit_kmh"] >= default["speed_limit_kmh"]
    assert meta["max_lat_accel_at_limit_mps2"] <= 0.95 * meta["grip"]["lateral_accel_limit_mps2"]
    with pytest.raises(ConfigError) as err:
        TrainConfig(train_grip_fraction=1.2)
    assert err.value.key_path == "train_grip_fraction"


# ------------------------------------------------------------------ reward
def test_lane_limit_terms_by_hand() -> None:
    grip = 7.848
    # 2 m/s over a 20 m/s limit, 0.4 m off centre, 0.1 rad off the lane heading, 90 % of the grip
    t = rewards.lane_limit_terms(22.0, 20.0, -0.4, 22.0, 0.1, 0.9 * grip, grip)
    assert t["progress"] == pytest.approx(20.0 * S)
    assert t["speeding"] == pytest.approx(-3.0 * 2.0 * S)
    assert t["lane_offset"] == pytest.approx(-0.5 * 0.4 * 20.0 * S)
    assert t["heading"] == pytest.approx(-22.0 * math.sin(0.1) * S)
    assert t["lateral_accel"] == pytest.approx(-5.0 * 0.1 * 20.0 * S)
    assert t["steering_change"] == 0.0  # no change given
    # a steering flip from -0.9 to +0.9: no cost by default, 0.05 * 1.8 of the pay at 0.05
    t = rewards.lane_limit_terms(20.0, 20.0, 0.0, 20.0, 0.0, 0.0, grip, steering_change=1.8)
    assert t["steering_change"] == 0.0  # off by default
    t = rewards.lane_limit_terms(
        20.0, 20.0, 0.0, 20.0, 0.0, 0.0, grip, steering_change=1.8, steering_weight=0.05
    )
    assert t["steering_change"] == pytest.approx(-0.05 * 1.8 * 20.0 * S)
    # below the limit, centred, straight, within 80 % of the grip: only progress
    t = rewards.lane_limit_terms(15.0, 20.0, 0.0, 15.0, 0.0, -0.8 * grip, grip)
    assert t == pytest.approx(
        {
            "progress": 15.0 * S,
            "speeding": 0,
            "lane_offset": 0,
            "heading": 0,
            "lateral_accel": 0,
            "steering_change": 0,
        }
    )


# ------------------------------------------------------------------ curvature ahead
def test_curvature_profile_of_the_circle_and_the_straight(
    circle_road: Road, straight_road: Road
) -> None:
    route = circle_road.make_route(None)
    for lane, radius in ((0, 101.6), (1, 98.4)):  # counter-clockwise: left turn, positive
        _, kappa = curvature_profile(circle_road, route, lane)
        assert np.median(kappa) == pytest.approx(1.0 / radius, rel=0.02)
        assert kappa.min() > 0.9 / radius and kappa.max() < 1.1 / radius
    coords, kappa = curvature_profile(straight_road, straight_road.make_route(None), 0)
    assert np.abs(kappa).max() < 1e-9
    assert coords[0] == 0.0 and coords[-1] == pytest.approx(1000.0)


@pytest.mark.sumo
def test_env_observes_curvature_and_reports_lane_limit_terms(env_factory) -> None:
    pytest.importorskip("libsumo")
    env = env_factory(
        "circle", reward="lane_limit", ego_speed=12.0, ego_lane=1, reward_steering_weight=0.05
    )
    obs, _ = env.reset(seed=0)
    assert obs["curvatureAhead"].shape == (len(CURVATURE_AHEAD_M),)
    assert obs["curvatureAhead"] == pytest.approx(np.full(5, 1 / 98.4), rel=0.1)
    # the ratios a driver judges by: 12 m/s on the 50 km/h circle of radius 98.4 m
    grip = lateral_accel_limit(VehicleParams())
    assert obs["speedRatio"] == pytest.approx([12.0 / 13.89], rel=1e-3)
    assert obs["latAccelAhead"] == pytest.approx(np.full(5, 12.0**2 / 98.4 / grip), rel=0.1)
    _, reward, *_, info = env.step([0.1, 0.5])
    terms = info["reward_terms"]
    assert set(terms) == {
        "progress",
        "speeding",
        "lane_offset",
        "heading",
        "lateral_accel",
        "steering_change",
    }
    assert terms["steering_change"] == pytest.approx(-0.05 * 0.1 * 13.89 * S, rel=1e-3)
    assert reward == pytest.approx(sum(terms.values()))
    assert terms["progress"] == pytest.approx(min(info["speed_along_axis_mps"], 13.89) * S)
    _, _, *_, info = env.step([0.1, 0.5])
    assert info["reward_terms"]["steering_change"] == 0.0  # the same steering as before


# ------------------------------------------------------------------ goal measures
def test_goal_tally_score_and_summary_by_hand() -> None:
    tally = goal.GoalTally(grip=8.0)
    for v, off, ay in ((19.0, 0.1, 4.0), (20.5, -0.3, -7.6)):
        tally.add(20.0, {"speed_along_axis_mps": v, "lane_offset_m": off, "lat_accel_mps2": ay})
    rec = tally.record(completed=True)
    assert rec == pytest.approx(
        {
            "completed": 1,
            "steps": 2,
            "speed_ratio": (0.95 + 1.025) / 2,
            "over_105_frac": 0.0,
            "mean_offset_m": 0.2,
            "peak_lat_share": 0.95,
        }
    )
    # completed, in the speed band, never over 105 %, offset within 0.3 m; the grip fails
    assert goal.episode_score(rec) == pytest.approx(4.0 + 0.9875)
    assert goal.episode_score({**rec, "completed": 0, "lasted_frac": 0.5}) == pytest.approx(0.49375)
    # margins: 4 items + the mean of the ratio (0.9875), the offset's room (0.3 - 0.2) / 0.3
    # and the grip's (0.9 - 0.95) / 0.3, clipped to 0
    assert goal.episode_score(rec, "margins") == pytest.approx(4.0 + (0.9875 + 1 / 3 + 0) / 3)
    # every item met: the policy with room to spare wins under margins, not under speed
    tight = {**rec, "speed_ratio": 0.99, "mean_offset_m": 0.29, "peak_lat_share": 0.89}
    roomy = {**rec, "speed_ratio": 0.97, "mean_offset_m": 0.1, "peak_lat_share": 0.6}
    assert goal.episode_score(tight) > goal.episode_score(roomy) > 5.0
    assert goal.episode_score(roomy, "margins") == pytest.approx(5.0 + (0.97 + 2 / 3 + 1) / 3)
    assert goal.episode_score(roomy, "margins") > goal.episode_score(tight, "margins") > 5.0
    # leaving the road scores the same either way
    off = {**rec, "completed": 0, "lasted_frac": 0.5}
    assert goal.episode_score(off, "margins") == goal.episode_score(off)
    with pytest.raises(ValueError, match="nearest"):
        goal.episode_score(rec, "nearest")
    frame = pd.DataFrame(
        [
            {"road": "a", "lane": 0, **rec, "peak_lat_share": 0.5},
            {"road": "a", "lane": 1, **rec, "completed": 0},
        ]
    )
    s = goal.summarise(frame)
    assert s["completed_frac"] == 0.5 and s["failed_roads"] == ["a"]
    assert not s["meets"] and s["fails"] == "completed_frac"


@pytest.mark.sumo
def test_goal_episode_of_the_lane_tracker_on_the_circle(env_factory) -> None:
    """SUMO-free path tracking holds the lane and the limit: one lap passes every item."""
    pytest.importorskip("libsumo")
    env = env_factory("circle", ego_speed=5.0, max_steps=2000)
    tracker = make_controller("tracking")
    rec = goal.drive(env, tracker.act, 1, laps=1)
    assert rec["termination"] == "laps" and rec["completed"] == 1
    assert rec["distance_m"] >= env.route.length
    assert 0.85 <= rec["speed_ratio"] <= 1.0
    assert rec["mean_offset_m"] < 0.3 and rec["peak_lat_share"] < 0.9
    assert goal.episode_score(rec) >= 5.0
    # a short episode on the road: a failure to lap, but a completed validation episode
    short = goal.drive(env, tracker.act, 0, max_steps=50)
    assert (short["termination"], short["completed"]) == ("time_limit", 0)
    short = goal.drive(env, tracker.act, 0, max_steps=50, time_limit_completes=True)
    assert short["completed"] == 1 and short["lasted_frac"] == 1.0


# ------------------------------------------------------------------ command line
def test_bad_seed_range_preset_and_reward_are_errors_naming_them(
    capsys: pytest.CaptureFixture[str],
) -> None:
    for argv, culprit in (
        (["--seeds", "4-0"], "4-0"),
        (["--obs-preset", "nope"], "nope"),
        (["--reward", "fast"], "fast"),
        (["--seeds", "0-1", "--test-seeds", "5-9"], "5-9"),
    ):
        with pytest.raises(SystemExit):
            parse_options(["--out", "x", *argv])
        assert culprit in capsys.readouterr().err
    opts = parse_options(["--out", "x", "--seeds", "0-4", "--workers", "2"])
    assert opts.seeds == range(0, 5) and opts.workers == 2


def test_bad_train_table_names_the_key(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text('[train]\nobs_preset = "lanes"\n')
    with pytest.raises(ConfigError, match="lanes") as err:
        main(["--out", str(tmp_path / "r"), "--config", str(cfg), "--no-progress"])
    assert err.value.key_path == "train.obs_preset"


def test_seed_options_record_a_single_seed_command(tmp_path: Path) -> None:
    argv = ["--seeds", "0-4", "--workers", "2", "--out", str(tmp_path), "--steps", "9"]
    opts = parse_options([*argv, "--export", "e"])
    one = seed_options(opts, 3)
    assert (one.seed, one.out, one.seeds, one.export, one.resume) == (
        3,
        tmp_path / "seed-3",
        None,
        None,
        False,
    )
    assert one.command == (
        f"python -m drl_safety.train --steps 9 --seed 3 --out {tmp_path / 'seed-3'} --no-progress"
    )


def test_old_checkpoints_are_the_paper_preset_on_their_net() -> None:
    """A trainer state written before issue 10 (no train fields) resumes as it was made."""
    old = {
        "version": 1,
        "env_id": "drl_safety/SumoDriving-v0",
        "net": "train_circuit",
        "env_options": {"reward": "paper"},
        "seed": 0,
    }
    state = TrainerState.from_dict(old, "old")
    assert state.train_config.obs_preset == "paper" and not state.road_mode
    assert state.env_net() == "train_circuit"


# ------------------------------------------------------------------ training on generated roads
@pytest.mark.sumo
def test_multi_seed_training_on_generated_roads(tmp_path: Path) -> None:
    """Two seeds on generated training roads, validated on validation roads: per-seed runs with
    the lane preset, a summary, the spread plots, the export of the best validation policy; the
    same command again resumes (nothing left to train) and gives the same summary."""
    pytest.importorskip("libsumo")
    cfg = tmp_path / "c.toml"
    cfg.write_text(SMALL)
    out, export = tmp_path / "multi", tmp_path / "exported"
    argv = ["--seeds", "0-1", "--workers", "2", "--steps", "200", "--eval-every", "100"]
    argv += ["--config", str(cfg), "--out", str(out), "--test-laps", "0", "--export", str(export)]
    assert main(argv) == 0
    summary = pd.read_csv(out / "summary.csv")
    assert list(summary["seed"]) == [0, 1] and (summary["env_steps"] == 200).all()
    for name in ("return_spread.png", "avg_q_spread.png", "validation_spread.png", "summary.md"):
        assert (out / name).stat().st_size > 0
    for seed in (0, 1):
        run = out / f"seed-{seed}"
        evals = pd.read_csv(run / "eval.csv")
        assert tuple(evals.columns) == ROAD_EVAL_COLUMNS
        assert set(evals["road"]) == {"generated:10000", "generated:10001"}
        policy = DDPGPolicy.load(run / "best_policy")
        assert policy.obs_keys == preset_keys("lane")
        meta = policy.spec["training"]
        assert meta["train"]["roads"] == "train" and meta["env_options"]["reward"] == "lane_limit"
        best = evals.groupby("step")["score"].mean().max()
        assert meta["validation_score"] == pytest.approx(best)
        assert json.loads((run / "run.json").read_text())["train"]["obs_preset"] == "lane"
    chosen = int(summary["seed"][summary["validation_score"].idxmax()])
    assert (export / "actor.safetensors").read_bytes() == (
        out / f"seed-{chosen}" / "best_policy" / "actor.safetensors"
    ).read_bytes()
    assert main(argv) == 0
    again = pd.read_csv(out / "summary.csv")
    assert list(again["validation_score"]) == list(summary["validation_score"])


def test_the_spread_is_drawn_only_where_every_seed_has_a_value() -> None:
    """Seed b evaluates later and seed c stops earlier: the band and the median cover only the
    middle columns, where all three have values (no jump with the set of seeds)."""
    nan = math.nan
    stack = np.array(
        [
            [1.0, 2.0, 3.0, 4.0],  # a
            [nan, 6.0, 0.0, 5.0],  # b: no value at the first step
            [2.0, 4.0, 9.0, nan],  # c: none at the last
        ]
    )
    lo, mid, hi = spread_stats(stack)
    assert np.isnan([lo[0], mid[0], hi[0], lo[3], mid[3], hi[3]]).all()
    assert lo[1:3].tolist() == [2.0, 0.0]
    assert mid[1:3].tolist() == [4.0, 3.0]
    assert hi[1:3].tolist() == [6.0, 9.0]
    assert np.isnan(spread_stats(np.array([[nan, 1.0], [2.0, nan]]))[1]).all()


def test_intervention_penalty_needs_the_shield() -> None:
    with pytest.raises(ConfigError, match="shield") as err:
        TrainConfig(intervention_penalty=0.3)
    assert err.value.key_path == "intervention_penalty"
    assert TrainConfig(shield=True, intervention_penalty=0.3).intervention_penalty == 0.3


def test_shield_scope_is_checked() -> None:
    with pytest.raises(ConfigError, match="unknown scope") as err:
        TrainConfig(shield=True, shield_scope="lateral")
    assert err.value.key_path == "shield_scope"
    with pytest.raises(ConfigError, match="needs shield") as err:
        TrainConfig(shield_scope="longitudinal")
    assert err.value.key_path == "shield_scope"
    assert TrainConfig(shield=True, shield_scope="longitudinal").shield_scope == "longitudinal"


class _Executed(gym.Wrapper[Any, Any, Any, Any]):
    """Records the command the env below it was given."""

    def step(self, action: Any) -> Any:
        self.executed = np.array(action, dtype=np.float64, copy=True)
        return self.env.step(action)


@pytest.mark.sumo
@pytest.mark.parametrize("steer", [0.0, 0.6])
def test_the_longitudinal_training_shield_brakes_and_leaves_the_steering(
    tmp_path: Path, steer: float
) -> None:
    """``shield_scope = "longitudinal"``: full throttle from 20 m/s towards a car at 8 m/s 30 m
    ahead is braked by the shield (no collision), but the steering is the policy's own, so
    steering left from the leftmost lane leaves the road (the learner meets the edge); only
    the steps whose acceleration the shield changed cost the penalty."""
    path = tmp_path / "slow.toml"
    path.write_text(
        'name = "slow"\nnet = "straight_3lane"\nego_route = ["s0"]\nduration_s = 12.0\n'
        "[ego]\nlane = 2\nspeed_mps = 20.0\nstart_pos_m = 20.0\n"
        '[[events]]\ntype = "slow_vehicle"\nahead_m = 30.0\nspeed_mps = 8.0\n'
    )
    scenario = load_scenario(path)
    executed = _Executed(make_env_for(scenario, ConstantController(steer, 1.0)))
    env = ShieldedActions(executed, 0.5, "longitudinal")
    command = np.array([steer, 1.0], np.float32)
    try:
        env.reset(seed=0)
        active, braked, off_road, collision = 0, 0, False, False
        for _ in range(120):
            _, reward, term, trunc, info = env.step(command)
            assert executed.executed[0] == pytest.approx(steer)  # the policy's steering
            changed = executed.executed[1] != pytest.approx(1.0)
            assert info["shield_active"] == changed
            penalty = sum(info["reward_terms"].values()) - float(reward)
            assert penalty == pytest.approx(0.5 if changed else 0.0, abs=1e-9)
            active += int(changed)
            braked += int(executed.executed[1] < 0.0)
            off_road |= bool(info["off_road"])
            collision |= bool(info["collision"])
            if term or trunc:
                break
    finally:
        env.close()
    assert env.interventions == active
    assert not collision
    if steer == 0.0:
        assert braked > 0 and not off_road
    else:
        assert off_road


def _shielded(env: object) -> bool:
    """Whether a ShieldedActions wrapper is in the env's wrapper chain."""
    while env is not None:
        if isinstance(env, ShieldedActions):
            return True
        env = getattr(env, "env", None)
    return False


@pytest.mark.sumo
def test_training_env_under_the_shield_keeps_the_car_on_the_road() -> None:
    """Steering left at 25 m/s from the leftmost lane leaves the road in under a second; under
    the training's shield the same commands keep the car on it, every step the shield changes
    costs the penalty, and the env's own reward terms are untouched."""
    results = {}
    for shield in (False, True):
        tenv = make_env(
            ENV_ID,
            "straight_3lane",
            {"ego_speed": 25.0, "ego_lane": 2, "max_steps": 80},
            shield=shield,
            intervention_penalty=0.5,
        )
        tenv.env.reset(seed=0)
        active, off_road, penalties = 0, False, []
        for _ in range(60):
            _, reward, term, trunc, info = tenv.env.step(np.array([0.6, 0.5], np.float32))
            active += int(info.get("shield_active", False))
            off_road |= bool(info["off_road"])
            penalties.append(sum(info["reward_terms"].values()) - float(reward))
            if term or trunc:
                break
        if shield:  # validation's env (shielded=False) has no shield; the training's has
            tenv.switch_net("straight_3lane", shielded=False)
            assert not _shielded(tenv.env)
            tenv.switch_net("straight_3lane")
            assert _shielded(tenv.env)
        tenv.env.close()
        results[shield] = (active, off_road, penalties)
    assert results[False][:2] == (0, True) and max(map(abs, results[False][2])) < 1e-9
    active, off_road, penalties = results[True]
    assert not off_road and active > 0
    assert sum(p == pytest.approx(0.5) for p in penalties) == active
    assert all(p == pytest.approx(0.5) or abs(p) < 1e-9 for p in penalties)


def test_training_in_traffic_under_the_shield_logs_its_interventions(tmp_path: Path) -> None:
    """A short run on generated roads with traffic and the shield: episodes.csv gains the
    shield's share of steps, validation runs on the empty roads, the policy sees the traffic."""
    pytest.importorskip("libsumo")
    cfg = tmp_path / "c.toml"
    text = SMALL.replace(
        "[env]\n", "[env]\ntraffic = { density_veh_per_km_lane = 10.0 }\n"
    ).replace(
        "[train]\n",
        '[train]\nshield = true\nintervention_penalty = 0.2\nobs_preset = "lane_traffic"\n',
    )
    cfg.write_text(text)
    out = tmp_path / "run"
    argv = ["--steps", "150", "--eval-every", "100", "--config", str(cfg), "--out", str(out)]
    assert main([*argv, "--no-progress"]) == 0
    episodes = pd.read_csv(out / "episodes.csv")
    assert list(episodes.columns)[-1] == "shield_active_frac"
    assert episodes["shield_active_frac"].between(0.0, 1.0).all()
    evals = pd.read_csv(out / "eval.csv")
    assert set(evals["road"]) == {"generated:10000", "generated:10001"}
    assert DDPGPolicy.load(out / "policy").obs_keys == preset_keys("lane_traffic")
