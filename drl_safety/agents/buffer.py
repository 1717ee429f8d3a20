"""Preallocated ring-buffer replay memory (numpy, float32).

Each transition stores ``terminated`` (1.0 when the episode ended in a terminal state: off road,
collision, ...). A time-limit truncation is NOT terminal: it is stored with terminated = 0 so the
critic target bootstraps through it; the next_obs stored is the real last observation.
"""

from __future__ import annotations

import json
from typing import Any, NamedTuple

import numpy as np


class ReplayBatch(NamedTuple):
    """A minibatch; all arrays float32 with a leading batch dimension."""

    obs: np.ndarray  # (B, obs_dim)
    actions: np.ndarray  # (B, action_dim), in [-1, 1]
    rewards: np.ndarray  # (B, 1), already scaled
    next_obs: np.ndarray  # (B, obs_dim)
    terminated: np.ndarray  # (B, 1), 1.0 = terminal (no bootstrap), 0.0 otherwise


class ReplayBuffer:
    """Fixed-capacity FIFO replay memory sampled uniformly with its own generator.

    Arrays are allocated once (``np.zeros``: the OS commits pages only as they are written, so
    a large capacity costs memory only as it fills).
    """

    FIELDS = ("obs", "actions", "rewards", "next_obs", "terminated")

    def __init__(
        self, capacity: int, obs_dim: int, action_dim: int, rng: np.random.Generator
    ) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.obs_dim = int(obs_dim)
        self.action_dim = int(action_dim)
        self.rng = rng
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.actions = np.zeros((capacity, action_dim), dtype=np.float32)
        self.rewards = np.zeros((capacity, 1), dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.terminated = np.zeros((capacity, 1), dtype=np.float32)
        self.pos = 0  # next write index
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: float,
        next_obs: np.ndarray,
        terminated: bool,
    ) -> None:
        """Store one transition (overwrites the oldest once full)."""
        i = self.pos
        self.obs[i] = obs
        self.actions[i] = action
        self.rewards[i, 0] = reward
        self.next_obs[i] = next_obs
        self.terminated[i, 0] = 1.0 if terminated else 0.0
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def extend(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
    ) -> None:
        """Store many transitions at once (arrays with a leading dimension N)."""
        n = len(obs)
        idx = (self.pos + np.arange(n)) % self.capacity
        self.obs[idx] = obs
        self.actions[idx] = actions
        self.rewards[idx, 0] = np.asarray(rewards, dtype=np.float32).reshape(n)
        self.next_obs[idx] = next_obs
        self.terminated[idx, 0] = np.asarray(terminated, dtype=np.float32).reshape(n)
        self.pos = int((self.pos + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def empty_batch(self, batch_size: int) -> ReplayBatch:
        """Preallocated arrays to sample into (see :meth:`sample`)."""
        return ReplayBatch(
            obs=np.empty((batch_size, self.obs_dim), np.float32),
            actions=np.empty((batch_size, self.action_dim), np.float32),
            rewards=np.empty((batch_size, 1), np.float32),
            next_obs=np.empty((batch_size, self.obs_dim), np.float32),
            terminated=np.empty((batch_size, 1), np.float32),
        )

    def sample(self, batch_size: int, out: ReplayBatch | None = None) -> ReplayBatch:
        """Uniformly sample ``batch_size`` transitions (with replacement), into ``out`` if given."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = self.rng.integers(0, self.size, size=batch_size)
        if out is None:
            out = self.empty_batch(batch_size)
        for name, dst in zip(self.FIELDS, out, strict=True):
            # mode="clip": indices are valid; avoids np.take's internal buffering for "raise".
            np.take(getattr(self, name), idx, axis=0, out=dst, mode="clip")
        return out

    def state_dict(self, include_data: bool = True) -> dict[str, Any]:
        """Counters, generator state and (optionally) the stored transitions in storage order,
        so that a restored buffer samples exactly the same transitions."""
        state: dict[str, Any] = {
            "capacity": self.capacity,
            "obs_dim": self.obs_dim,
            "action_dim": self.action_dim,
            "rng": json.dumps(self.rng.bit_generator.state),
        }
        if include_data:
            state["size"] = self.size
            state["pos"] = self.pos
            state["data"] = {name: getattr(self, name)[: self.size].copy() for name in self.FIELDS}
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict`. Without data, the buffer is emptied.

        Raises:
            ValueError: dimensions differ, the data exceed this buffer's capacity, or a full
                buffer of another capacity is loaded.
        """
        if (state["obs_dim"], state["action_dim"]) != (self.obs_dim, self.action_dim):
            raise ValueError(
                f"replay buffer dims (obs {state['obs_dim']}, action {state['action_dim']}) differ "
                f"from (obs {self.obs_dim}, action {self.action_dim})"
            )
        self.rng.bit_generator.state = json.loads(state["rng"])
        self.pos = 0
        self.size = 0
        data = state.get("data")
        if data is None:
            return
        n, pos = int(state["size"]), int(state["pos"])
        if n > self.capacity or (n == int(state["capacity"]) and n != self.capacity):
            raise ValueError(
                f"replay data of {n} transitions (capacity {state['capacity']}) do not fit "
                f"capacity {self.capacity}"
            )
        for name in self.FIELDS:
            arr = np.asarray(data[name], dtype=np.float32)
            expected = (n, *getattr(self, name).shape[1:])
            if arr.shape != expected:
                raise ValueError(
                    f"replay field {name!r} has shape {arr.shape}, expected {expected}"
                )
            getattr(self, name)[:n] = arr
        self.size = n
        self.pos = pos % self.capacity
