"""DDPG hyper-parameters: one frozen dataclass whose fields carry their help text.

Defaults follow the paper (section 4.1: actor and critic 400-300, actor lr 1e-4, critic lr 1e-3,
gamma 0.99, minibatch 64) and, where the paper is silent, Lillicrap et al. 2016 (tau 1e-3,
Ornstein-Uhlenbeck noise theta 0.15 / sigma 0.2, final layers initialised uniform +-3e-3, the
action entering the critic at its second layer).

:func:`config_from_dict` and :func:`load_config` build a validated :class:`DDPGConfig` from a
mapping or a TOML file; unknown keys, wrong types and non-finite numbers raise
:class:`~drl_safety.errors.ConfigError` naming the source, the key path and the value.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from drl_safety.errors import ConfigError

NoiseType = Literal["ou", "gaussian", "none"]
PerAction = float | tuple[float, ...]
"""A scalar applied to every action dimension, or one value per dimension (steering, accel)."""


@dataclass(frozen=True)
class DDPGConfig:
    """Every DDPG hyper-parameter, with the paper's values as defaults."""

    # networks
    actor_hidden: tuple[int, ...] = field(
        default=(400, 300),
        metadata={
            "help": "actor hidden layer widths (ReLU); output layer is tanh (paper: 400-300)"
        },
    )
    critic_hidden: tuple[int, ...] = field(
        default=(400, 300),
        metadata={
            "help": "critic hidden layer widths (ReLU); output is one Q value (paper: 400-300)"
        },
    )
    critic_action_layer: int = field(
        default=1,
        metadata={
            "help": "index of the critic hidden layer whose input the action joins; 1 = the second "
            "layer as in Lillicrap et al., 0 = concatenated with the observation at the input"
        },
    )
    final_init: float = field(
        default=3e-3,
        metadata={
            "help": "final layers of actor and critic start uniform in [-final_init, final_init] "
            "(Lillicrap); hidden layers use uniform +-1/sqrt(fan_in)"
        },
    )
    # optimisation
    actor_lr: float = field(default=1e-4, metadata={"help": "actor Adam learning rate (paper)"})
    critic_lr: float = field(default=1e-3, metadata={"help": "critic Adam learning rate (paper)"})
    critic_weight_decay: float = field(
        default=0.0,
        metadata={
            "help": "L2 weight decay of the critic (Adam weight_decay). Lillicrap used 1e-2; it "
            "pulls Q towards 0 and slows reaching returns ~100 (paper Fig 5), so default 0"
        },
    )
    gamma: float = field(default=0.99, metadata={"help": "discount factor (paper)"})
    tau: float = field(
        default=1e-3, metadata={"help": "target network soft-update rate (Lillicrap)"}
    )
    batch_size: int = field(default=64, metadata={"help": "minibatch size (paper)"})
    max_grad_norm: float = field(
        default=0.0,
        metadata={"help": "clip actor and critic gradients to this global norm; 0 disables"},
    )
    reward_scale: float = field(
        default=1.0,
        metadata={
            "help": "rewards are multiplied by this before storage (the paper divides its TORCS "
            "reward by 150 to keep one step in [0, 2]); Q values are in scaled units"
        },
    )
    # replay and schedule
    buffer_size: int = field(
        default=1_000_000,
        metadata={
            "help": "replay capacity in transitions (Lillicrap 1e6); memory is allocated lazily, "
            "about (2*obs_dim + action_dim + 2) * 4 bytes per stored transition"
        },
    )
    learning_starts: int = field(
        default=1000,
        metadata={"help": "env steps collected before the first gradient update"},
    )
    train_freq: int = field(
        default=1, metadata={"help": "run gradient updates every train_freq env steps"}
    )
    gradient_steps: int = field(
        default=1, metadata={"help": "gradient updates per training round (every train_freq steps)"}
    )
    warmup_random_actions: bool = field(
        default=False,
        metadata={
            "help": "act uniformly at random until learning_starts (SB3 style) instead of "
            "actor + noise (paper/Lillicrap)"
        },
    )
    # exploration noise
    noise_type: NoiseType = field(
        default="ou",
        metadata={"help": "exploration noise: 'ou' (Ornstein-Uhlenbeck), 'gaussian' or 'none'"},
    )
    noise_theta: PerAction = field(
        default=0.15,
        metadata={"help": "OU mean-reversion rate [1/s of noise time]; scalar or per action dim"},
    )
    noise_sigma: PerAction = field(
        default=0.2,
        metadata={"help": "OU diffusion / Gaussian std; scalar or per action dim"},
    )
    noise_mean: PerAction = field(
        default=0.0,
        metadata={
            "help": "long-run noise mean; scalar or per action dim, e.g. [0.0, 0.3] biases "
            "acceleration positive early on (common in TORCS DDPG; paper: plain OU, 0)"
        },
    )
    noise_dt: float = field(
        default=1.0, metadata={"help": "OU time step (Lillicrap: 1; OpenAI baselines: 1e-2)"}
    )
    noise_scale_initial: float = field(
        default=1.0, metadata={"help": "noise multiplier at env step 0"}
    )
    noise_scale_final: float = field(
        default=1.0, metadata={"help": "noise multiplier after noise_decay_steps env steps"}
    )
    noise_decay_steps: int = field(
        default=0,
        metadata={
            "help": "linear decay of the noise multiplier over this many steps; 0 = constant"
        },
    )
    # compute
    torch_threads: int = field(
        default=1,
        metadata={
            "help": "torch intra-op threads; 0 leaves torch's default. 1: with 2 threads on a "
            "2-core machine whose other core is busy (the env, other jobs), updates ran 10-20x "
            "slower (OpenMP threads wait for each other; benchmarks/ddpg_update.py)"
        },
    )
    flush_denormal: bool = field(
        default=True,
        metadata={
            "help": "torch.set_flush_denormal(True): subnormal floats in small weights made "
            "updates ~4x slower on x86 CPUs"
        },
    )
    compile: bool = field(
        default=False,
        metadata={
            "help": "torch.compile the forward passes used for acting and critic targets "
            "(needs a C++ compiler; ~30 s to compile; the hand-written training passes are not "
            "compiled; off by default)"
        },
    )

    def __post_init__(self) -> None:
        validate_config(self, source="DDPGConfig")

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of TOML/JSON types (tuples become lists)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    def replace(self, **changes: Any) -> DDPGConfig:
        """A copy with some fields changed (validated)."""
        return config_from_dict({**self.to_dict(), **changes}, source="DDPGConfig.replace")


