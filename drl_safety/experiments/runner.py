"""Run one episode of a controller in an env and measure it (used by evaluate and batch).

:func:`run_episode` drives any gymnasium env with the info keys of docs/ARCHITECTURE.md;
:func:`make_env_for` and :func:`make_controller_for` build both from a
:class:`~drl_safety.experiments.scenario.Scenario`.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd

from drl_safety.controllers import Controller, make_controller
from drl_safety.env.driving_env import SumoDrivingEnv
from drl_safety.errors import ConfigError
from drl_safety.experiments.metrics import EpisodeMetrics
from drl_safety.experiments.scenario import Scenario

#: Per-step info keys copied into a trace (renamed with their units where they lack one).
TRACE_INFO_KEYS: tuple[tuple[str, str], ...] = (
    ("sim_time_s", "t_s"),
    ("x", "x_m"),
    ("y", "y_m"),
    ("heading", "heading_rad"),
    ("speed_mps", "speed_mps"),
    ("edge_id", "edge_id"),
    ("lane_index", "lane_index"),
    ("lane_offset_m", "lane_offset_m"),
    ("min_gap_m", "min_gap_m"),
    ("min_ttc_s", "min_ttc_s"),
    ("lat_accel_mps2", "lat_accel_mps2"),
    ("long_accel_mps2", "long_accel_mps2"),
    ("n_opponents", "n_opponents"),
    ("collision_kind", "collision_kind"),
    ("collision_other_id", "collision_other_id"),
    ("ego_at_fault", "ego_at_fault"),
    ("signal_state", "signal_state"),
    ("signal_distance_m", "signal_distance_m"),
    ("red_light_entry", "red_light_entry"),
)


def controller_commands(controller: Controller) -> dict[str, Any] | None:
    """The controller's ``last_commands`` plus its ``apf_active`` flag, where it has them."""
    commands = getattr(controller, "last_commands", None)
    active = getattr(controller, "apf_active", None)
    if commands is None and active is None:
        return None
    merged: dict[str, Any] = dict(commands or {})
    if active is not None:
        merged["apf_active"] = bool(active)
    return merged


def _flat_columns(prefix: str, value: Any) -> dict[str, Any]:
    """Trace columns of one command: (2,) -> _steer/_accel, scalar -> as is, else _0.._n."""
    arr = np.asarray(value)
    if arr.size == 2:
        return {f"{prefix}_steer": float(arr.flat[0]), f"{prefix}_accel": float(arr.flat[1])}
    if arr.size == 1:
        return {prefix: arr.item()}
    return {f"{prefix}_{i}": v.item() for i, v in enumerate(arr.flat)}


def _trace_row(
    info: Mapping[str, Any], action: np.ndarray, reward: float, commands: Mapping[str, Any] | None
) -> dict[str, Any]:
    """One trace row: info values, the action, the reward and every command."""
    row: dict[str, Any] = {new: info.get(key) for key, new in TRACE_INFO_KEYS}
    row["reward"] = reward
    row.update(_flat_columns("action", action))
    for key, value in (commands or {}).items():
        row.update(_flat_columns(key, value))
    return row


