"""The trained DDPG actor as a controller: observation dict -> (steering, acceleration).

Loads an exported policy folder (``actor.safetensors`` + ``policy.json``, written by
:func:`drl_safety.agents.checkpoint.export_policy`) with numpy alone: controllers are leaves
and do not import torch; the weights are read with ``safetensors.numpy``.

The policy format (its name, version and file names) is defined here, by its reader; the writer
imports it.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from drl_safety.errors import CheckpointError, ConfigError
from drl_safety.paths import DEFAULT_POLICY_DIR

if TYPE_CHECKING:
    from drl_safety.controllers.shield import EgoLimits, VehicleLike

POLICY_FORMAT = "drl_safety.ddpg.policy"
POLICY_VERSION = 1
ACTOR_FILE = "actor.safetensors"
POLICY_FILE = "policy.json"
_ACTIVATIONS = ("relu", "tanh", "linear")


def read_safetensors(path: Path) -> dict[str, np.ndarray]:
    """Read a safetensors file (``safetensors.numpy.load_file``: no code runs) as float32 arrays.

    Raises:
        CheckpointError: unreadable, truncated or malformed file, non-float tensors.
    """
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    try:
        tensors = load_file(path)
    except (OSError, SafetensorError) as exc:
        raise CheckpointError(f"{path}: not a safetensors file, or truncated: {exc}") from exc
    out: dict[str, np.ndarray] = {}
    for name, arr in tensors.items():
        if arr.dtype.kind != "f":
            raise CheckpointError(f"{path}: tensor {name!r} has dtype {arr.dtype}, not a float")
        out[name] = arr.astype(np.float32)
    return out


def _policy_files(path: str | Path | None) -> tuple[Path, Path]:
    if path is None:
        folder = DEFAULT_POLICY_DIR
        if not (folder / POLICY_FILE).is_file():
            raise CheckpointError(
                f"{folder}: no shipped DDPG policy (policy.json missing); train one with "
                "'python -m drl_safety.train --steps N --export drl_safety/policies/default' "
                "or pass the folder of an exported policy"
            )
    else:
        folder = Path(path)
        if folder.is_file() and folder.suffix == ".json":
            return folder, folder.parent
    spec_file = folder / POLICY_FILE
    if not spec_file.is_file():
        raise CheckpointError(f"{folder}: not a policy folder (no policy.json)")
    return spec_file, folder


def _layout_divisors() -> dict[str, float] | None:
    try:
        from drl_safety.env.sensors import OBS_LAYOUT
    except ImportError:
        return None
    return {k: float(v[3]) for k, v in OBS_LAYOUT.items()}


class DDPGPolicy:
    """Deterministic DDPG actor; ``act`` runs a small numpy MLP (no exploration noise)."""

    name = "ddpg"

    def __init__(
        self,
        weights: Sequence[tuple[np.ndarray, np.ndarray, str]],
        *,
        obs_keys: Sequence[str] | None,
        obs_dim: int,
        spec: Mapping[str, Any] | None = None,
        source: str = "<memory>",
        vehicle: EgoLimits | VehicleLike | None = None,
    ) -> None:
        """``weights``: (W (out, in), b (out,), activation) per layer, applied in order.
        ``vehicle``: the car it drives (``VehicleParams`` or ``EgoLimits``; None: the default
        car), whose lock and drive its action mode's commands are shares of."""
        self.obs_keys = tuple(obs_keys) if obs_keys is not None else None
        self.obs_dim = int(obs_dim)
        self.spec = dict(spec or {})
        self.source = source
        # Stored transposed (in, out) so that x @ W is a row-vector product.
        self._layers = [
            (np.ascontiguousarray(w.T, np.float32), np.asarray(b, np.float32), act)
            for w, b, act in weights
        ]
        self._flatten: Any = None
        from drl_safety.controllers.commands import (
            LatAccelSpeedConfig,
            check_action_mode,
            make_commands,
        )

        try:
            self.action_mode = check_action_mode(self.spec.get("action_mode", "direct"))
            action_cfg = LatAccelSpeedConfig.from_dict(
                self.spec.get("action_config") or {}, "policy.json", "action_config."
            )
        except ConfigError as exc:
            raise CheckpointError(f"{source}: policy.json: {exc}") from None
        self._commands = make_commands(self.action_mode, action_cfg, vehicle)
        if self._commands is not None and self.obs_keys is None:
            raise CheckpointError(
                f"{source}: action_mode {self.action_mode!r} needs an observation dict "
                "(obs_keys), this policy has a flat observation"
            )

    @classmethod
    def load(
        cls, path: str | Path | None = None, vehicle: EgoLimits | VehicleLike | None = None
    ) -> DDPGPolicy:
        """Load an exported policy folder (or its ``policy.json``); None = the shipped policy;
        ``vehicle``: the car it is to drive (see ``__init__``).

        Raises:
            CheckpointError: the folder/files are missing, malformed, of another format or
                version, or the weights do not match the declared layers.
        """
        spec_file, folder = _policy_files(path)
        try:
            spec = json.loads(spec_file.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise CheckpointError(f"{spec_file}: unreadable policy description: {exc}") from exc
        if not isinstance(spec, dict) or spec.get("format") != POLICY_FORMAT:
            found = spec.get("format") if isinstance(spec, dict) else type(spec).__name__
            raise CheckpointError(
                f"{spec_file}: foreign file: expected format {POLICY_FORMAT!r}, found {found!r}"
            )
        if spec.get("format_version") != POLICY_VERSION:
            raise CheckpointError(
                f"{spec_file}: policy format version {spec.get('format_version')!r} is not "
                f"supported (this code reads version {POLICY_VERSION})"
            )
        missing = [k for k in ("obs_keys", "obs_dim", "action_dim", "layers") if k not in spec]
        if missing:
            raise CheckpointError(f"{spec_file}: missing keys: {', '.join(missing)}")
        weights_file = folder / spec.get("weights_file", ACTOR_FILE)
        if not weights_file.is_file():
            raise CheckpointError(f"{weights_file}: policy weights file missing")
        tensors = read_safetensors(weights_file)
        layers: list[tuple[np.ndarray, np.ndarray, str]] = []
        width = int(spec["obs_dim"])
        for i, layer in enumerate(spec["layers"]):
            try:
                w, b = tensors[layer["weight"]], tensors[layer["bias"]]
                activation = layer["activation"]
            except (KeyError, TypeError) as exc:
                raise CheckpointError(
                    f"{weights_file}: layer {i} ({layer!r}) names a missing tensor/field: {exc}"
                ) from exc
            if activation not in _ACTIVATIONS:
                raise CheckpointError(f"{spec_file}: layer {i}: unknown activation {activation!r}")
            if w.ndim != 2 or w.shape[1] != width or b.shape != (w.shape[0],):
                raise CheckpointError(
                    f"{weights_file}: layer {i} shape mismatch: weight {w.shape}, bias {b.shape}, "
                    f"expected input width {width}"
                )
            if not (np.isfinite(w).all() and np.isfinite(b).all()):
                raise CheckpointError(f"{weights_file}: layer {i} holds non-finite weights")
            layers.append((w, b, activation))
            width = w.shape[0]
        if width != int(spec["action_dim"]):
            raise CheckpointError(
                f"{weights_file}: output width {width} != action_dim {spec['action_dim']}"
            )
        obs_keys = spec["obs_keys"]
        _check_normalisation(spec, spec_file)
        return cls(
            layers,
            obs_keys=obs_keys,
            obs_dim=int(spec["obs_dim"]),
            spec=spec,
            source=str(folder),
            vehicle=vehicle,
        )

    def reset(self, seed: int | None = None) -> None:
        """Deterministic policy: nothing to reset."""

    def flat_obs(self, obs: Mapping[str, np.ndarray] | np.ndarray) -> np.ndarray:
        """The normalised flat input vector for ``obs``."""
        if self.obs_keys is None:
            x = np.asarray(obs, dtype=np.float32).reshape(-1)
        else:
            if not isinstance(obs, Mapping):
                raise TypeError(f"{self.source}: expects an observation dict with {self.obs_keys}")
            if self._flatten is None:
                from drl_safety.env.sensors import flatten

                self._flatten = flatten
            x = self._flatten(obs, self.obs_keys)
        if x.shape != (self.obs_dim,):
            raise ValueError(
                f"{self.source}: flat observation has shape {x.shape}, policy expects "
                f"({self.obs_dim},) (sensor preset or keys changed?)"
            )
        return x

    def output(self, obs: Mapping[str, np.ndarray] | np.ndarray) -> np.ndarray:
        """The actor's outputs (2,) float32 in [-1, 1], in the policy's action mode."""
        x = self.flat_obs(obs)
        for w, b, activation in self._layers:
            x = x @ w + b
            if activation == "relu":
                np.maximum(x, 0.0, out=x)
            elif activation == "tanh":
                np.tanh(x, out=x)
        return np.clip(x, -1.0, 1.0).astype(np.float32, copy=False)

    def act(self, obs: Mapping[str, np.ndarray] | np.ndarray) -> np.ndarray:
        """Command (2,) float32 (steering, acceleration) in [-1, 1]: the actor's outputs, or
        (``action_mode`` ``lat_accel_speed``, :mod:`drl_safety.controllers.commands`) the
        commands they ask for in this observation."""
        out = self.output(obs)
        if self._commands is None:
            return out
        assert isinstance(obs, Mapping)  # checked at load: such a policy has obs_keys
        return self._commands(out, obs)


def _check_normalisation(spec: Mapping[str, Any], spec_file: Path) -> None:
    """Refuse a policy trained with other observation divisors than the current sensors'."""
    norm = spec.get("obs_normalisation") or {}
    recorded = norm.get("divisors") if isinstance(norm, Mapping) else None
    keys = spec.get("obs_keys")
    if not recorded or keys is None:
        return
    current = _layout_divisors()
    if current is None:
        return
    changed = {
        k: (recorded.get(k), current.get(k))
        for k in keys
        if recorded.get(k) is not None and current.get(k) != recorded.get(k)
    }
    if changed:
        raise CheckpointError(
            f"{spec_file}: observation normalisation differs from drl_safety.env.sensors "
            f"(key: (trained, current)) {changed}; retrain or restore the old divisors"
        )
