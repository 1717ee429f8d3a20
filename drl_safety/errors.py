"""Exception types. Every error names its culprit (file, key path, value) in its message."""

from __future__ import annotations

from typing import Any


class DrlSafetyError(Exception):
    """Base class of all errors raised by drl_safety."""


class ConfigError(DrlSafetyError, ValueError):
    """A configuration value (TOML file, dict or keyword) is invalid.

    The message names the source (file or object), the key path and the offending value.
    """

    def __init__(self, source: str, key_path: str, value: Any, reason: str) -> None:
        self.source = source
        self.key_path = key_path
        self.value = value
        self.reason = reason
        super().__init__(f"{source}: {key_path} = {value!r}: {reason}")


class NetworkError(DrlSafetyError, ValueError):
    """A SUMO network or route file is missing, malformed or inconsistent."""


class RouteError(DrlSafetyError, ValueError):
    """An ego route names unknown edges or is not connected."""


class SumoError(DrlSafetyError, RuntimeError):
    """SUMO failed to start or to step."""


class CheckpointError(DrlSafetyError, ValueError):
    """A checkpoint or policy file is missing, corrupt or of a foreign format."""
