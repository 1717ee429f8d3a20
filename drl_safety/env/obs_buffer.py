"""Where each observation key lives in the one float32 buffer an env step fills.

:meth:`drl_safety.env.driving_env.SumoDrivingEnv._observe` writes a step's values into one
fresh buffer, in few calls: the rays, the sectors, then one list of floats for the wheel
speeds, the scalar keys, ``curvatureAhead`` and ``pathAhead`` (contiguous, in that order), and
``latAccelAhead`` from ``curvatureAhead``; every key of the returned dict is a view of its own
part of the buffer (an env returns fresh observation data every step, and a key's values keep
the order and float32 rounding of a separately built array).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from drl_safety.env.lookahead import CURVATURE_AHEAD_M
from drl_safety.env.sensors import N_SECTORS, PATH_AHEAD_KEY, PATH_AHEAD_SHAPE

#: Single-value keys, in their order in the buffer (and in the filled list).
SCALAR_KEYS = (
    "angle",
    "trackPos",
    "speedX",
    "speedY",
    "rpm",
    "laneOffset",
    "laneHeadingError",
    "laneWidth",
    "speedLimit",
    "sumoSafeSpeed",
    "speedRatio",
)
#: The observation's first keys, in the order the env has always returned them; then come
#: ``neighbours``, the signal, lane-choice and turn keys (not in the buffer) and ``pathAhead``.
KEY_ORDER = (
    "angle",
    "trackPos",
    "speedX",
    "speedY",
    "rpm",
    "wheelSpinVel",
    "track",
    "focus",
    "opponents",
    "laneOffset",
    "laneHeadingError",
    "laneWidth",
    "speedLimit",
    "sumoSafeSpeed",
    "curvatureAhead",
    "speedRatio",
    "latAccelAhead",
)


class ObsBuffer:
    """The buffer's layout for a fan of ``n_track`` rangefinders: ``rays`` (track then focus),
    ``opponents``, ``values`` (wheel speeds, :data:`SCALAR_KEYS`, curvature, path, filled from
    one list), ``curvature`` and ``lat_accel``, :meth:`views` and :meth:`path`."""

    def __init__(self, n_track: int) -> None:
        n_curv = len(CURVATURE_AHEAD_M)
        n_path = PATH_AHEAD_SHAPE[0] * PATH_AHEAD_SHAPE[1]
        sizes = [("track", n_track), ("focus", 5), ("opponents", N_SECTORS), ("wheelSpinVel", 4)]
        sizes += [(k, 1) for k in SCALAR_KEYS]
        sizes += [("curvatureAhead", n_curv), (PATH_AHEAD_KEY, n_path), ("latAccelAhead", n_curv)]
        self.slices: dict[str, slice] = {}
        start = 0
        for key, n in sizes:
            self.slices[key] = slice(start, start + n)
            start += n
        self.size = start
        self.rays = slice(0, n_track + 5)
        self.opponents = self.slices["opponents"]
        self.values = slice(self.slices["wheelSpinVel"].start, self.slices[PATH_AHEAD_KEY].stop)
        self.curvature = self.slices["curvatureAhead"]
        self.lat_accel = self.slices["latAccelAhead"]
        self._order = [(k, self.slices[k]) for k in KEY_ORDER]

    def new(self) -> NDArray[np.float32]:
        """A fresh, unfilled buffer."""
        return np.empty(self.size, np.float32)

    def views(self, buf: NDArray[np.float32]) -> dict[str, NDArray[np.float32]]:
        """The keys of :data:`KEY_ORDER`, each a view of its part of ``buf``."""
        return {k: buf[s] for k, s in self._order}

    def path(self, buf: NDArray[np.float32]) -> NDArray[np.float32]:
        """The ``pathAhead`` key: a (points, 2) view of its part of ``buf``."""
        return buf[self.slices[PATH_AHEAD_KEY]].reshape(PATH_AHEAD_SHAPE)


__all__ = ["KEY_ORDER", "SCALAR_KEYS", "ObsBuffer"]
