"""The env's rangefinders: :func:`drl_safety.env.sensors.rangefinders` on a pre-culled boundary.

A step's rays (the ``track`` fan and the ``focus`` rays) are cast from the ego against the road
boundary segments near it. :meth:`drl_safety.world.road.Road.boundary_segments` gives those of
a whole disc around the ego's grid cell (about 200 segments on ``train_circuit``), yet a fan
of at most 180 degrees sees only a part of that disc:
:meth:`~drl_safety.world.road.Road.boundary_segments_toward` keeps, per grid cell and heading
bucket, only the segments that a ray of the fan can hit from anywhere in the cell with any
heading of the bucket (about 45 % of them on the loop's curves), cached with the Road (so
shared by every env of the process on that net). The (rays x segments) intersection, the
step's costliest numpy work, shrinks accordingly, and nothing is culled per step.

The distances are exactly those of :func:`~drl_safety.env.sensors.rangefinders` on the whole
disc: every ray-segment pair is computed as there (the same arithmetic on the same numbers),
only pairs that cannot hit are left out, and the nearest hit is a minimum, whatever the order.
"""

from __future__ import annotations

import numpy as np

from drl_safety.world.geometry import FloatArray, ray_cast
from drl_safety.world.road import Road


class FanRangefinders:
    """Distances [m] along a fixed fan of heading-relative rays to ``road``'s boundary."""

    def __init__(self, road: Road, rel_angles: FloatArray, range_m: float) -> None:
        self.road = road
        self.rel_angles = np.asarray(rel_angles, dtype=np.float64)
        self.range_m = float(range_m)
        self.spread = (float(self.rel_angles.min()), float(self.rel_angles.max()))

    def __call__(self, x: float, y: float, heading: float) -> FloatArray:
        """The fan's distances from ``(x, y)`` with ``heading`` [rad]: those of
        :func:`~drl_safety.env.sensors.rangefinders` on ``road.boundary_segments``."""
        seg_a, seg_d = self.road.boundary_segments_toward(x, y, heading, self.range_m, self.spread)
        return ray_cast(x, y, self.rel_angles + heading, seg_a, seg_d, self.range_m)


__all__ = ["FanRangefinders"]
