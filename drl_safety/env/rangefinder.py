"""The env's rangefinders: :func:`drl_safety.env.sensors.rangefinders` on a pre-culled boundary.

A step's rays (the ``track`` fan and the ``focus`` rays) are cast from the ego against the road
boundary segments near it. :meth:`drl_safety.world.road.Road.boundary_segments` gives those of
a whole disc around the ego's grid cell (about 200 segments on ``train_circuit``), yet a fan
of at most 180 degrees sees only a part of that disc. :class:`FanRangefinders` keeps, per grid
cell and per heading bucket (1/16 of a turn), only the segments that a ray of the fan can hit
from anywhere in the cell with any heading of the bucket (about 40 % of them): the (rays x
segments) intersection, the step's costliest numpy work, shrinks accordingly, and nothing is
culled per step.

The distances are exactly those of :func:`~drl_safety.env.sensors.rangefinders` on the whole
disc: every ray-segment pair is computed as there (the same arithmetic on the same numbers),
only pairs that cannot hit are left out, and the nearest hit is a minimum, whatever the order.

Which segments a (cell, bucket) keeps: every ray starts in the cell, so within its bounding
circle (centre ``c``, radius ``rc``), and points within ``alpha`` of the bucket's mid direction
``b`` (half the bucket plus the fan's spread, widened by a milliradian). All such rays lie in
the cone of half-angle ``alpha`` around ``b`` whose apex lies ``rc / sin(alpha)`` behind ``c``
(the circle is inscribed in it, and the cone is convex). A segment with both ends outside one
side of that cone (by more than a centimetre) cannot be hit; the others are kept.
"""

from __future__ import annotations

import math

import numpy as np

from drl_safety.env.sensors import rangefinders
from drl_safety.world.geometry import FloatArray, ray_cast
from drl_safety.world.road import BOUNDARY_CELL_M, Road

HEADING_BUCKETS = 16  # heading buckets per turn (32, with 12.5 m cells: 89 instead of 92 kept)
ANGLE_MARGIN_RAD = 1e-3  # each bucket's cone is widened by this much on both sides
SIDE_MARGIN_M = 0.01  # a segment is dropped only this far outside the cone
MAX_CONE_RAD = 0.5 * math.pi - 0.05  # wider cones (a fan near 180 degrees): no culling


class FanRangefinders:
    """Distances [m] along a fixed fan of heading-relative rays to ``road``'s boundary."""

    def __init__(self, road: Road, rel_angles: FloatArray, range_m: float) -> None:
        self.road = road
        self.rel_angles = np.asarray(rel_angles, dtype=np.float64)
        self.range_m = float(range_m)
        lo, hi = float(self.rel_angles.min()), float(self.rel_angles.max())
        self._bucket = 2.0 * math.pi / HEADING_BUCKETS
        self._fan_mid = 0.5 * (lo + hi)  # the fan's mid direction relative to the heading
        self._alpha = 0.5 * (hi - lo + self._bucket) + ANGLE_MARGIN_RAD  # cone half-angle
        self._cull = self._alpha <= MAX_CONE_RAD
        self._cells: dict[tuple[int, int, int], tuple[FloatArray, FloatArray]] = {}

    def __call__(self, x: float, y: float, heading: float) -> FloatArray:
        """The fan's distances from ``(x, y)`` with ``heading`` [rad]: those of
        :func:`~drl_safety.env.sensors.rangefinders` on ``road.boundary_segments``."""
        if not self._cull:
            seg_a, seg_d = self.road.boundary_segments(x, y, self.range_m)
            return rangefinders(x, y, heading, self.rel_angles, seg_a, seg_d, self.range_m)
        bucket = math.floor(heading / self._bucket) % HEADING_BUCKETS
        key = (math.floor(x / BOUNDARY_CELL_M), math.floor(y / BOUNDARY_CELL_M), bucket)
        segs = self._cells.get(key)
        if segs is None:
            segs = self._cells[key] = self._cell_segments(x, y, key)
        return ray_cast(x, y, self.rel_angles + heading, segs[0], segs[1], self.range_m)

    def _cell_segments(
        self, x: float, y: float, key: tuple[int, int, int]
    ) -> tuple[FloatArray, FloatArray]:
        """The boundary segments a ray of the fan may hit from the cell ``key[:2]`` (which
        holds ``(x, y)``) with a heading in bucket ``key[2]`` (module docstring)."""
        seg_a, seg_d = self.road.boundary_segments(x, y, self.range_m)
        cx = (key[0] + 0.5) * BOUNDARY_CELL_M
        cy = (key[1] + 0.5) * BOUNDARY_CELL_M
        mid = (key[2] + 0.5) * self._bucket + self._fan_mid
        back = BOUNDARY_CELL_M * math.sqrt(0.5) / math.sin(self._alpha)
        apex = np.array([cx - back * math.cos(mid), cy - back * math.sin(mid)])
        p0 = seg_a - apex
        p1 = p0 + seg_d
        keep = np.ones(seg_a.shape[0], dtype=bool)
        for side in (-1.0, 1.0):  # the cone's right and left sides, outward normals
            edge = mid + side * self._alpha  # the side's direction [rad]
            nx, ny = -side * math.sin(edge), side * math.cos(edge)
            out0 = p0[:, 0] * nx + p0[:, 1] * ny > SIDE_MARGIN_M
            out1 = p1[:, 0] * nx + p1[:, 1] * ny > SIDE_MARGIN_M
            keep &= ~(out0 & out1)
        a, d = seg_a[keep], seg_d[keep]
        a.setflags(write=False)
        d.setflags(write=False)
        return a, d


__all__ = ["HEADING_BUCKETS", "FanRangefinders"]