def _per_action(value: PerAction, action_dim: int, name: str) -> tuple[float, ...]:
    if isinstance(value, tuple):
        if len(value) != action_dim:
            raise ConfigError(
                "DDPGConfig", name, value, f"needs 1 or {action_dim} values (one per action dim)"
            )
        return value
    return (float(value),) * action_dim


def per_action(config: DDPGConfig, name: str, action_dim: int) -> tuple[float, ...]:
    """The per-action-dimension tuple of a scalar-or-tuple noise field."""
    return _per_action(getattr(config, name), action_dim, name)


_HINTS: dict[str, Any] = {}


def _hints() -> dict[str, Any]:
    if not _HINTS:
        _HINTS.update(typing.get_type_hints(DDPGConfig))
    return _HINTS


def _check_scalar(kind: type, value: Any) -> bool:
    if kind is bool:
        return isinstance(value, bool)
    if kind is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if kind is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if kind is str:
        return isinstance(value, str)
    raise TypeError(kind)


def _coerce(hint: Any, value: Any) -> tuple[bool, Any]:
    """(ok, coerced value) for a value against a field's type hint."""
    origin = typing.get_origin(hint)
    if origin is Literal:
        return value in typing.get_args(hint) and isinstance(value, str), value
    if origin in (types.UnionType, typing.Union):
        for arm in typing.get_args(hint):
            ok, coerced = _coerce(arm, value)
            if ok:
                return True, coerced
        return False, value
    if origin is tuple:
        (item, _ellipsis) = typing.get_args(hint)
        if not isinstance(value, list | tuple) or len(value) == 0:
            return False, value
        coerced_items = []
        for v in value:
            ok, c = _coerce(item, v)
            if not ok:
                return False, value
            coerced_items.append(c)
        return True, tuple(coerced_items)
    if _check_scalar(hint, value):
        return True, float(value) if hint is float else value
    return False, value


def _finite(value: Any) -> bool:
    if isinstance(value, tuple):
        return all(_finite(v) for v in value)
    if isinstance(value, float):
        return math.isfinite(value)
    return True


