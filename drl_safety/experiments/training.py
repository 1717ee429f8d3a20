"""Train the DDPG driving policy on an empty road (paper section 3.2.1).

Usage (``python -m drl_safety.train``)::

    python -m drl_safety.train --out runs/default --export drl_safety/policies/default
    python -m drl_safety.train --out runs/default --steps 100000 --resume   # continue

The defaults (``SUMO_ENV_DEFAULTS``, ``SUMO_DDPG_DEFAULTS``: 60 000 steps on ``train_circuit``,
fixed-start evaluations every 5 000 steps from each of the 3 lanes) made the shipped policy,
with the hand-written update of that time (commit c80f80b); the autograd update of
:mod:`drl_safety.agents.ddpg` computes the same mathematics with other float rounding, so the
same command and seed now train another (equally reproducible) policy.

Read top to bottom: the env adapter (:func:`make_env`), the config and logs, the trainer's
checkpointed state, :class:`RunOptions` (the command line, parsed once), the set-up of a fresh
or a resumed run (:func:`start_fresh`, :func:`resume`), then :class:`Trainer`: the loop, the end
of an episode, the evaluation and best-policy export, checkpoints and the final export.

Writes into ``--out``:

- ``checkpoint.pt``   full training state (atomic; ``--save-buffer`` adds the replay memory)
- ``episodes.csv``    one row per episode: step, episode, return, length, distance_m, avg_q,
  actor_loss, critic_loss, wall_s (one durable append per episode: ``drl_safety.io.AppendCsv``)
- ``eval.csv``        deterministic evaluation episodes (with ``--eval-every``)
- ``return.png``, ``avg_q.png``   return and average Q against env steps (the paper's Fig 5)
- ``run.json``        the command, config and env options of the run
- ``policy/``         the exported actor (``actor.safetensors`` + ``policy.json``) at the end

``return`` is the sum of the env's rewards; ``avg_q`` is the mean Q(s, a) over the minibatches of
the updates made during the episode (in reward-scaled units, as the paper's Fig 5).

Resume (``--resume``) restores the step counter, networks, optimisers, noise and every RNG, drops
CSV rows logged after the checkpoint (and a torn last record) and continues. A checkpoint taken
between episodes (every scheduled one that falls on an episode end, and the final one) continues
exactly as if the run had not stopped, given ``--save-buffer``; from a mid-episode checkpoint
the interrupted episode restarts. Ctrl-C saves a checkpoint and exits with status 130. A
diverging update (NaN/inf loss or gradient) stops the run with status 1 and leaves the last
good checkpoint.
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import shutil
import signal
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from types import FrameType
from typing import Any, Literal, SupportsFloat

import gymnasium as gym
import numpy as np

from drl_safety import ENV_ID
from drl_safety.agents import (
    DDPGAgent,
    DDPGConfig,
    TrainingDivergedError,
    UpdateStats,
    export_policy,
    load_agent,
    save_checkpoint,
)
from drl_safety.config import Config, param, read_toml
from drl_safety.env.presets import preset_keys
from drl_safety.errors import CheckpointError, ConfigError
from drl_safety.experiments.goal import TieBreak
from drl_safety.io import AppendCsv, atomic_path, atomic_write_text

CHECKPOINT_FILE = "checkpoint.pt"
EPISODES_FILE = "episodes.csv"
EVAL_FILE = "eval.csv"
BEST_POLICY_DIR = "best_policy"
CSV_COLUMNS = (
    "step",
    "episode",
    "return",
    "length",
    "distance_m",
    "avg_q",
    "actor_loss",
    "critic_loss",
    "wall_s",
)
#: Added to episodes.csv where the run trains under the shield.
SHIELD_COLUMNS = ("shield_active_frac",)
EVAL_COLUMNS = ("step", "episode", "return", "length", "distance_m", "wall_s")
TRAINER_VERSION = 1

# Training env options for the SUMO env (overridable in the --config TOML's [env] table).
SUMO_ENV_DEFAULTS: dict[str, Any] = {
    "route_file": None,
    "random_start": True,  # uniform position along the loop and random lane...
    "ego_speed": 5.0,  # ...at a speed uniform in [5, 20] m/s [m/s]
    "ego_speed_max": 20.0,
    "max_steps": 1500,  # 150 s at the default 0.1 s step: a time limit, truncated, not terminal
    # Progress up to the limit, costs for speeding, lane offset, weaving and lateral acceleration
    # above 80 % of the grip (drl_safety.env.rewards). The shipped policy of issue 9 used
    # gym_torcs; the paper's own reward learned full throttle and weaving (README: "Training").
    "reward": "lane_limit",
    "stall_timeout_s": 4.0,  # slower than 0.5 m/s for this long ends the episode (terminal)
}
# DDPGConfig values for the SUMO env where the paper is silent (its own values, section 4.1,
# stay: 400-300 nets, learning rates 1e-4/1e-3, gamma 0.99, batch 64). A --config file
# overrides these.
SUMO_DDPG_DEFAULTS: dict[str, Any] = {
    "tau": 0.005,  # Lillicrap's 0.001 propagated crash values ~5x slower
    "learning_starts": 5000,
    "warmup_random_actions": True,  # uniform random actions until learning starts
    "noise_theta": [0.6, 1.0],  # OU per action: steering, acceleration
    "noise_sigma": [0.15, 0.3],
    "noise_mean": [0.0, 0.0],
    "noise_dt": 0.1,  # the env's step [s]
    "noise_scale_initial": 1.0,
    "noise_scale_final": 0.2,
    "noise_decay_steps": 50_000,
    "buffer_size": 200_000,
}
DEFAULT_STEPS = 60_000
MIRROR_ACTION = np.array([-1.0, 1.0], np.float32)  # mirrored steering, same acceleration
DEFAULT_EVAL_EVERY = 5_000  # SUMO env: fixed-start evaluations, the best policy is kept
DEFAULT_EVAL_EPISODES = 3  # one from each lane of the start edge
ROAD_EVAL_COLUMNS = (
    "step",
    "episode",
    "road",
    "lane",
    "score",
    "completed",
    "speed_ratio",
    "over_105_frac",
    "mean_offset_m",
    "peak_lat_share",
    "distance_m",
    "wall_s",
)


@dataclass(frozen=True)
class TrainConfig(Config):
    """What the learner sees and where it drives (the ``[train]`` table of ``--config``)."""

    obs_preset: str = param(
        "lane", help="observation preset (drl_safety.env.presets): lane (default) or paper"
    )
    roads: Literal["net", "train"] | None = param(
        None,
        help="net: train on --net; train: a fresh generated training road every "
        "episodes_per_road episodes, validation on generated validation roads; None: train "
        "unless --net is given",
    )
    train_roads: str = param(
        "0-9999", help="the training split's seeds the roads are drawn from, 'A-B'"
    )
    episodes_per_road: int = param(3, ge=1, help="training episodes on one road")
    validation_roads: int = param(
        4, ge=1, le=1000, help="validation circuits (seeds 10000..), one episode each"
    )
    validation_max_steps: int = param(1000, gt=0, help="steps of one validation episode")
    validation_tie_break: TieBreak = param(
        "speed",
        help="the validation score's tie-break after the goal items met "
        "(drl_safety.experiments.goal.episode_score): speed (the speed ratio) or margins (also "
        "the room left to the offset and grip items)",
    )
    train_grip_fraction: float = param(
        0.8,
        gt=0.0,
        le=1.0,
        help="the training roads' grip_fraction (drl_safety.world.road_generator.RoadSpec: the "
        "share of the cornering limit their curves may need at the speed limit)",
    )
    validation_grip_fraction: float = param(
        0.8, gt=0.0, le=1.0, help="the validation roads' grip_fraction (as train_grip_fraction)"
    )
    action_mode: str = param(
        "direct",
        help="what the actor's two outputs mean (drl_safety.controllers.commands): direct (the "
        "paper's steering and throttle/brake) or lat_accel_speed (a lateral acceleration and a "
        "target speed relative to the limit)",
    )
    action_speed_ratio_max: float = param(
        1.1,
        gt=0.0,
        le=2.0,
        help="lat_accel_speed: the target speed at the actor's output +1, as a share of the "
        "speed limit (1.0: it cannot ask for more than the limit)",
    )
    action_lat_accel_fraction: float = param(
        1.0,
        gt=0.0,
        le=1.5,
        help="lat_accel_speed: the lateral acceleration at the actor's output +-1, as a share of "
        "the cornering limit of the linear single-track model (1.25: what the shield's grip rule "
        "allows, where the env's car, its tyres saturating, reaches 93-95 % of its grip)",
    )
    action_curve_lat_accel_fraction: float = param(
        0.0,
        ge=0.0,
        le=1.0,
        help="lat_accel_speed: 0 (off) or the curve-speed cap, the share of the cornering limit "
        "the curves of curvatureAhead may need at the target speed (the learner's target is "
        "capped there, braking towards a curve at 2 m/s^2)",
    )
    action_curvature_feedforward: bool = param(
        False,
        help="lat_accel_speed: the lateral output adds to what the lane's curvature under the "
        "car needs (v^2 kappa), a residual on a curvature feed-forward",
    )

    shield: bool = param(
        False,
        help="train under the safety layer (the Shield of X+shield, its defaults): the env "
        "drives the shield's command, the replay keeps the policy's own outputs; validation "
        "stays without it (and without traffic)",
    )
    intervention_penalty: float = param(
        0.0,
        ge=0.0,
        help="with shield: reward cost of a step at which the shield changed the command",
    )
    shield_scope: str = param(
        "all",
        help="with shield: 'all' (the env drives the shield's steering and acceleration) or "
        "'longitudinal' (the shield's acceleration, the policy's own steering: the learner "
        "still meets the road's edge and learns to keep off it; the penalty counts only "
        "steps whose acceleration the shield changed)",
    )

    @property
    def action_config(self) -> dict[str, Any]:
        """The action mode's gains, as recorded in policy.json (``action_config``)."""
        if self.action_mode == "direct":
            return {}
        cfg: dict[str, Any] = {
            "speed_ratio_max": self.action_speed_ratio_max,
            "lat_accel_fraction": self.action_lat_accel_fraction,
        }
        if self.action_curve_lat_accel_fraction > 0.0:  # recorded only where on: older runs' match
            cfg["curve_lat_accel_fraction"] = self.action_curve_lat_accel_fraction
        if self.action_curvature_feedforward:
            cfg["curvature_feedforward"] = True
        return cfg

    def check(self) -> None:
        from drl_safety.controllers.commands import ACTION_MODES
        from drl_safety.env.presets import OBS_PRESETS
        from drl_safety.world.road_generator import parse_seeds

        if self.intervention_penalty > 0.0 and not self.shield:
            raise self.fail("intervention_penalty", "needs shield = true")
        if self.shield_scope not in SHIELD_SCOPES:
            raise self.fail("shield_scope", f"unknown scope; known: {list(SHIELD_SCOPES)}")
        if self.shield_scope != "all" and not self.shield:
            raise self.fail("shield_scope", "needs shield = true")
        if self.action_mode not in ACTION_MODES:
            raise self.fail("action_mode", f"unknown action mode; known: {list(ACTION_MODES)}")
        for key in ("action_curve_lat_accel_fraction", "action_curvature_feedforward"):
            if getattr(self, key) and self.action_mode != "lat_accel_speed":
                raise self.fail(key, "needs action_mode lat_accel_speed")

        if self.obs_preset not in OBS_PRESETS:
            raise self.fail(
                "obs_preset", f"unknown observation preset; known: {sorted(OBS_PRESETS)}"
            )
        try:
            parse_seeds(self.train_roads, "train")
        except ValueError as exc:
            raise self.fail("train_roads", str(exc)) from None

    @property
    def train_seeds(self) -> range:
        from drl_safety.world.road_generator import parse_seeds

        return parse_seeds(self.train_roads, "train")

    @property
    def validation_seeds(self) -> range:
        from drl_safety.world.road_generator import VALIDATION_SEEDS

        return VALIDATION_SEEDS[: self.validation_roads]

    def road_net(self, seed: int, *, validation: bool = False) -> str:
        """The env's ``net`` for the generated road ``seed``: its name where the split's grip
        fraction is the generator's default, else the path of the road built with it."""
        from drl_safety.world.road_generator import RoadSpec, generated_road

        grip = self.validation_grip_fraction if validation else self.train_grip_fraction
        if grip == RoadSpec().grip_fraction:
            return f"generated:{seed}"
        return str(generated_road(seed, spec=RoadSpec(grip_fraction=grip)))


