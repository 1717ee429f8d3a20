"""Exploration noise added to the actor's action: Ornstein-Uhlenbeck, Gaussian or none.

Parameters may differ per action dimension (steering, acceleration). The sampled noise is
multiplied by a linearly decaying scale (:class:`LinearSchedule`) before it is added.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from drl_safety.agents.config import DDPGConfig, per_action


class LinearSchedule:
    """Multiplier going linearly from ``initial`` to ``final`` over ``steps`` (0: constant)."""

    def __init__(self, initial: float, final: float, steps: int) -> None:
        self.initial = float(initial)
        self.final = float(final)
        self.steps = int(steps)

    def __call__(self, step: int) -> float:
        if self.steps <= 0:
            return self.initial
        frac = min(max(step, 0) / self.steps, 1.0)
        return self.initial + frac * (self.final - self.initial)


class ActionNoise:
    """Noise process; :meth:`sample` returns one float64 vector of shape (action_dim,)."""

    def __init__(
        self,
        kind: str,
        action_dim: int,
        rng: np.random.Generator,
        *,
        theta: tuple[float, ...],
        sigma: tuple[float, ...],
        mean: tuple[float, ...],
        dt: float,
    ) -> None:
        if kind not in ("ou", "gaussian", "none"):
            raise ValueError(f"unknown noise kind {kind!r}")
        self.kind = kind
        self.rng = rng
        self.theta = np.asarray(theta, dtype=np.float64)
        self.sigma = np.asarray(sigma, dtype=np.float64)
        self.mean = np.asarray(mean, dtype=np.float64)
        self.dt = float(dt)
        self.state = np.zeros(action_dim, dtype=np.float64)
        self.reset()

    @classmethod
    def from_config(
        cls, config: DDPGConfig, action_dim: int, rng: np.random.Generator
    ) -> ActionNoise:
        return cls(
            config.noise_type,
            action_dim,
            rng,
            theta=per_action(config, "noise_theta", action_dim),
            sigma=per_action(config, "noise_sigma", action_dim),
            mean=per_action(config, "noise_mean", action_dim),
            dt=config.noise_dt,
        )

    def reset(self) -> None:
        """Start a new episode: the OU process restarts at its mean."""
        self.state = self.mean.copy()

    def sample(self) -> np.ndarray:
        n = self.state.shape[0]
        if self.kind == "none":
            return np.zeros(n)
        if self.kind == "gaussian":
            return self.mean + self.sigma * self.rng.standard_normal(n)
        # dx = theta (mu - x) dt + sigma sqrt(dt) dW
        self.state = (
            self.state
            + self.theta * (self.mean - self.state) * self.dt
            + self.sigma * np.sqrt(self.dt) * self.rng.standard_normal(n)
        )
        return self.state.copy()

    def state_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "state": self.state.tolist(),
            "rng": json.dumps(self.rng.bit_generator.state),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state["kind"] != self.kind:
            raise ValueError(f"noise kind {state['kind']!r} differs from {self.kind!r}")
        values = np.asarray(state["state"], dtype=np.float64)
        if values.shape != self.state.shape:
            raise ValueError(f"noise state shape {values.shape} differs from {self.state.shape}")
        self.state = values
        self.rng.bit_generator.state = json.loads(state["rng"])
