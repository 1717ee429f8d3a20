"""Record env trajectories for tests/test_env_equivalence.py (the "no behaviour change" proof).

Run on the code to be preserved; it writes ``tests/data/env_trajectories.npz``:

    python tests/data/record_env_trajectories.py

Each case drives a seeded, noisy lane keeper for ``STEPS`` steps (resetting with the next seed
when an episode ends) and stores per step the flat observation (float32), the reward, the
terminated/truncated flags, every numeric info value, the reward terms and the termination and
truncation reasons (as indices into ``REASONS``), and (``shield_obs``) the observation keys the
flat vector leaves out: ``sumoSafeSpeed`` and the ``neighbours`` rows.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

STEPS = 300
OUT = Path(__file__).with_name("env_trajectories.npz")
OBS_KEYS = (
    "angle", "trackPos", "speedX", "speedY", "rpm", "wheelSpinVel", "track", "focus",
    "opponents", "laneOffset", "laneHeadingError", "laneWidth", "speedLimit",
)  # fmt: skip
INFO_KEYS = (
    "reward", "sim_time_s", "step", "distance_m", "laps", "speed_mps", "speed_along_axis_mps",
    "x", "y", "heading", "lane_index", "lane_offset_m", "min_gap_m", "min_ttc_s",
    "lat_accel_mps2", "long_accel_mps2", "collision", "off_road", "n_opponents", "end_of_road",
)  # fmt: skip
TERM_KEYS = ("speed_along_axis", "lateral_speed_penalty", "off_centre_penalty", "progress")
REASONS = (None, "collision", "off_road", "backwards", "stalled", "time_limit", "end_of_road")


def cases() -> dict[str, dict[str, Any]]:
    """Env keyword arguments per case (traffic, circuits, every reward, both ego drivers).

    Every case pins the car they were recorded with: no kickdown (``kickdown_rpm`` 0, the
    default until 2026-12-22, when the default became 6000 rpm)."""
    from drl_safety.world.traffic import TrafficSpec
    from drl_safety.world.vehicle import VehicleParams

    dense = TrafficSpec(density_veh_per_km_lane=20.0)
    car = VehicleParams(kickdown_rpm=0.0)
    cases = {
        "highway_paper": dict(
            net_file="highway", ego_speed=20.0, ego_lane=1, traffic=dense, reward="paper"
        ),
        "circuit_progress": dict(
            net_file="train_circuit",
            random_start=True,
            ego_speed=5.0,
            ego_speed_max=20.0,
            traffic=TrafficSpec(density_veh_per_km_lane=10.0),
            reward="progress",
            max_steps=120,
        ),
        "circuit_gym_torcs_limit": dict(
            net_file="test_circuit",
            ego_speed=15.0,
            traffic=dense,
            reward="gym_torcs_limit",
            stall_timeout_s=2.0,
        ),
        "highway_sumo_gym_torcs": dict(
            net_file="highway",
            ego_speed=20.0,
            traffic=dense,
            reward="gym_torcs",
            ego_driver="sumo",
        ),
        "circuit_empty_gym_torcs": dict(  # the default training env: no traffic
            net_file="train_circuit",
            random_start=True,
            ego_speed=5.0,
            ego_speed_max=20.0,
            reward="gym_torcs",
            max_steps=150,
        ),
        "circuit_sumo_progress": dict(
            net_file="train_circuit",
            ego_speed=15.0,
            traffic=dense,
            reward="progress",
            ego_driver="sumo",
        ),
    }
    return {name: {**kwargs, "vehicle": car} for name, kwargs in cases.items()}


def policy(obs: dict[str, np.ndarray], rng: np.random.Generator) -> np.ndarray:
    steer = 2.0 * float(obs["laneHeadingError"][0]) - 0.3 * float(obs["laneOffset"][0])
    acc = 0.5 if obs["speedX"][0] < 22.0 else 0.0
    return (np.array([steer, acc]) + rng.normal(0.0, 0.4, 2)).astype(np.float32)


def flat_obs(obs: dict[str, np.ndarray]) -> np.ndarray:
    return np.concatenate([np.asarray(obs[k], np.float32).ravel() for k in OBS_KEYS])


def shield_obs(obs: dict[str, np.ndarray]) -> np.ndarray:
    """The keys the flat DDPG vector leaves out: sumoSafeSpeed and the neighbours rows."""
    return np.concatenate([obs["sumoSafeSpeed"].ravel(), obs["neighbours"].ravel()]).astype(
        np.float32
    )


def info_row(info: dict[str, Any]) -> list[float]:
    return [float(info[k]) for k in INFO_KEYS]


def record(make_env: Any, kwargs: dict[str, Any], steps: int = STEPS) -> dict[str, np.ndarray]:
    """Drive one case; arrays keyed obs/reward/flags/info/terms/reasons/reset_*."""
    env = make_env(**kwargs)
    rng = np.random.default_rng(123)
    seed = 0
    obs, info = env.reset(seed=seed)
    out: dict[str, list[Any]] = {
        k: [] for k in ("obs", "shield_obs", "reward", "flags", "info", "terms")
    }
    out |= {"reasons": [], "reset_obs": [flat_obs(obs)], "reset_info": [info_row(info)]}
    try:
        for _ in range(steps):
            obs, reward, term, trunc, info = env.step(policy(obs, rng))
            out["obs"].append(flat_obs(obs))
            out["shield_obs"].append(shield_obs(obs))
            out["reward"].append(reward)
            out["flags"].append((term, trunc))
            out["info"].append(info_row(info))
            t = info["reward_terms"]
            out["terms"].append([t.get(k, np.nan) for k in TERM_KEYS])
            out["reasons"].append(
                (REASONS.index(info["termination"]), REASONS.index(info["truncated_reason"]))
            )
            if term or trunc:
                seed += 1
                obs, info = env.reset(seed=seed)
                out["reset_obs"].append(flat_obs(obs))
                out["reset_info"].append(info_row(info))
    finally:
        env.close()
    return {
        "obs": np.array(out["obs"], np.float32),
        "shield_obs": np.array(out["shield_obs"], np.float32),
        "reward": np.array(out["reward"], np.float64),
        "flags": np.array(out["flags"], np.bool_),
        "info": np.array(out["info"], np.float64),
        "terms": np.array(out["terms"], np.float64),
        "reasons": np.array(out["reasons"], np.int8),
        "reset_obs": np.array(out["reset_obs"], np.float32),
        "reset_info": np.array(out["reset_info"], np.float64),
    }


def main() -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    from drl_safety.env.driving_env import SumoDrivingEnv

    arrays = {}
    for name, kwargs in cases().items():
        for key, arr in record(SumoDrivingEnv, kwargs).items():
            arrays[f"{name}/{key}"] = arr
        ends = int(arrays[f"{name}/flags"].any(axis=1).sum())
        print(f"{name}: {STEPS} steps, {ends} episode ends")
    np.savez_compressed(OUT, **arrays)
    print(f"wrote {OUT} ({OUT.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