# --------------------------------------------------------------------------- env
@dataclass
class TrainingEnv:
    """A gymnasium env and how to turn its observations/actions into the agent's arrays."""

    env: gym.Env[Any, Any]
    flatten: Callable[[Any], np.ndarray]
    to_env_action: Callable[[np.ndarray], np.ndarray]
    obs_dim: int
    action_dim: int
    obs_keys: tuple[str, ...] | None
    obs_normalisation: dict[str, Any] = field(default_factory=dict)
    action_names: tuple[str, ...] | None = None
    # (index permutation, signs) mirroring a flat observation left <-> right, where defined
    mirror: tuple[np.ndarray, np.ndarray] | None = None
    make: Callable[..., gym.Env[Any, Any]] | None = None  # (net, overrides, shielded) -> env
    action_mode: str = "direct"  # drl_safety.controllers.commands
    action_config: dict[str, Any] = field(default_factory=dict)  # its gains

    def switch_net(self, net: str, *, shielded: bool = True, **overrides: Any) -> None:
        """Replace the env by one on ``net`` (same keys and options; SUMO restarts at the next
        reset anyway, and a road already loaded in this process is cached); ``shielded=False``:
        without the training's safety layer, if it has one."""
        if self.make is None:
            raise ValueError("this env cannot change its network")
        self.env.close()
        self.env = self.make(net, overrides, shielded)

    def mirror_image(
        self, obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(obs, action, next_obs) of the left-right mirror image of a transition."""
        if self.mirror is None:
            raise ValueError("this env has no left-right mirror image")
        perm, sign = self.mirror
        return obs[perm] * sign, action * MIRROR_ACTION, next_obs[perm] * sign


class CommandActions(gym.Wrapper[Any, Any, Any, Any]):
    """The env seen through an action mode (:mod:`drl_safety.controllers.commands`): each
    action is turned into the env's (steering, acceleration) command in the observation the
    policy acted on; the replay buffer stores the policy's own outputs."""

    def __init__(self, env: gym.Env[Any, Any], commands: Callable[[np.ndarray, Any], np.ndarray]):
        super().__init__(env)
        self._commands = commands
        self._obs: Any = None

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._obs = obs
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._obs is None:
            raise RuntimeError("CommandActions.step before reset")
        obs, reward, terminated, truncated, info = self.env.step(self._commands(action, self._obs))
        self._obs = obs
        return obs, reward, terminated, truncated, info


class _Commanded:
    """The inner controller of the training's shield: the command the policy's output became."""

    name = "ddpg"

    def __init__(self) -> None:
        self.command = np.zeros(2, np.float32)

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset."""

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        return self.command


#: What the training's shield may change (``[train] shield_scope``).
SHIELD_SCOPES = ("all", "longitudinal")


class ShieldedActions(gym.Wrapper[Any, Any, Any, Any]):
    """The env under the safety layer: each (steering, acceleration) command goes through a
    :class:`~drl_safety.controllers.shield.Shield` (the one ``ddpg+shield`` runs, for this env's
    car, step and rangefinders) before the env executes it; a step at which the shield changed
    it costs ``penalty`` of reward. ``info["shield_active"]``: whether it did; the episode's
    count of such steps is :attr:`interventions`.

    ``scope`` ``"longitudinal"``: the env executes the shield's acceleration with the policy's
    own steering, and only a changed acceleration counts as an intervention."""

    def __init__(self, env: gym.Env[Any, Any], penalty: float = 0.0, scope: str = "all") -> None:
        from drl_safety.controllers.shield import Shield

        if scope not in SHIELD_SCOPES:
            raise ValueError(f"scope = {scope!r}: known {list(SHIELD_SCOPES)}")
        super().__init__(env)
        self.scope = scope
        base: Any = env.unwrapped
        self._inner = _Commanded()
        self.shield = Shield(
            self._inner,
            vehicle=base.params,
            step_length_s=base.config.step_length,
            track_angles_deg=np.degrees(base.sensor_cfg.track_angles).tolist(),
        )
        self.penalty = float(penalty)
        self.interventions = 0
        self._obs: Any = None

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self.shield.reset(kwargs.get("seed"))
        self._obs, self.interventions = obs, 0
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        if self._obs is None:
            raise RuntimeError("ShieldedActions.step before reset")
        self._inner.command = np.asarray(action, dtype=np.float32).reshape(2)
        safe = self.shield.act(self._obs)
        if self.scope == "longitudinal":
            command = self._inner.command
            safe = np.array([command[0], safe[1]], dtype=np.float32)
            active = bool(safe[1] != command[1])
        else:
            active = self.shield.intervened
        obs, reward, terminated, truncated, info = self.env.step(safe)
        self.interventions += int(active)
        info["shield_active"] = active
        self._obs = obs
        return obs, float(reward) - (self.penalty if active else 0.0), terminated, truncated, info


def make_env(
    env_id: str,
    net: str,
    env_options: Mapping[str, Any],
    obs_keys: Sequence[str] | None = None,
    action_mode: str = "direct",
    action_config: Mapping[str, Any] | None = None,
    shield: bool = False,
    intervention_penalty: float = 0.0,
    shield_scope: str = "all",
) -> TrainingEnv:
    """Build the training env: the one place to adapt when the env's keyword arguments change.

    ``shield``: the SUMO env under the safety layer (:class:`ShieldedActions`, below the action
    mode's commands), except where :meth:`TrainingEnv.switch_net` asks for it without.

    The SUMO env gets ``net_file`` from ``--net`` and its observation dict is flattened with
    ``drl_safety.env.sensors.flatten(obs, obs_keys)`` (default: the paper's ``DDPG_KEYS``).
    Any other gymnasium id (``--env-id``, for
    tests and sanity checks) must have a Box observation and a Box action space; actions in
    [-1, 1] are rescaled to its bounds.
    """
    if env_id == ENV_ID:
        from drl_safety.controllers.commands import (
            ACTION_NAMES,
            LatAccelSpeedConfig,
            check_action_mode,
            make_commands,
        )
        from drl_safety.env import sensors
        from drl_safety.world.road_networks import resolve_net

        action_cfg = LatAccelSpeedConfig.from_dict(action_config or {}, "train", "action_")
        check_action_mode(action_mode)  # before any env is built

        def make(
            net: str, overrides: Mapping[str, Any], shielded: bool = True
        ) -> gym.Env[Any, Any]:
            options = {**env_options, **overrides}
            env = gym.make(env_id, net_file=str(resolve_net(net)), **options)
            if shield and shielded:
                env = ShieldedActions(env, intervention_penalty, shield_scope)
            car = env.unwrapped.params  # type: ignore[attr-defined]
            commands = make_commands(action_mode, action_cfg, car)
            return env if commands is None else CommandActions(env, commands)

        env = make(net, {})
        keys = tuple(sensors.DDPG_KEYS if obs_keys is None else obs_keys)
        layout = getattr(sensors, "OBS_LAYOUT", None)
        normalisation: dict[str, Any] = {"applied_by": "drl_safety.env.sensors.flatten"}
        if layout is not None:
            normalisation["divisors"] = {k: float(layout[k][3]) for k in keys}

        def flatten(obs: Any) -> np.ndarray:
            return sensors.flatten(obs, keys)

        obs_dim = int(flatten(env.observation_space.sample()).shape[0])
        scfg = env.unwrapped.sensor_cfg  # type: ignore[attr-defined]
        try:
            mirror = sensors.mirror_map(keys, np.degrees(scfg.track_angles), scfg.focus_deg)
        except ConfigError:
            mirror = None
        return TrainingEnv(
            env,
            flatten,
            lambda a: a,
            obs_dim,
            2,
            keys,
            normalisation,
            ACTION_NAMES[action_mode],
            mirror,
            make,
            action_mode,
            dict(action_config or {}),
        )

    if shield:
        raise ConfigError("train", "train.shield", True, f"needs {ENV_ID}")
    env = gym.make(env_id, **env_options)
    obs_space, act_space = env.observation_space, env.action_space
    if not isinstance(obs_space, gym.spaces.Box) or not isinstance(act_space, gym.spaces.Box):
        env.close()
        raise ConfigError("--env-id", "env_id", env_id, "needs Box observation and action spaces")
    low = act_space.low.astype(np.float64)
    span = (act_space.high - act_space.low).astype(np.float64)

    def to_env_action(a: np.ndarray) -> np.ndarray:
        return (low + (a.astype(np.float64) + 1.0) * 0.5 * span).astype(act_space.dtype)

    return TrainingEnv(
        env,
        lambda o: np.asarray(o, dtype=np.float32).reshape(-1),
        to_env_action,
        int(np.prod(obs_space.shape)),
        int(np.prod(act_space.shape)),
        None,
        {"applied_by": None},
    )


# --------------------------------------------------------------------------- config
def load_run_config(path: Path | None, env_id: str) -> tuple[DDPGConfig, dict[str, Any]]:
    """DDPGConfig and env options from a TOML file with optional [ddpg] and [env] tables."""
    sumo = env_id == ENV_ID
    env_options = dict(SUMO_ENV_DEFAULTS) if sumo else {}
    ddpg_defaults = dict(SUMO_DDPG_DEFAULTS) if sumo else {}
    if path is None:
        return DDPGConfig.from_dict(ddpg_defaults, "SUMO_DDPG_DEFAULTS"), env_options
    source = str(path)
    data = read_toml(path)
    for key in data:
        if key not in ("ddpg", "env", "train"):
            raise ConfigError(
                source, key, data[key], "unknown table (known: [ddpg], [env], [train])"
            )
    for table in ("ddpg", "env", "train"):
        if not isinstance(data.get(table, {}), dict):
            raise ConfigError(source, table, data[table], "expected a table")
    config = DDPGConfig.from_dict({**ddpg_defaults, **data.get("ddpg", {})}, source, "ddpg.")
    env_options.update(data.get("env", {}))
    return config, env_options


def load_train_config(path: Path | None, overrides: Mapping[str, Any]) -> TrainConfig:
    """The ``[train]`` table of the --config file (if any) with the command line's
    ``overrides`` (flags given) on top, validated: an unknown preset is an error naming it."""
    table = read_toml(path).get("train", {}) if path is not None else {}
    data = {**table, **{k: v for k, v in overrides.items() if v is not None}}
    return TrainConfig.from_dict(data, str(path) if path is not None else "command line", "train.")


# --------------------------------------------------------------------------- logs
def open_log(path: Path, columns: Sequence[str], keep_until_step: int | None) -> AppendCsv:
    """The append-only CSV log at ``path``; on resume (``keep_until_step``) the rows logged
    after the checkpoint's step are dropped (kept rows keep their text, so a resumed log equals
    an unbroken one)."""
    log = AppendCsv(path, columns)
    if keep_until_step is not None:
        log.rewrite([r for r in log.rows if float(r["step"]) <= keep_until_step])
    return log


def _trailing_mean(values: np.ndarray, k: int) -> np.ndarray:
    """Mean of the finite values among the last ``k`` (NaN where there are none)."""
    finite = np.isfinite(values)
    sums = np.concatenate([[0.0], np.cumsum(np.where(finite, values, 0.0))])
    counts = np.concatenate([[0], np.cumsum(finite)])
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(idx - k, 0)
    n = counts[idx] - counts[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, (sums[idx] - sums[lo]) / n, np.nan)


def plot_training(rows: Sequence[Mapping[str, Any]], out: Path) -> None:
    """Write return.png and avg_q.png (against env steps) from the episode rows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = np.array([float(r["step"]) for r in rows])
    for column, ylabel, name in (
        ("return", "episode return", "return.png"),
        ("avg_q", "average Q", "avg_q.png"),
    ):
        values = np.array([float(r[column]) for r in rows])
        fig, ax = plt.subplots(figsize=(7, 4))
        ax.plot(
            steps,
            values,
            lw=0.8,
            alpha=0.6,
            marker="." if len(values) < 50 else None,
            label="per episode",
        )
        if len(values) >= 10:
            k = max(len(values) // 20, 5)
            smooth = _trailing_mean(values, k)
            ax.plot(steps, smooth, lw=1.5, label=f"mean of last {k}")
        ax.set_xlabel("env steps")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(loc="best")
        fig.tight_layout()
        with atomic_path(out / name) as tmp:
            fig.savefig(tmp, format="png", dpi=110)
        plt.close(fig)


# --------------------------------------------------------------------------- training
@dataclass
class TrainerState:
    """The trainer's part of a checkpoint (plain types only)."""

    env_id: str
    net: str
    env_options: dict[str, Any]
    seed: int
    episode: int = 0
    wall_s: float = 0.0
    episode_rng: str = ""  # json of the numpy generator state drawing env reset seeds
    next_eval_step: int = 0
    mirror: bool = False  # also store each transition's left-right mirror image
    best_eval_distance: float = -1.0  # [m] best mean distance of the fixed-start evaluation
    best_eval_step: int = -1
    save_buffer: bool = False
    between_episodes: bool = True
    command: str = ""
    # TrainConfig.to_dict() of the run; None (checkpoints of older runs): the paper preset on
    # --net. In road mode best_eval_distance holds the best mean validation score.
    train: dict[str, Any] | None = None
    road_seed: int = -1  # the generated training road in use (road mode)
    road_episodes: int = 0  # episodes on it so far

    @property
    def train_config(self) -> TrainConfig:
        if self.train is None:
            return TrainConfig(obs_preset="paper", roads="net")
        return TrainConfig.from_dict(self.train, "checkpoint trainer state")

    @property
    def road_mode(self) -> bool:
        return self.train_config.roads == "train"

    def env_net(self) -> str:
        """The network the env is on: the current training road in road mode, else --net."""
        if self.road_mode and self.road_seed >= 0:
            return self.train_config.road_net(self.road_seed)
        return self.net

    def to_dict(self) -> dict[str, Any]:
        return {"version": TRAINER_VERSION, **self.__dict__}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], source: str) -> TrainerState:
        if data.get("version") != TRAINER_VERSION:
            raise CheckpointError(
                f"{source}: trainer state version {data.get('version')!r} not supported "
                f"(expected {TRAINER_VERSION})"
            )
        fields = {k: v for k, v in data.items() if k != "version"}
        try:
            return cls(**fields)
        except TypeError as exc:
            raise CheckpointError(f"{source}: bad trainer state: {exc}") from exc


class _Interrupt:
    """SIGINT sets a flag (the loop saves and stops); a second SIGINT raises KeyboardInterrupt."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: Any = None

    def __enter__(self) -> _Interrupt:
        self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __exit__(self, *exc: object) -> None:
        signal.signal(signal.SIGINT, self._previous)


def _episode_seed(rng: np.random.Generator) -> int:
    return int(rng.integers(0, 2**31 - 1))


def _mean(total: float, n: int) -> float:
    return total / n if n else math.nan


def _finite_or_nan(x: Any) -> float:
    try:
        value = float(x)
    except (TypeError, ValueError):
        return math.nan
    return value if math.isfinite(value) else math.nan


def run_episode_eval(
    agent: DDPGAgent,
    tenv: TrainingEnv,
    seed: int,
    index: int = 0,
) -> tuple[float, int, float]:
    """One deterministic (noise-free) episode; nothing is stored. Returns (return, length, m).

    The SUMO env starts evaluation ``index`` from the fixed start of the route on lane
    ``index`` (modulo the lane count), never at random, so evaluations at different steps are
    comparable: a longer distance in the time limit is a better policy.
    """
    options = {"random_start": False, "ego_lane": index} if tenv.obs_keys is not None else None
    obs, _ = tenv.env.reset(seed=seed, options=options)
    x = tenv.flatten(obs)
    total, length = 0.0, 0
    while True:
        obs, reward, terminated, truncated, info = tenv.env.step(
            tenv.to_env_action(agent.act(x, explore=False))
        )
        x = tenv.flatten(obs)
        total += float(reward)
        length += 1
        if terminated or truncated:
            return total, length, _finite_or_nan(info.get("distance_m", math.nan))


# --------------------------------------------------------------------------- run options
@dataclass(frozen=True)
class RunOptions:
    """The command line, parsed once with its defaults resolved (see :func:`parse_options`)."""

    out: Path
    steps: int = DEFAULT_STEPS
    seed: int | None = None  # None: 0 for a new run; on resume, must match the checkpoint's
    net: str | None = None  # None: train_circuit (new run) or the checkpoint's
    env_id: str | None = None  # None: the SUMO env (new run) or the checkpoint's
    config: Path | None = None
    resume: bool = False
    checkpoint_every: int = 10_000
    save_buffer: bool = False
    export: Path | None = None
    eval_every: int = DEFAULT_EVAL_EVERY
    eval_episodes: int = DEFAULT_EVAL_EPISODES
    mirror: bool = False  # a new run's choice; a resumed run keeps the checkpoint's
    progress: bool = True
    argv: tuple[str, ...] = ()
    obs_preset: str | None = None  # None: the --config [train] table's, else "lane"
    action_mode: str | None = None  # None: the [train] table's, else "direct"
    roads: str | None = None  # None: the [train] table's, else train unless --net is given
    reward: str | None = None  # None: the [env] table's, else lane_limit
    seeds: range | None = None  # --seeds: independent runs in out/seed-<s>/ (multiseed)
    workers: int = 1
    backend: str = "local"
    test_laps: int = 1  # multiseed: laps of the goal evaluation on the test roads (0: none)
    test_seeds: range = range(20_000, 20_020)  # multiseed: the generated test circuits

    @property
    def train_overrides(self) -> dict[str, Any]:
        return {"obs_preset": self.obs_preset, "roads": self.roads, "action_mode": self.action_mode}

    @property
    def command(self) -> str:
        return shlex.join(["python", "-m", "drl_safety.train", *self.argv])


@dataclass
class Run:
    """What a fresh start or a resume hands to the :class:`Trainer`."""

    agent: DDPGAgent
    tenv: TrainingEnv
    state: TrainerState
    episode_rng: np.random.Generator  # draws the env reset seeds
    save_buffer: bool


def start_fresh(opts: RunOptions) -> Run:
    """A new agent and env from the options and the --config file; writes run.json."""
    ckpt_path = opts.out / CHECKPOINT_FILE
    if ckpt_path.exists():
        raise ConfigError(
            "--out", "out", str(opts.out), "already holds a checkpoint; use --resume or a new --out"
        )
    env_id = opts.env_id or ENV_ID
    seed = 0 if opts.seed is None else opts.seed
    config, env_options = load_run_config(opts.config, env_id)
    if opts.reward is not None:
        env_options["reward"] = opts.reward
    train_cfg = load_train_config(opts.config, opts.train_overrides)
    if train_cfg.roads is None:
        train_cfg = train_cfg.replace(roads="net" if opts.net or env_id != ENV_ID else "train")
    if train_cfg.roads == "train" and opts.net is not None:
        raise ConfigError("--net", "net", opts.net, "roads = 'train' draws its own roads")
    net = opts.net or "train_circuit"
    episode_rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(3)[2])
    state = TrainerState(env_id, net, dict(env_options), seed, command=opts.command)
    state.train = train_cfg.to_dict()
    if train_cfg.roads == "train":
        state.net = f"generated training roads {train_cfg.train_roads}"
        state.road_seed = _draw_road(episode_rng, train_cfg)
    keys = preset_keys(train_cfg.obs_preset) if env_id == ENV_ID else None
    if train_cfg.action_mode != "direct" and env_id != ENV_ID:
        raise ConfigError("--action-mode", "action_mode", train_cfg.action_mode, f"needs {ENV_ID}")
    tenv = make_env(
        env_id,
        state.env_net(),
        env_options,
        keys,
        train_cfg.action_mode,
        train_cfg.action_config,
        train_cfg.shield,
        train_cfg.intervention_penalty,
        train_cfg.shield_scope,
    )
    if opts.mirror and tenv.mirror is None:
        tenv.env.close()
        raise ConfigError("--mirror", "mirror", True, "this env has no left-right mirror image")
    agent = DDPGAgent(tenv.obs_dim, tenv.action_dim, config, seed=seed)
    state.mirror = opts.mirror
    run_info = {
        "command": opts.command,
        "env_id": env_id,
        "net": state.net,
        "train": state.train,
        "seed": seed,
        "env_options": env_options,
        "config": config.to_dict(),
        "mirror": state.mirror,
        "obs_dim": tenv.obs_dim,
        "obs_keys": tenv.obs_keys,
        "started": datetime.now().isoformat(timespec="seconds"),
    }
    atomic_write_text(opts.out / "run.json", json.dumps(run_info, indent=2) + "\n")
    return Run(agent, tenv, state, episode_rng, opts.save_buffer)


def resume(opts: RunOptions) -> Run:
    """Agent, trainer state and RNGs from the checkpoint in ``--out``; the options given must
    agree with it."""
    ckpt_path = opts.out / CHECKPOINT_FILE
    agent, extra = load_agent(ckpt_path)
    if "trainer" not in extra:
        raise CheckpointError(f"{ckpt_path}: missing keys: extra.trainer")
    state = TrainerState.from_dict(extra["trainer"], str(ckpt_path))
    for flag, given, stored in (
        ("--seed", opts.seed, state.seed),
        ("--net", opts.net, state.net),
        ("--env-id", opts.env_id, state.env_id),
    ):
        if given is not None and given != stored:
            raise ConfigError("--resume", flag, given, f"differs from the checkpoint's {stored!r}")
    if opts.config is not None:
        config, env_options = load_run_config(opts.config, state.env_id)
        if config != agent.config or env_options != state.env_options:
            raise ConfigError(
                str(opts.config),
                "<file>",
                None,
                "differs from the checkpoint's config; start a new --out to change it",
            )
    _check_resumed_train_config(opts, state)
    keys = preset_keys(state.train_config.obs_preset) if state.env_id == ENV_ID else None
    tcfg = state.train_config
    tenv = make_env(
        state.env_id,
        state.env_net(),
        state.env_options,
        keys,
        tcfg.action_mode,
        tcfg.action_config,
        tcfg.shield,
        tcfg.intervention_penalty,
        tcfg.shield_scope,
    )
    episode_rng = np.random.default_rng()
    episode_rng.bit_generator.state = json.loads(state.episode_rng)
    return Run(agent, tenv, state, episode_rng, state.save_buffer or opts.save_buffer)


def _draw_road(rng: np.random.Generator, cfg: TrainConfig) -> int:
    """A training road's seed, uniform over the configured training seeds."""
    seeds = cfg.train_seeds
    return int(seeds[int(rng.integers(0, len(seeds)))])


def _check_resumed_train_config(opts: RunOptions, state: TrainerState) -> None:
    """A [train] table or a flag given on resume must agree with the checkpoint's."""
    given = {k: v for k, v in opts.train_overrides.items() if v is not None}
    table = read_toml(opts.config).get("train", {}) if opts.config is not None else {}
    stored = state.train_config.to_dict()
    for key, value in {**table, **given}.items():
        if stored.get(key, value) != value:
            raise ConfigError(
                "--resume", f"train.{key}", value, f"differs from the checkpoint's {stored[key]!r}"
            )
    if opts.reward is not None and opts.reward != state.env_options.get("reward"):
        raise ConfigError(
            "--resume",
            "--reward",
            opts.reward,
            f"differs from the checkpoint's {state.env_options.get('reward')!r}",
        )


def check_dims(run: Run, source: Path) -> None:
    """Raise CheckpointError (closing the env) unless agent and env agree on the dimensions."""
    agent, tenv = run.agent, run.tenv
    if tenv.obs_dim != agent.obs_dim or tenv.action_dim != agent.action_dim:
        tenv.env.close()
        raise CheckpointError(
            f"{source}: agent dims (obs {agent.obs_dim}, action {agent.action_dim}) do not "
            f"match the env's (obs {tenv.obs_dim}, action {tenv.action_dim})"
        )


# --------------------------------------------------------------------------- the trainer
@dataclass
class EpisodeTally:
    """Sums over one training episode, turned into its episodes.csv row at the end."""

    ret: float = 0.0
    length: int = 0
    q_sum: float = 0.0
    actor_loss_sum: float = 0.0
    critic_loss_sum: float = 0.0
    n_updates: int = 0
    shield_steps: int = 0  # steps at which the training's shield changed the command

    def add(self, reward: float, stats: UpdateStats | None, shield_active: bool = False) -> None:
        self.ret += reward
        self.length += 1
        self.shield_steps += int(shield_active)
        if stats is not None:
            self.critic_loss_sum += stats.critic_loss
            self.actor_loss_sum += stats.actor_loss
            self.q_sum += stats.mean_q
            self.n_updates += 1

    def row(self, step: int, episode: int, distance_m: Any, wall_s: float) -> dict[str, Any]:
        return {
            "step": step,
            "episode": episode,
            "return": self.ret,
            "length": self.length,
            "distance_m": _finite_or_nan(distance_m),
            "avg_q": _mean(self.q_sum, self.n_updates),
            "actor_loss": _mean(self.actor_loss_sum, self.n_updates),
            "critic_loss": _mean(self.critic_loss_sum, self.n_updates),
            "wall_s": round(wall_s, 3),
        }


class Trainer:
    """The training loop of one run: act, observe, log episodes, evaluate, checkpoint, export."""

    def __init__(self, opts: RunOptions, run: Run) -> None:
        from tqdm import tqdm

        self.opts = opts
        self.agent, self.tenv, self.state = run.agent, run.tenv, run.state
        self.episode_rng = run.episode_rng
        self.save_buffer = run.save_buffer
        self.ckpt_path = opts.out / CHECKPOINT_FILE
        self._saved_at = -1  # env step of the last checkpoint written by this session
        self._wall_before = self.state.wall_s
        self._session_start = time.perf_counter()
        keep = self.agent.env_steps if opts.resume else None
        shielded = self.state.env_id == ENV_ID and self.state.train_config.shield
        episode_columns = CSV_COLUMNS + SHIELD_COLUMNS if shielded else CSV_COLUMNS
        self.episodes = open_log(opts.out / EPISODES_FILE, episode_columns, keep)
        self.evals: AppendCsv | None = None
        self.road_mode = self.state.road_mode
        columns = ROAD_EVAL_COLUMNS if self.road_mode else EVAL_COLUMNS
        if opts.eval_every or (opts.resume and (opts.out / EVAL_FILE).is_file()):
            self.evals = open_log(opts.out / EVAL_FILE, columns, keep)
        if not opts.eval_every and self.evals is not None:
            self.evals.close()  # only truncated to the checkpoint
            self.evals = None
        if opts.eval_every and self.state.next_eval_step == 0:
            self.state.next_eval_step = opts.eval_every
        self.bar = tqdm(
            total=opts.steps,
            initial=min(self.agent.env_steps, opts.steps),
            unit="step",
            dynamic_ncols=True,
            mininterval=1.0,
            disable=not opts.progress,
        )

    # ------------------------------------------------------------------ the loop
    def run(self) -> int:
        """Train to ``opts.steps``; returns 0 (done), 1 (diverged) or 130 (Ctrl-C)."""
        try:
            with _Interrupt() as interrupt:
                if not self._loop(interrupt):
                    return 130
            self._finish()
        except TrainingDivergedError as exc:
            self.bar.write(f"training diverged: {exc}\nlast good checkpoint kept: {self.ckpt_path}")
            return 1
        finally:
            self.close()
        return 0

    def _loop(self, interrupt: _Interrupt) -> bool:
        """Step the env and learn until ``opts.steps``; False when interrupted (checkpointed)."""
        agent, tenv, opts = self.agent, self.tenv, self.opts
        need_reset = True
        x = np.zeros(agent.obs_dim, np.float32)
        tally = EpisodeTally()
        while agent.env_steps < opts.steps:
            if need_reset:
                self._next_road()
                obs, _ = tenv.env.reset(seed=_episode_seed(self.episode_rng))
                x, tally, need_reset = tenv.flatten(obs), EpisodeTally(), False
                agent.reset_noise()
            action = agent.act(x)
            obs, reward, terminated, truncated, info = tenv.env.step(tenv.to_env_action(action))
            next_x = tenv.flatten(obs)
            stats = agent.observe(x, action, float(reward), next_x, bool(terminated))
            if self.state.mirror and tenv.mirror is not None:
                m_x, m_action, m_next_x = tenv.mirror_image(x, action, next_x)
                agent.store(m_x, m_action, float(reward), m_next_x, bool(terminated))
            x = next_x
            tally.add(float(reward), stats, bool(info.get("shield_active", False)))
            self.bar.update(1)
            if terminated or truncated:
                need_reset = True
                self._end_episode(tally, info)
            if opts.checkpoint_every and agent.env_steps % opts.checkpoint_every == 0:
                self.checkpoint(between_episodes=need_reset)
            if interrupt.requested:
                self.checkpoint(between_episodes=need_reset)
                self.bar.write(
                    f"interrupted at step {agent.env_steps}: checkpoint saved to {self.ckpt_path}"
                )
                return False
        self.checkpoint(between_episodes=need_reset)
        return True

    def _next_road(self) -> None:
        """In road mode, a fresh training road once the current one had its episodes."""
        state = self.state
        if not self.road_mode:
            return
        cfg = state.train_config
        if state.road_episodes >= cfg.episodes_per_road:
            state.road_seed = _draw_road(self.episode_rng, cfg)
            state.road_episodes = 0
            self.tenv.switch_net(state.env_net())

    def _end_episode(self, tally: EpisodeTally, info: Mapping[str, Any]) -> None:
        """Log the episode; evaluate when one is due."""
        self.state.episode += 1
        self.state.road_episodes += 1
        row = tally.row(
            self.agent.env_steps,
            self.state.episode,
            info.get("distance_m", math.nan),
            self.wall_s(),
        )
        if SHIELD_COLUMNS[0] in self.episodes.columns:
            row[SHIELD_COLUMNS[0]] = round(tally.shield_steps / max(tally.length, 1), 4)
        self.episodes.append(row)
        self.bar.set_postfix(ret=f"{tally.ret:.1f}", avg_q=f"{row['avg_q']:.2f}", refresh=False)
        if self.evals is not None and self.agent.env_steps >= self.state.next_eval_step:
            if self.road_mode:
                self._validate(self.evals)
            else:
                self._evaluate(self.evals)

    # ------------------------------------------------------------------ evaluation
    def _evaluate(self, log: AppendCsv) -> None:
        """Noise-free fixed-start episodes (one per start lane); keep the best policy."""
        agent, state = self.agent, self.state
        distances = []
        for k in range(self.opts.eval_episodes):
            seed = _episode_seed(self.episode_rng)
            ret, length, distance = run_episode_eval(agent, self.tenv, seed, k)
            distances.append(distance)
            log.append(
                {
                    "step": agent.env_steps,
                    "episode": state.episode,
                    "return": ret,
                    "length": length,
                    "distance_m": distance,
                    "wall_s": round(self.wall_s(), 3),
                }
            )
        mean_distance = float(np.mean(distances))
        self._keep_best(
            mean_distance, selected="best fixed-start evaluation", eval_distance_m=mean_distance
        )

    def _keep_best(self, value: float, **selection: Any) -> None:
        """Schedule the next evaluation; export the policy if ``value`` is the best so far."""
        agent, state = self.agent, self.state
        while state.next_eval_step <= agent.env_steps:
            state.next_eval_step += self.opts.eval_every
        if value > state.best_eval_distance:
            state.best_eval_distance = value
            state.best_eval_step = agent.env_steps
            self._export(self.opts.out / BEST_POLICY_DIR, **selection)

    def _validate(self, log: AppendCsv) -> None:
        """Road mode: one noise-free episode on each validation road (lane: road index modulo
        its lanes), scored by :func:`drl_safety.experiments.goal.episode_score`; the best mean
        score's policy is kept. The training env is rebuilt on its road afterwards."""
        from drl_safety.experiments.goal import drive, episode_score

        agent, state, tenv = self.agent, self.state, self.tenv
        cfg = state.train_config

        def act(obs: Any) -> np.ndarray:
            return tenv.to_env_action(agent.act(tenv.flatten(obs), explore=False))

        scores = []
        for i, road_seed in enumerate(cfg.validation_seeds):
            road = cfg.road_net(road_seed, validation=True)
            tenv.switch_net(
                road,
                shielded=False,
                random_start=False,
                max_steps=cfg.validation_max_steps,
                traffic=None,
            )
            base: Any = tenv.env.unwrapped
            lanes = len(base.road.edge_lanes[base.route.edges[0]])
            rec = drive(
                tenv.env,
                act,
                i % lanes,
                seed=_episode_seed(self.episode_rng),
                time_limit_completes=True,
            )
            score = episode_score(rec, cfg.validation_tie_break)
            scores.append(score)
            log.append(
                {
                    "step": agent.env_steps,
                    "episode": state.episode,
                    "road": f"generated:{road_seed}",
                    "lane": i % lanes,
                    "score": score,
                    **{k: rec[k] for k in ROAD_EVAL_COLUMNS[5:-1]},
                    "wall_s": round(self.wall_s(), 3),
                }
            )
        tenv.switch_net(state.env_net())
        mean_score = float(np.mean(scores))
        self._keep_best(
            mean_score,
            selected="best mean validation score",
            validation_score=mean_score,
            validation_roads=list(cfg.validation_seeds),
        )

    # ------------------------------------------------------------------ outputs
    def wall_s(self) -> float:
        """Training wall-clock over all sessions of the run [s]."""
        return self._wall_before + time.perf_counter() - self._session_start

    def checkpoint(self, between_episodes: bool) -> None:
        """Save the full training state (once per env step) and redraw the plots."""
        if self._saved_at == self.agent.env_steps:
            return
        self._saved_at = self.agent.env_steps
        state = self.state
        state.episode_rng = json.dumps(self.episode_rng.bit_generator.state)
        state.wall_s = self.wall_s()
        state.between_episodes = between_episodes
        state.save_buffer = self.save_buffer
        save_checkpoint(
            self.ckpt_path,
            self.agent,
            include_buffer=self.save_buffer,
            extra={"trainer": state.to_dict()},
        )
        if self.episodes.rows:
            plot_training(self.episodes.rows, self.opts.out)

    def _export(self, folder: Path, **selection: Any) -> None:
        """Export the actor with the run's facts and ``selection`` (why this policy)."""
        state = self.state
        meta = {
            "env_steps": self.agent.env_steps,
            "episodes": state.episode,
            "wall_s": round(self.wall_s(), 3),
            "seed": state.seed,
            "command": self.opts.command,
            "env_id": state.env_id,
            "net": state.net,
            "env_options": state.env_options,
            "train": state.train_config.to_dict(),
            "exported": datetime.now().isoformat(timespec="seconds"),
            **selection,
        }
        tenv = self.tenv
        export_policy(
            self.agent,
            folder,
            obs_keys=tenv.obs_keys,
            obs_normalisation=tenv.obs_normalisation,
            action_names=tenv.action_names,
            action_mode=tenv.action_mode,
            action_config=tenv.action_config,
            metadata=meta,
        )

    def _finish(self) -> None:
        """Export the final policy, copy the chosen one to ``--export`` and say where."""
        out, state = self.opts.out, self.state
        self._export(out / "policy", selected="final")
        chosen = out / BEST_POLICY_DIR if state.best_eval_step >= 0 else out / "policy"
        if self.opts.export:
            shutil.copytree(chosen, self.opts.export, dirs_exist_ok=True)
        what = (
            f"validation score {state.best_eval_distance:.2f}"
            if self.road_mode
            else f"{state.best_eval_distance:.0f} m"
        )
        best = (
            f"; best evaluation ({what} at step {state.best_eval_step}) in {out / BEST_POLICY_DIR}"
            if state.best_eval_step >= 0
            else ""
        )
        exported = f"; exported {chosen.name} to {self.opts.export}" if self.opts.export else ""
        self.bar.write(
            f"done: {self.agent.env_steps} steps, {state.episode} episodes, {self.wall_s():.0f} "
            f"s; final policy in {out / 'policy'}{best}{exported}"
        )

    def close(self) -> None:
        self.bar.close()
        self.episodes.close()
        if self.evals is not None:
            self.evals.close()
        self.tenv.env.close()


def train(opts: RunOptions) -> int:
    """Run (or resume) training as ``opts`` say; returns the exit status."""
    run = resume(opts) if opts.resume else start_fresh(opts)
    check_dims(run, opts.out / CHECKPOINT_FILE)
    return Trainer(opts, run).run()


# --------------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m drl_safety.train",
        description="Train the DDPG driving policy on an empty road (paper section 3.2.1).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Config TOML: a [ddpg] table of DDPGConfig fields (see drl_safety/agents/"
        "config.py) and an [env] table of env keyword arguments (SUMO defaults: "
        + ", ".join(f"{k}={v!r}" for k, v in SUMO_ENV_DEFAULTS.items())
        + ").",
    )
    parser.add_argument(
        "--net",
        default=None,
        help="road network: builtin name or .net.xml path (default train_circuit)",
    )
    parser.add_argument(
        "--steps",
        type=int,
        default=None,
        help="total env steps to train to (a resumed run continues up to it)",
    )
    parser.add_argument("--seed", type=int, default=None, help="seed of agent and env (default 0)")
    parser.add_argument(
        "--out", default=None, help="output folder (default runs/ddpg-<time>-s<seed>)"
    )
    parser.add_argument("--config", default=None, help="TOML with [ddpg] and [env] tables")
    parser.add_argument(
        "--resume", action="store_true", help="continue from the checkpoint in --out"
    )
    parser.add_argument(
        "--checkpoint-every",
        type=int,
        default=10_000,
        help="env steps between checkpoints (0: only at the end)",
    )
    parser.add_argument(
        "--save-buffer",
        action="store_true",
        help="store the replay buffer in checkpoints (exact resume; large)",
    )
    _add_export_eval_and_env_arguments(parser)
    return parser


