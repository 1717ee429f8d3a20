"""Validated, frozen configuration of the safety-based controllers (paper Table 1 defaults).

Every field carries its unit and its default. All numeric fields are coerced to ``float`` and
checked in ``__post_init__``; a bad value raises :class:`drl_safety.errors.ConfigError` naming the
source, the key and the value. ``from_dict`` builds a config from a plain mapping (a scenario TOML
table such as ``[controller] alpha = 0.4``) and rejects unknown keys.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Self

from drl_safety.errors import ConfigError

#: Range of the opponent sensor [m]: a sector reads exactly this when nobody is within it.
OPPONENT_SENSOR_RANGE_M = 200.0

#: Tolerance on ``alpha + beta + gamma == 1`` (paper eq 13).
WEIGHT_SUM_TOL = 1e-6


def _is_number(value: object) -> bool:
    """True for int/float values other than bool."""
    return isinstance(value, int | float) and not isinstance(value, bool)


class _ConfigBase:
    """Shared coercion, validation helpers and ``from_dict`` for the frozen config dataclasses."""

    #: Fields that may be ``None`` (meaning "not set").
    _OPTIONAL: ClassVar[frozenset[str]] = frozenset()
    _FLAGS: ClassVar[frozenset[str]] = frozenset()  # boolean fields

    def _coerce_numbers(self) -> None:
        """Check every field is a finite number (or None where optional) and store it as float."""
        source = type(self).__name__
        for field in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, field.name)
            if value is None and field.name in self._OPTIONAL:
                continue
            if field.name in self._FLAGS:
                if not isinstance(value, bool):
                    raise ConfigError(source, field.name, value, "must be true or false")
                continue
            if not _is_number(value):
                raise ConfigError(source, field.name, value, "must be a number")
            if not math.isfinite(value):
                raise ConfigError(source, field.name, value, "must be finite")
            object.__setattr__(self, field.name, float(value))

    def _check(self, key: str, ok: bool, reason: str) -> None:
        """Raise ConfigError for field ``key`` unless ``ok``."""
        if not ok:
            raise ConfigError(type(self).__name__, key, getattr(self, key), reason)

    @classmethod
    def from_dict(
        cls, d: Mapping[str, Any], source: str | None = None, key_prefix: str = ""
    ) -> Self:
        """Build the config from a mapping of field name -> value; absent keys keep defaults.

        ``source`` names the origin in error messages (default: the class name), ``key_prefix``
        is prepended to key paths (e.g. ``"controller."`` for a TOML table). Unknown keys and
        invalid values raise ConfigError.
        """
        src = cls.__name__ if source is None else source
        if not isinstance(d, Mapping):
            raise ConfigError(src, key_prefix.rstrip(".") or "<root>", d, "must be a table/mapping")
        names = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
        for key in d:
            if key not in names:
                raise ConfigError(
                    src,
                    f"{key_prefix}{key}",
                    d[key],
                    f"unknown key; valid keys: {', '.join(names)}",
                )
        try:
            return cls(**d)
        except ConfigError as err:
            raise ConfigError(src, f"{key_prefix}{err.key_path}", err.value, err.reason) from None


@dataclass(frozen=True)
class ApfConfig(_ConfigBase):
    """Repulsive artificial potential field (paper eqs 16-19, Table 1).

    k_fx: steering gain on the lateral force [command * m^eta] (Table 1: 20).
    k_fy: acceleration gain on the longitudinal force [command * m^eta] (Table 1: 10).
    eta: distance exponent of the repulsion [-] (Table 1: 1.5).
    d_min_m: distances are clamped to at least this [m] so the force stays finite at contact.
    active_range_m: sectors reading >= this [m] contribute nothing; at most the sensor range
        (200 m) so that the "no opponent" reading 200 never counts as an opponent.
    """

    k_fx: float = 20.0
    k_fy: float = 10.0
    eta: float = 1.5
    d_min_m: float = 1.0
    active_range_m: float = OPPONENT_SENSOR_RANGE_M

    def __post_init__(self) -> None:
        """Coerce to float and validate."""
        self._coerce_numbers()
        self._check("k_fx", self.k_fx >= 0.0, "must be >= 0")
        self._check("k_fy", self.k_fy >= 0.0, "must be >= 0")
        self._check("eta", self.eta > 0.0, "must be > 0")
        self._check("d_min_m", self.d_min_m > 0.0, "must be > 0 m")
        self._check(
            "active_range_m",
            self.d_min_m < self.active_range_m <= OPPONENT_SENSOR_RANGE_M,
            f"must be in (d_min_m, {OPPONENT_SENSOR_RANGE_M:g}] m",
        )


@dataclass(frozen=True)
class TrackingConfig(_ConfigBase):
    """Lane-centre path tracking (paper eq 20, Table 1) plus the speed rule for tau_p.

    eta_1: heading-error gain [command / rad] (Table 1: 3.18).
    eta_2: lateral-error gain [command per unit of e] (Table 1: 2).
    e_scale_m: reference half-width [m]; e = -laneOffset / e_scale_m (see tracking.py for why 7).
    k_v: speed-error gain [-]; tau_p = k_v * (v_target - v) / max(v_target, 1 m/s).
    target_speed_factor: v_target = factor * lane speed limit [-] (used if target_speed_mps unset).
    target_speed_mps: fixed target speed [m/s]; None uses the lane speed limit.
    slow_steer_threshold: |delta_p| (unclipped) above this lowers the target speed [command].
    slow_factor: target-speed multiplier while steering hard [-], in (0, 1].
    """

    _OPTIONAL: ClassVar[frozenset[str]] = frozenset({"target_speed_mps"})

    eta_1: float = 3.18
    eta_2: float = 2.0
    e_scale_m: float = 7.0
    k_v: float = 2.0
    target_speed_factor: float = 1.0
    target_speed_mps: float | None = None
    slow_steer_threshold: float = 0.5
    slow_factor: float = 0.6

    def __post_init__(self) -> None:
        """Coerce to float and validate."""
        self._coerce_numbers()
        self._check("eta_1", self.eta_1 >= 0.0, "must be >= 0")
        self._check("eta_2", self.eta_2 >= 0.0, "must be >= 0")
        self._check("e_scale_m", self.e_scale_m > 0.0, "must be > 0 m")
        self._check("k_v", self.k_v > 0.0, "must be > 0")
        self._check("target_speed_factor", self.target_speed_factor > 0.0, "must be > 0")
        if self.target_speed_mps is not None:
            self._check("target_speed_mps", self.target_speed_mps > 0.0, "must be > 0 m/s")
        self._check("slow_steer_threshold", self.slow_steer_threshold > 0.0, "must be > 0")
        self._check("slow_factor", 0.0 < self.slow_factor <= 1.0, "must be in (0, 1]")


@dataclass(frozen=True)
class BlendConfig(_ConfigBase):
    """Weights of the learning, APF and tracking commands (paper eqs 11-13, Table 1).

    alpha: weight of the learning policy [-] (0.4). beta: weight of the APF [-] (0.3).
    gamma: weight of path tracking [-] (0.3); the paper's eq 12 writes it lambda.
    Each in [0, 1]; alpha + beta + gamma = 1 within 1e-6.
    """

    alpha: float = 0.4
    beta: float = 0.3
    gamma: float = 0.3

    def __post_init__(self) -> None:
        """Coerce to float and validate."""
        self._coerce_numbers()
        for key in ("alpha", "beta", "gamma"):
            self._check(key, 0.0 <= getattr(self, key) <= 1.0, "must be in [0, 1]")
        total = self.alpha + self.beta + self.gamma
        if abs(total - 1.0) > WEIGHT_SUM_TOL:
            raise ConfigError(
                type(self).__name__, "alpha+beta+gamma", total, "weights must sum to 1 (eq 13)"
            )

    def safety_only(self) -> BlendConfig:
        """The APF + tracking part alone: (0, beta, gamma) renormalised to sum to 1."""
        safety = self.beta + self.gamma
        if safety <= 0.0:
            raise ConfigError(
                type(self).__name__, "beta+gamma", safety, "must be > 0 for the safety-only blend"
            )
        return BlendConfig(alpha=0.0, beta=self.beta / safety, gamma=self.gamma / safety)


@dataclass(frozen=True)
class AdaptiveBlendConfig(_ConfigBase):
    """Risk-adaptive schedule of the learning weight (beyond the paper; see blend.AdaptiveBlend).

    alpha_min: learning weight when the risk distance is <= d_near_m [-] (0.0). The learning
        weight far away (alpha_max) is the base BlendConfig's alpha.
    d_near_m: risk distance [m] at and below which alpha = alpha_min (8 m).
    d_far_m: risk distance [m] at and above which alpha = alpha_max (40 m).
    ahead_half_angle_deg: sectors whose centre is within +- this of straight ahead [deg] (30)...
    ahead_weight: ...have their distance divided by this [-] (>= 1; 1 = plain minimum).
    ttc_near_s: time to collision [s] at and below which alpha = alpha_min (1.5 s).
    ttc_far_s: time to collision [s] at and above which the TTC adds no risk (5 s); the TTC is
        the risk distance over its closing rate between consecutive observations.
    step_s: time between consecutive observations [s] (the env's step length, 0.1 s).
    path_only: only opponents within ahead_half_angle_deg of straight ahead or behind count.
    adapt_steering: schedule the steering weights too (default: acceleration only).
    apf_share: fraction of the freed weight that goes to the APF, the rest to the tracker
        (1.0: all of it, so the tracker's speed-holding cannot cancel the APF's braking; the
        split beta : gamma of the base weights is ``apf_share = beta / (beta + gamma)``).
    """

    _FLAGS: ClassVar[frozenset[str]] = frozenset({"path_only", "adapt_steering"})

    alpha_min: float = 0.0
    d_near_m: float = 8.0
    d_far_m: float = 40.0
    ahead_half_angle_deg: float = 30.0
    ahead_weight: float = 1.0
    ttc_near_s: float = 1.5
    ttc_far_s: float = 5.0
    step_s: float = 0.1
    apf_share: float = 1.0
    path_only: bool = True
    adapt_steering: bool = False

    def __post_init__(self) -> None:
        """Coerce to float and validate."""
        self._coerce_numbers()
        self._check("alpha_min", 0.0 <= self.alpha_min <= 1.0, "must be in [0, 1]")
        self._check("d_near_m", self.d_near_m >= 0.0, "must be >= 0 m")
        self._check("d_far_m", self.d_far_m > self.d_near_m, "must be > d_near_m")
        self._check(
            "ahead_half_angle_deg", 0.0 <= self.ahead_half_angle_deg <= 180.0, "must be in [0, 180]"
        )
        self._check("ahead_weight", self.ahead_weight >= 1.0, "must be >= 1")
        self._check("ttc_near_s", self.ttc_near_s >= 0.0, "must be >= 0 s")
        self._check("ttc_far_s", self.ttc_far_s > self.ttc_near_s, "must be > ttc_near_s")
        self._check("step_s", self.step_s > 0.0, "must be > 0 s")
        self._check("apf_share", 0.0 <= self.apf_share <= 1.0, "must be in [0, 1]")