def validate_config(config: DDPGConfig, source: str) -> None:
    """Raise ConfigError unless every field has its declared type and a sensible value."""
    hints = _hints()
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        ok, coerced = _coerce(hints[f.name], value)
        if not ok:
            raise ConfigError(source, f.name, value, f"expected {_describe(hints[f.name])}")
        if not _finite(coerced):
            raise ConfigError(source, f.name, value, "must be finite")
        if coerced != value or type(coerced) is not type(value):
            object.__setattr__(config, f.name, coerced)

    def need(cond: bool, name: str, reason: str) -> None:
        if not cond:
            raise ConfigError(source, name, getattr(config, name), reason)

    for name in ("actor_hidden", "critic_hidden"):
        need(all(w > 0 for w in getattr(config, name)), name, "layer widths must be > 0")
    need(
        0 <= config.critic_action_layer < len(config.critic_hidden),
        "critic_action_layer",
        f"must be in [0, {len(config.critic_hidden) - 1}] (a critic hidden layer index)",
    )
    for name in ("actor_lr", "critic_lr", "final_init", "noise_dt"):
        need(getattr(config, name) > 0, name, "must be > 0")
    need(0.0 <= config.gamma <= 1.0, "gamma", "must be in [0, 1]")
    need(0.0 < config.tau <= 1.0, "tau", "must be in (0, 1]")
    for name in ("batch_size", "buffer_size", "train_freq", "gradient_steps"):
        need(getattr(config, name) >= 1, name, "must be >= 1")
    need(config.buffer_size >= config.batch_size, "buffer_size", "must be >= batch_size")
    for name in (
        "learning_starts",
        "noise_decay_steps",
        "torch_threads",
        "critic_weight_decay",
        "max_grad_norm",
        "noise_scale_initial",
        "noise_scale_final",
    ):
        need(getattr(config, name) >= 0, name, "must be >= 0")
    for name in ("noise_theta", "noise_sigma"):
        value = getattr(config, name)
        need(all(v >= 0 for v in (value if isinstance(value, tuple) else (value,))), name, ">= 0")


def _describe(hint: Any) -> str:
    origin = typing.get_origin(hint)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(hint))
    if origin in (types.UnionType, typing.Union):
        return " or ".join(_describe(a) for a in typing.get_args(hint))
    if origin is tuple:
        return f"a non-empty list of {_describe(typing.get_args(hint)[0])}"
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string"}[hint]


def config_from_dict(data: Mapping[str, Any], source: str = "<dict>") -> DDPGConfig:
    """Build a DDPGConfig from a mapping of field name -> value (unset fields keep defaults).

    Raises:
        ConfigError: an unknown key, a value of the wrong type, a non-finite number or an
            out-of-range value; the message names ``source``, the key and the value.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(source, "<root>", data, "expected a table of DDPGConfig fields")
    names = {f.name for f in dataclasses.fields(DDPGConfig)}
    for key in data:
        if key not in names:
            raise ConfigError(
                source,
                str(key),
                data[key],
                f"unknown DDPG option (known: {', '.join(sorted(names))})",
            )
    hints = _hints()
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        ok, coerced = _coerce(hints[key], value)
        if not ok:
            raise ConfigError(source, key, value, f"expected {_describe(hints[key])}")
        kwargs[key] = coerced
    try:
        return DDPGConfig(**kwargs)
    except ConfigError as exc:
        raise ConfigError(source, exc.key_path, exc.value, exc.reason) from None


def load_config(path: str | Path, table: str | None = None) -> DDPGConfig:
    """Read a DDPGConfig from a TOML file (optionally from one of its tables, e.g. "ddpg").

    Raises:
        ConfigError: the file is unreadable or not TOML, or holds invalid options.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(str(path), "<file>", None, f"cannot read: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(path), "<file>", None, f"invalid TOML: {exc}") from exc
    if table is not None:
        section = data.get(table, {})
        if not isinstance(section, dict):
            raise ConfigError(str(path), table, section, "expected a table")
        return config_from_dict(section, source=f"{path} [{table}]")
    return config_from_dict(data, source=str(path))


def config_help() -> str:
    """A text table of every field, its default and its help (for --help epilogs)."""
    lines = []
    for f in dataclasses.fields(DDPGConfig):
        lines.append(f"  {f.name} = {f.default!r}\n      {f.metadata.get('help', '')}")
    return "\n".join(lines)
