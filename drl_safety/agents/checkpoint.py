"""Training checkpoints (``torch.save``, loaded with ``weights_only=True``) and policy export.

A checkpoint is one file holding a dict of tensors and plain Python values only::

    {"format": "drl_safety.ddpg.checkpoint", "format_version": 1,
     "agent": DDPGAgent.state_dict(...),   # nets, targets, optimisers, noise, RNG, counters,
                                           # config, optionally the replay buffer
     "extra": {...}}                       # the caller's (trainer) state, plain types only

Files are written atomically (:mod:`drl_safety.io`: a temporary file, fsync, ``os.replace``),
so a crash never leaves a half-written checkpoint under the final name. Loading never unpickles
code (``torch.load(weights_only=True)``); anything unreadable, foreign, of another format
version or inconsistent raises :class:`~drl_safety.errors.CheckpointError` naming the file.

An exported policy is a folder with ``actor.safetensors`` (the actor's affine layers,
``layers.{i}.weight`` / ``layers.{i}.bias``) and ``policy.json`` (format, observation keys and
normalisation, layer list with activations, config, training metadata). It is read by
:class:`drl_safety.controllers.ddpg_policy.DDPGPolicy` with numpy alone.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from drl_safety.agents.config import DDPGConfig
from drl_safety.agents.ddpg import DDPGAgent
from drl_safety.controllers.ddpg_policy import (
    ACTOR_FILE,
    POLICY_FILE,
    POLICY_FORMAT,
    POLICY_VERSION,
)
from drl_safety.errors import CheckpointError, ConfigError
from drl_safety.io import atomic_path, atomic_write_bytes, atomic_write_text

CHECKPOINT_FORMAT = "drl_safety.ddpg.checkpoint"
CHECKPOINT_VERSION = 2  # 2: torch.optim.Adam states (1: the removed hand-written FusedAdam's)

_AGENT_KEYS = (
    "obs_dim",
    "action_dim",
    "seed",
    "config",
    "actor",
    "critic",
    "actor_target",
    "critic_target",
    "actor_optim",
    "critic_optim",
    "noise",
    "torch_generator",
    "counters",
    "buffer",
)


def save_checkpoint(
    path: str | Path,
    agent: DDPGAgent,
    *,
    include_buffer: bool = False,
    extra: Mapping[str, Any] | None = None,
) -> Path:
    """Write the agent's full training state (and the caller's ``extra`` dict) atomically."""
    payload = {
        "format": CHECKPOINT_FORMAT,
        "format_version": CHECKPOINT_VERSION,
        "agent": agent.state_dict(include_buffer=include_buffer),
        "extra": dict(extra or {}),
    }
    path = Path(path)
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
    return path


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load and check a checkpoint file's envelope; returns the payload dict.

    Raises:
        CheckpointError: the file is missing, unreadable/truncated, not a torch checkpoint made
            of plain types, of another format or format version, or lacks required keys.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: checkpoint file does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for corrupt/foreign files
        first_line = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise CheckpointError(
            f"{path}: not a readable drl_safety checkpoint ({type(exc).__name__}: {first_line})"
        ) from exc
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        found = payload.get("format") if isinstance(payload, dict) else type(payload).__name__
        raise CheckpointError(
            f"{path}: foreign file: expected format {CHECKPOINT_FORMAT!r}, found {found!r}"
        )
    version = payload.get("format_version")
    if version != CHECKPOINT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format version {version!r} is not supported "
            f"(this code reads version {CHECKPOINT_VERSION})"
        )
    agent_state = payload.get("agent")
    if not isinstance(agent_state, dict):
        raise CheckpointError(f"{path}: missing keys: agent")
    missing = [k for k in _AGENT_KEYS if k not in agent_state]
    if missing:
        raise CheckpointError(f"{path}: missing keys in agent state: {', '.join(missing)}")
    if not isinstance(payload.get("extra", {}), dict):
        raise CheckpointError(f"{path}: 'extra' is not a dict")
    return payload


def load_agent(path: str | Path) -> tuple[DDPGAgent, dict[str, Any]]:
    """Rebuild a DDPGAgent from a checkpoint; returns (agent, extra).

    Raises:
        CheckpointError: see :func:`read_checkpoint`; also an invalid stored config or tensors
            whose shapes do not match the stored network sizes.
    """
    path = Path(path)
    payload = read_checkpoint(path)
    state = payload["agent"]
    try:
        config = DDPGConfig.from_dict(state["config"], str(path), "agent.config.")
    except ConfigError as exc:
        raise CheckpointError(f"{path}: invalid stored config: {exc}") from exc
    try:
        agent = DDPGAgent(
            int(state["obs_dim"]), int(state["action_dim"]), config, int(state["seed"])
        )
        agent.load_state_dict(state)
    except (KeyError, ValueError, RuntimeError, TypeError, IndexError) as exc:
        reason = str(exc).strip().replace("\n\t", " ").replace("\n", " ")
        raise CheckpointError(f"{path}: inconsistent agent state: {reason}") from exc
    return agent, dict(payload.get("extra", {}))


def export_policy(
    agent: DDPGAgent,
    folder: str | Path,
    *,
    obs_keys: Sequence[str] | None,
    obs_normalisation: Mapping[str, Any] | None = None,
    action_names: Sequence[str] | None = None,
    action_mode: str = "direct",
    action_config: Mapping[str, Any] | None = None,
    metadata: Mapping[str, Any] | None = None,
) -> Path:
    """Write ``actor.safetensors`` + ``policy.json`` into ``folder`` (each file atomically).

    ``obs_keys`` are the observation keys flattened (in order) by
    ``drl_safety.env.sensors.flatten``; None for a policy over a plain Box observation.
    ``obs_normalisation`` describes how the flat vector is normalised; ``action_mode`` (and
    ``action_config``, its gains) what the actor's outputs mean
    (:mod:`drl_safety.controllers.commands`); ``metadata`` holds
    training facts (steps, wall time, seed, command, ...), plain JSON types only.
    """
    from safetensors.numpy import save

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    tensors: dict[str, np.ndarray] = {}
    layers = []
    linear = agent.actor.linear_layers()
    for i, layer in enumerate(linear):
        w, b = f"layers.{i}.weight", f"layers.{i}.bias"
        tensors[w] = layer.weight.detach().to(torch.float32).numpy().copy()
        tensors[b] = layer.bias.detach().to(torch.float32).numpy().copy()
        activation = "tanh" if i == len(linear) - 1 else "relu"
        layers.append({"weight": w, "bias": b, "activation": activation})
    atomic_write_bytes(folder / ACTOR_FILE, save(tensors, metadata={"format": POLICY_FORMAT}))
    spec = {
        "format": POLICY_FORMAT,
        "format_version": POLICY_VERSION,
        "obs_keys": list(obs_keys) if obs_keys is not None else None,
        "obs_dim": agent.obs_dim,
        "action_dim": agent.action_dim,
        "action_names": list(action_names) if action_names is not None else None,
        "action_mode": action_mode,
        "action_config": dict(action_config or {}),
        "obs_normalisation": dict(obs_normalisation or {}),
        "actor_hidden": list(agent.config.actor_hidden),
        "critic_hidden": list(agent.config.critic_hidden),
        "layers": layers,
        "weights_file": ACTOR_FILE,
        "config": agent.config.to_dict(),
        "training": {
            "env_steps": agent.env_steps,
            "updates": agent.updates,
            "seed": agent.seed,
            **dict(metadata or {}),
        },
    }
    atomic_write_text(folder / POLICY_FILE, json.dumps(spec, indent=2, allow_nan=False) + "\n")
    return folder