def _add_export_eval_and_env_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--export",
        default=None,
        help="also copy the policy here (e.g. drl_safety/policies/default): the best "
        "fixed-start evaluation when --eval-every is set, else the final one",
    )
    parser.add_argument(
        "--eval-every",
        type=int,
        default=None,
        help="env steps between noise-free fixed-start evaluations (0: none; default "
        f"{DEFAULT_EVAL_EVERY} on the SUMO env, 0 otherwise)",
    )
    parser.add_argument(
        "--mirror",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="also learn from each transition's left-right mirror image (the same physics on "
        "the mirror-image road, against the training track's left-turn bias; SUMO env with a "
        "symmetric fan). Off by default: over two seeds it did not change how often the policy "
        "generalised to test_circuit (README, Training)",
    )
    parser.add_argument(
        "--eval-episodes",
        type=int,
        default=None,
        help=f"episodes per evaluation, one per start lane (default "
        f"{DEFAULT_EVAL_EPISODES} on the SUMO env, 1 otherwise)",
    )
    parser.add_argument(
        "--env-id",
        default=None,
        help=f"gymnasium id to train on (default {ENV_ID}); any env with Box "
        "observation and action spaces, e.g. Pendulum-v1",
    )
    parser.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="show a tqdm progress bar",
    )
    _add_learner_and_seed_arguments(parser)


