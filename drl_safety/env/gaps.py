"""Footprint gaps and time-to-collision of the ego against the vehicles around it.

:func:`parallel_gaps` is the env's per-step estimate (``min_gap_m`` and ``min_ttc_s`` of the
info, the collision test's shortlist): the ego-frame separation of the two footprints, exact
for parallel vehicles; the TTC of the vehicles in the ego's path (lateral overlap, 0.3 m
slack) that close in on it. A step has a handful of vehicles within range on most roads, for
which a dozen numpy calls on arrays of a few values cost several times the arithmetic
itself: up to :data:`FEW_VEHICLES` the same formulas run on plain floats (the same operations
in the same order, so the same values; ``np.hypot`` is kept: ``math.hypot`` rounds
differently), above it on arrays.
"""

from __future__ import annotations

import math

import numpy as np

from drl_safety.world.geometry import FloatArray

FEW_VEHICLES = 20  # up to this many: plain floats (2.5x faster at 6, even at about 22)
TTC_LATERAL_SLACK_M = 0.3  # a vehicle is in the ego's path below this lateral gap [m]
TTC_MIN_CLOSING_MPS = 0.05  # and closes in faster than this [m/s]
_Ego = tuple[float, float, float, float, float, float]  # x, y, heading, vx, length, width


def parallel_gaps(
    ego: _Ego,
    xy: FloatArray,
    heading: FloatArray,
    speed: FloatArray,
    length: FloatArray,
    width: FloatArray,
) -> tuple[FloatArray, float]:
    """Each vehicle's footprint gap [m] to the ego and the smallest TTC [s] (inf: none).

    ``ego`` is ``(x, y, heading, vx, length, width)``; the vehicles' centres ``xy`` (M, 2),
    headings [rad], speeds [m/s] and sizes [m] are (M,) arrays.
    """
    cols = (xy, heading, speed, length, width)
    return _gaps_arrays(ego, *cols) if xy.shape[0] > FEW_VEHICLES else _gaps_floats(ego, *cols)


def _gaps_floats(ego: _Ego, *cols: FloatArray) -> tuple[FloatArray, float]:
    """:func:`parallel_gaps` for a few vehicles, in plain floats."""
    xy, heading, speed, length, width = cols
    x, y, psi, vx, ego_l, ego_w = ego
    c, s = math.cos(psi), math.sin(psi)
    lon_pos, lat_pos = [], []
    ttc = math.inf
    rows = zip(
        xy[:, 0].tolist(),
        xy[:, 1].tolist(),
        heading.tolist(),
        speed.tolist(),
        length.tolist(),
        width.tolist(),
        strict=True,
    )
    for ox, oy, oh, ov, ol, ow in rows:
        dx, dy = ox - x, oy - y
        lon = c * dx + s * dy
        lon_gap = abs(lon) - 0.5 * (ego_l + ol)
        lat_gap = abs(c * dy - s * dx) - 0.5 * (ego_w + ow)
        lon_pos.append(max(lon_gap, 0.0))
        lat_pos.append(max(lat_gap, 0.0))
        rel_lon = ov * math.cos(oh - psi) - vx  # its longitudinal speed relative to the ego's
        closing = -rel_lon if lon > 0 else rel_lon
        if lat_gap < TTC_LATERAL_SLACK_M and closing > TTC_MIN_CLOSING_MPS:
            ttc = min(ttc, lon_pos[-1] / closing)
    return np.hypot(lon_pos, lat_pos), ttc


def _gaps_arrays(ego: _Ego, *cols: FloatArray) -> tuple[FloatArray, float]:
    """:func:`parallel_gaps` for many vehicles, on arrays."""
    xy, heading, speed, length, width = cols
    x, y, psi, vx, ego_l, ego_w = ego
    c, s = math.cos(psi), math.sin(psi)
    dx = xy[:, 0] - x
    dy = xy[:, 1] - y
    lon = c * dx + s * dy
    lon_gap = np.abs(lon) - 0.5 * (ego_l + length)
    lat_gap = np.abs(c * dy - s * dx) - 0.5 * (ego_w + width)
    lon_pos = np.maximum(lon_gap, 0.0)
    gaps = np.hypot(lon_pos, np.maximum(lat_gap, 0.0))
    rel_lon = speed * np.cos(heading - psi) - vx
    closing = np.where(lon > 0, -rel_lon, rel_lon)
    ok = ((lat_gap < TTC_LATERAL_SLACK_M) & (closing > TTC_MIN_CLOSING_MPS)).nonzero()[0]
    ttc = float((lon_pos[ok] / closing[ok]).min()) if ok.size else math.inf
    return gaps, ttc


__all__ = ["FEW_VEHICLES", "parallel_gaps"]