def run_episode(
    env: gym.Env[Any, Any],
    controller: Controller,
    *,
    seed: int,
    max_steps: int | None = None,
    trace: bool = False,
    observer: Callable[[], None] | None = None,
) -> tuple[dict[str, Any], pd.DataFrame | None]:
    """Run one episode and return its metrics record (and per-step trace if ``trace``).

    Calls ``controller.reset(seed)`` and ``env.reset(seed=seed)``, then steps until the env
    terminates or truncates, or ``max_steps`` steps were taken (termination "max_steps").
    The record has the keys of :data:`drl_safety.experiments.metrics.METRIC_FIELDS`; the trace
    has one row per step with the info values (t_s, x_m, y_m, speed_mps, lane_offset_m, ...),
    the action (action_steer, action_accel), the reward and every command of ``last_commands``.
    ``observer`` is called after the reset and after every step (e.g. a video recorder's
    capture).
    """
    if max_steps is not None and max_steps < 1:
        raise ValueError(f"max_steps must be >= 1 or None, got {max_steps}")
    controller.reset(seed)
    obs, info = env.reset(seed=seed)
    metrics = EpisodeMetrics()
    metrics.start(info)
    if observer is not None:
        observer()
    rows: list[dict[str, Any]] = []
    done = False
    while not done and (max_steps is None or metrics.steps < max_steps):
        action = controller.act(obs)
        commands = controller_commands(controller)
        acted_on = obs
        obs, reward, terminated, truncated, info = env.step(action)
        metrics.update(info, obs=acted_on, commands=commands)
        if trace:
            rows.append(_trace_row(info, action, float(reward), commands))
        if observer is not None:
            observer()
        done = terminated or truncated
    return metrics.record(), pd.DataFrame(rows) if trace else None


def make_controller_for(
    scenario: Scenario, name: str, policy_path: str | os.PathLike[str] | None = None
) -> Controller:
    """Build controller ``name`` with the scenario's weights and gains (``[controller]``) and
    its step length (the adaptive blend's time between observations)."""
    cfg = scenario.controller
    return make_controller(
        name,
        policy_path=policy_path,
        blend=cfg.blend,
        apf=cfg.apf,
        tracking=cfg.tracking,
        adaptive=cfg.adaptive,
        shield=cfg.shield,
        vehicle=scenario.vehicle,
        track_angles_deg=None,  # the env's default fan (make_env_for sets no preset)
        step_s=scenario.step_length_s,
    )


def make_env_for(scenario: Scenario, controller: Controller) -> SumoDrivingEnv:
    """Build the env of a scenario for ``controller`` (SUMO drives the ego when the controller
    says ``requires_sumo_driver``). The episode seed is given to ``env.reset``, not here.

    A controller that assumes a time between observations (``step_s``, the adaptive blend) must
    assume the scenario's step length, else ConfigError."""
    step_s = getattr(controller, "step_s", None)
    if step_s is not None and step_s != scenario.step_length_s:
        raise ConfigError(
            str(scenario.source),
            "step_length_s",
            scenario.step_length_s,
            f"controller {controller.name!r} assumes a step of {step_s} s"
            " (build it with make_controller_for)",
        )
    ego = scenario.ego
    return SumoDrivingEnv(
        net_file=scenario.net_file,
        route_file=scenario.route_file,
        ego_route=scenario.ego_route,
        ego_lane=ego.lane,
        ego_speed=ego.speed_mps,
        begin_s=scenario.begin_s,
        ego_start_pos_m=ego.start_pos_m,
        ego_lateral_offset_m=ego.lateral_offset_m,
        random_start=ego.random_start,
        traffic=scenario.traffic,
        events=scenario.make_events(),
        step_length=scenario.step_length_s,
        max_steps=scenario.max_steps,
        vehicle=scenario.vehicle,
        **sumo_driver_options(controller),
        sumo_args=lane_change_args(scenario.lane_change_duration_s),
    )


def sumo_driver_options(controller: Controller) -> dict[str, Any]:
    """The env options a controller asks for: ``ego_driver="sumo"`` (and whose acceleration,
    ``sumo_accel``) where SUMO drives the ego (``requires_sumo_driver``), else none."""
    if not getattr(controller, "requires_sumo_driver", False):
        return {"ego_driver": "python"}
    return {"ego_driver": "sumo", "sumo_accel": getattr(controller, "sumo_accel", "vtype")}


def lane_change_args(duration_s: float) -> tuple[str, ...]:
    """SUMO's options for lane changes that take ``duration_s`` (none for 0: one step)."""
    return ("--lanechange.duration", f"{duration_s:g}") if duration_s > 0.0 else ()