def _add_learner_and_seed_arguments(parser: argparse.ArgumentParser) -> None:
    from drl_safety.env.config import REWARDS
    from drl_safety.env.presets import OBS_PRESETS

    parser.add_argument(
        "--obs-preset",
        choices=sorted(OBS_PRESETS),
        default=None,
        help="the learner's inputs: lane (default: the paper's plus lane offset, heading "
        "error, width, limit, curvature ahead) or paper (the paper's 33)",
    )
    parser.add_argument(
        "--action-mode",
        choices=("direct", "lat_accel_speed"),
        default=None,
        help="what the actor's outputs mean: direct (default, the paper's steering and "
        "throttle/brake) or lat_accel_speed (lateral acceleration and target speed over the "
        "limit; drl_safety.controllers.commands)",
    )
    parser.add_argument(
        "--roads",
        choices=("net", "train"),
        default=None,
        help="train: a fresh generated training road every few episodes, validation on the "
        "generated validation roads (default unless --net is given); net: --net only",
    )
    parser.add_argument(
        "--reward", choices=REWARDS, default=None, help="the env's reward (default lane_limit)"
    )
    parser.add_argument(
        "--seeds",
        default=None,
        help="independent seeds 'A-B' or 'A', each in --out/seed-<s>/ (resumable), with a "
        "summary table and the spread of Figure 5 in --out",
    )
    parser.add_argument("--workers", type=int, default=1, help="with --seeds: runs at a time")
    parser.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="with --seeds: processes or Ray",
    )
    parser.add_argument(
        "--test-seeds",
        default="20000-20019",
        help="with --seeds: the generated test circuits of each seed's goal evaluation",
    )
    parser.add_argument(
        "--test-laps",
        type=int,
        default=1,
        help="with --seeds: laps of each seed's goal evaluation on the test roads (0: none)",
    )


