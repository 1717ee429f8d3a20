"""DDPG hyper-parameters: one frozen :class:`~drl_safety.config.Config` dataclass whose fields
declare their help text and bounds once.

Defaults follow the paper (section 4.1: actor and critic 400-300, actor lr 1e-4, critic lr 1e-3,
gamma 0.99, minibatch 64) and, where the paper is silent, Lillicrap et al. 2016 (tau 1e-3,
Ornstein-Uhlenbeck noise theta 0.15 / sigma 0.2, final layers initialised uniform +-3e-3, the
action entering the critic at its second layer).

``DDPGConfig.from_dict(mapping, source, key_prefix)`` and ``DDPGConfig.load_toml(path, "ddpg")``
build a validated config (:mod:`drl_safety.config`); unknown keys, wrong types, non-finite or
out-of-bounds numbers raise :class:`~drl_safety.errors.ConfigError` naming the source, the key
path and the value. ``DDPGConfig.help_text()`` lists every field.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from drl_safety.config import Config, param
from drl_safety.errors import ConfigError

NoiseType = Literal["ou", "gaussian", "none"]
PerAction = float | tuple[float, ...]
"""A scalar applied to every action dimension, or one value per dimension (steering, accel)."""


@dataclass(frozen=True)
class DDPGConfig(Config):
    """Every DDPG hyper-parameter, with the paper's values as defaults."""

    # networks
    actor_hidden: tuple[int, ...] = param(
        (400, 300),
        gt=0,
        help="actor hidden layer widths (ReLU); output layer is tanh (paper: 400-300)",
    )
    critic_hidden: tuple[int, ...] = param(
        (400, 300),
        gt=0,
        help="critic hidden layer widths (ReLU); output is one Q value (paper: 400-300)",
    )
    critic_action_layer: int = param(
        1,
        ge=0,
        help="index of the critic hidden layer whose input the action joins; 1 = the second "
        "layer as in Lillicrap et al., 0 = concatenated with the observation at the input",
    )
    final_init: float = param(
        3e-3,
        gt=0.0,
        help="final layers of actor and critic start uniform in [-final_init, final_init] "
        "(Lillicrap); hidden layers use uniform +-1/sqrt(fan_in)",
    )
    # optimisation
    actor_lr: float = param(1e-4, gt=0.0, help="actor Adam learning rate (paper)")
    critic_lr: float = param(1e-3, gt=0.0, help="critic Adam learning rate (paper)")
    critic_weight_decay: float = param(
        0.0,
        ge=0.0,
        help="L2 weight decay of the critic (Adam weight_decay). Lillicrap used 1e-2; it "
        "pulls Q towards 0 and slows reaching returns ~100 (paper Fig 5), so default 0",
    )
    gamma: float = param(0.99, ge=0.0, le=1.0, help="discount factor (paper)")
    tau: float = param(1e-3, gt=0.0, le=1.0, help="target network soft-update rate (Lillicrap)")
    batch_size: int = param(64, ge=1, help="minibatch size (paper)")
    max_grad_norm: float = param(
        0.0, ge=0.0, help="clip actor and critic gradients to this global norm; 0 disables"
    )
    reward_scale: float = param(
        1.0,
        help="rewards are multiplied by this before storage (the paper divides its TORCS "
        "reward by 150 to keep one step in [0, 2]); Q values are in scaled units",
    )
    # TD3's three fixes (Fujimoto, van Hoof, Meger 2018), each off by default (the paper's DDPG)
    twin_critics: bool = param(
        False,
        help="TD3 clipped double Q: two critics, the target is the smaller of their target "
        "values (against DDPG's overestimation)",
    )
    policy_delay: int = param(
        1, ge=1, help="TD3: the actor and the targets update every policy_delay critic updates"
    )
    target_noise: float = param(
        0.0,
        ge=0.0,
        help="TD3 target policy smoothing: std of the Gaussian noise added to mu'(s') in the "
        "critic target (Fujimoto: 0.2); 0: none",
    )
    target_noise_clip: float = param(
        0.5, gt=0.0, help="TD3: the target policy noise is clipped to +-this (Fujimoto: 0.5)"
    )
    # replay and schedule
    buffer_size: int = param(
        1_000_000,
        ge=1,
        unit="transitions",
        help="replay capacity (Lillicrap 1e6); memory is allocated lazily, about "
        "(2*obs_dim + action_dim + 2) * 4 bytes per stored transition",
    )
    learning_starts: int = param(
        1000, ge=0, unit="env steps", help="env steps collected before the first gradient update"
    )
    train_freq: int = param(1, ge=1, help="run gradient updates every train_freq env steps")
    gradient_steps: int = param(
        1, ge=1, help="gradient updates per training round (every train_freq steps)"
    )
    warmup_random_actions: bool = param(
        False,
        help="act uniformly at random until learning_starts (SB3 style) instead of "
        "actor + noise (paper/Lillicrap)",
    )
    # exploration noise
    noise_type: NoiseType = param(
        "ou", help="exploration noise: 'ou' (Ornstein-Uhlenbeck), 'gaussian' or 'none'"
    )
    noise_theta: PerAction = param(
        0.15,
        ge=0.0,
        unit="1/s of noise time",
        help="OU mean-reversion rate; scalar or per action dim",
    )
    noise_sigma: PerAction = param(
        0.2, ge=0.0, help="OU diffusion / Gaussian std; scalar or per action dim"
    )
    noise_mean: PerAction = param(
        0.0,
        help="long-run noise mean; scalar or per action dim, e.g. [0.0, 0.3] biases "
        "acceleration positive early on (common in TORCS DDPG; paper: plain OU, 0)",
    )
    noise_dt: float = param(1.0, gt=0.0, help="OU time step (Lillicrap: 1; OpenAI baselines: 1e-2)")
    noise_scale_initial: float = param(1.0, ge=0.0, help="noise multiplier at env step 0")
    noise_scale_final: float = param(
        1.0, ge=0.0, help="noise multiplier after noise_decay_steps env steps"
    )
    noise_decay_steps: int = param(
        0, ge=0, help="linear decay of the noise multiplier over this many steps; 0 = constant"
    )
    # compute
    torch_threads: int = param(
        1,
        ge=0,
        help="torch intra-op threads; 0 leaves torch's default. 1: with 2 threads on a "
        "2-core machine whose other core is busy (the env, other jobs), updates ran 10-20x "
        "slower (OpenMP threads wait for each other; benchmarks/ddpg_update.py)",
    )
    flush_denormal: bool = param(
        True,
        help="torch.set_flush_denormal(True): subnormal floats in small weights made "
        "updates ~4x slower on x86 CPUs",
    )
    compile: bool = param(
        False,
        help="torch.compile the forward passes used for acting and critic targets "
        "(needs a C++ compiler; ~30 s to compile; off by default)",
    )

    def check(self) -> None:
        if self.critic_action_layer >= len(self.critic_hidden):
            raise self.fail(
                "critic_action_layer",
                f"must be in [0, {len(self.critic_hidden) - 1}] (a critic hidden layer index)",
            )
        if self.buffer_size < self.batch_size:
            raise self.fail("buffer_size", f"must be >= batch_size ({self.batch_size})")


def per_action(config: DDPGConfig, name: str, action_dim: int) -> tuple[float, ...]:
    """The per-action-dimension tuple of a scalar-or-tuple noise field."""
    value = getattr(config, name)
    if not isinstance(value, tuple):
        return (float(value),) * action_dim
    if len(value) != action_dim:
        raise ConfigError(
            "DDPGConfig", name, value, f"needs 1 or {action_dim} values (one per action dim)"
        )
    return value