def parse_options(argv: Sequence[str] | None = None) -> RunOptions:
    """The command line as :class:`RunOptions` (defaults resolved; bad values exit 2)."""
    argv = tuple(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    sumo = args.env_id in (None, ENV_ID)
    steps = DEFAULT_STEPS if args.steps is None else args.steps
    eval_every = args.eval_every
    if eval_every is None:
        eval_every = DEFAULT_EVAL_EVERY if sumo else 0
    eval_episodes = args.eval_episodes
    if eval_episodes is None:
        eval_episodes = DEFAULT_EVAL_EPISODES if sumo else 1
    for flag, value, least in (
        ("--steps", steps, 1),
        ("--checkpoint-every", args.checkpoint_every, 0),
        ("--eval-every", eval_every, 0),
        ("--eval-episodes", eval_episodes, 1),
    ):
        if value < least:
            parser.error(f"{flag} must be positive")
    seeds = None
    if args.seeds is not None:
        from drl_safety.world.road_generator import parse_seeds

        try:
            seeds = parse_seeds(args.seeds)
        except ValueError as exc:
            parser.error(f"--seeds: {exc}")
        if args.seed is not None:
            parser.error("--seeds and --seed exclude each other")
    test_seeds = _test_seeds(parser, args.test_seeds)
    if args.workers < 1 or args.test_laps < 0:
        parser.error("--workers must be >= 1 and --test-laps >= 0")
    out = args.out
    if out is None:
        if args.resume or seeds is not None:
            parser.error("--resume and --seeds need --out")
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        out = f"runs/ddpg-{stamp}-s{0 if args.seed is None else args.seed}"
    return RunOptions(
        out=Path(out),
        steps=steps,
        seed=args.seed,
        net=args.net,
        env_id=args.env_id,
        config=None if args.config is None else Path(args.config),
        resume=args.resume,
        checkpoint_every=args.checkpoint_every,
        save_buffer=args.save_buffer,
        export=None if args.export is None else Path(args.export),
        eval_every=eval_every,
        eval_episodes=eval_episodes,
        mirror=bool(args.mirror),
        progress=args.progress,
        argv=argv,
        obs_preset=args.obs_preset,
        action_mode=args.action_mode,
        roads=args.roads,
        reward=args.reward,
        seeds=seeds,
        workers=args.workers,
        backend=args.backend,
        test_laps=args.test_laps,
        test_seeds=test_seeds,
    )


def _test_seeds(parser: argparse.ArgumentParser, text: str) -> range:
    """--test-seeds: a range inside the test split (exits 2 naming it otherwise)."""
    from drl_safety.world.road_generator import parse_seeds, split_of

    try:
        seeds = parse_seeds(text)
    except ValueError as exc:
        parser.error(f"--test-seeds: {exc}")
    if split_of(seeds[0]) != "test" or split_of(seeds[-1]) != "test":
        parser.error(f"--test-seeds {text!r}: not inside the test split (20000-20999)")
    return seeds


def main(argv: Sequence[str] | None = None) -> int:
    """Parse arguments and train; returns the exit status (0 done, 1 diverged, 130 Ctrl-C)."""
    opts = parse_options(argv)
    if opts.seeds is not None:
        from drl_safety.experiments.multiseed import train_seeds

        return train_seeds(opts)
    return train(opts)
