"""Planar geometry kernels: angles, ray casting, oriented rectangles. numpy only.

All angles are radians, counter-clockwise, 0 = +x. Points are ``(x, y)`` in metres.
"""

from __future__ import annotations

import bisect
import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

TWO_PI = 2.0 * math.pi


def wrap_angle(a: float) -> float:
    """Wrap an angle [rad] to [-pi, pi)."""
    return (a + math.pi) % TWO_PI - math.pi


def wrap_angles(a: FloatArray) -> FloatArray:
    """Vectorised :func:`wrap_angle`."""
    return np.mod(a + math.pi, TWO_PI) - math.pi


def interp_at(x: float, xp: list[float], fp: list[float]) -> float:
    """``numpy.interp(x, xp, fp)`` for one ``x``, on lists, bit for bit (``xp`` increasing,
    at least two knots).

    The same arithmetic as numpy's compiled loop (the slope of the bracketing interval times
    the distance from its left knot, plus the left value; a knot's own value at a knot; the
    end values outside), in plain floats: for a few points, several times cheaper than the
    call.
    """
    if x != x:
        return x  # NaN stays NaN
    j = bisect.bisect_right(xp, x) - 1
    if j < 0:
        return fp[0]
    if j >= len(xp) - 1:
        return fp[-1]
    x0 = xp[j]
    if x0 == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - x0)
    value = slope * (x - x0) + fp[j]
    if value != value:  # NaN one way (infinite values): numpy tries the other
        value = slope * (x - xp[j + 1]) + fp[j + 1]
        if value != value and fp[j] == fp[j + 1]:
            value = fp[j]
    return value


def ray_cast(
    ox: float,
    oy: float,
    angles: FloatArray,
    seg_a: FloatArray,
    seg_d: FloatArray,
    max_range: float,
) -> FloatArray:
    """Distance [m] along each ray from ``(ox, oy)`` to the first segment it hits.

    ``angles`` are world-frame ray directions [rad], shape (R,). Segments run from
    ``seg_a[k]`` to ``seg_a[k] + seg_d[k]`` (shapes (N, 2)). Rays that hit nothing within
    ``max_range`` return ``max_range``. A ray starting exactly on a segment returns 0.
    """
    if seg_a.shape[0] == 0:
        return np.full(angles.shape[0], max_range)
    rx = np.cos(angles)[:, None]  # (R, 1)
    ry = np.sin(angles)[:, None]
    px = (seg_a[:, 0] - ox)[None, :]  # (1, N)
    py = (seg_a[:, 1] - oy)[None, :]
    sx = seg_d[:, 0][None, :]
    sy = seg_d[:, 1][None, :]
    # (R, N) arrays, computed in place where that saves a temporary
    inv = rx * sy
    inv -= ry * sx  # cross(r, s)
    with np.errstate(divide="ignore", invalid="ignore"):
        np.divide(1.0, inv, out=inv)
        t = (px * sy - py * sx) * inv  # distance along the ray
        u = px * ry
        u -= py * rx
        u *= inv  # fraction along the segment
    hit = t >= 0.0
    hit &= u >= 0.0
    hit &= u <= 1.0  # u in [0, 1]: inv, so t, is finite
    # the nearest hit of each ray, max_range where none is nearer
    return np.minimum.reduce(t, axis=1, initial=max_range, where=hit)


def rect_corners(
    cx: FloatArray, cy: FloatArray, heading: FloatArray, length: FloatArray, width: FloatArray
) -> FloatArray:
    """Corners of oriented rectangles, shape (M, 4, 2), counter-clockwise from rear-right.

    ``(cx, cy)`` is the rectangle centre [m], ``heading`` its long axis [rad].
    """
    c = np.cos(heading)
    s = np.sin(heading)
    hl = 0.5 * np.asarray(length, dtype=float)
    hw = 0.5 * np.asarray(width, dtype=float)
    # local corner offsets (x forward, y left): RR, FR, FL, RL
    lx = np.stack([-hl, hl, hl, -hl], axis=-1)
    ly = np.stack([-hw, -hw, hw, hw], axis=-1)
    x = np.asarray(cx, dtype=float)[..., None] + lx * c[..., None] - ly * s[..., None]
    y = np.asarray(cy, dtype=float)[..., None] + lx * s[..., None] + ly * c[..., None]
    return np.stack([x, y], axis=-1)


def _axes(corners: FloatArray) -> FloatArray:
    """Unit edge normals of rectangles (..., 2 axes, 2)."""
    e1 = corners[..., 1, :] - corners[..., 0, :]
    e2 = corners[..., 3, :] - corners[..., 0, :]
    ax = np.stack([e1, e2], axis=-2)
    return ax / np.linalg.norm(ax, axis=-1, keepdims=True)


def rects_overlap_pairs(a: FloatArray, b: FloatArray) -> NDArray[np.bool_]:
    """Separating-axis test of rectangles ``a`` (..., 4, 2) against ``b`` (..., 4, 2), pair by
    pair (the leading shapes broadcast). Touching counts as overlapping."""
    a, b = np.broadcast_arrays(a, b)
    axes = np.concatenate([_axes(a), _axes(b)], axis=-2)  # (..., 4 axes, 2)
    pa = np.einsum("...kd,...cd->...kc", axes, a)  # (..., 4 axes, 4 corners)
    pb = np.einsum("...kd,...cd->...kc", axes, b)
    separated = (pa.max(axis=-1) < pb.min(axis=-1)) | (pb.max(axis=-1) < pa.min(axis=-1))
    return ~separated.any(axis=-1)


def rects_overlap(a: FloatArray, b: FloatArray) -> NDArray[np.bool_]:
    """Separating-axis test of one rectangle ``a`` (4, 2) against many ``b`` (M, 4, 2)."""
    if b.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    return rects_overlap_pairs(a[None], b)


def _point_segment_dist(p: FloatArray, s0: FloatArray, s1: FloatArray) -> FloatArray:
    """Distance from points p (..., 2) to segments s0-s1 (..., 2), broadcasting."""
    d = s1 - s0
    dd = np.maximum((d * d).sum(-1), 1e-12)
    t = np.clip(((p - s0) * d).sum(-1) / dd, 0.0, 1.0)
    q = s0 + t[..., None] * d
    return np.linalg.norm(p - q, axis=-1)


def rect_distances(a: FloatArray, b: FloatArray) -> FloatArray:
    """Footprint-to-footprint distance [m] from rectangle ``a`` (4, 2) to each of ``b`` (M, 4, 2).

    0 where they overlap. Exact for convex quadrilaterals (min over corner-to-edge distances).
    """
    if b.shape[0] == 0:
        return np.zeros(0)
    a_s0 = a
    a_s1 = np.roll(a, -1, axis=0)
    b_s0 = b
    b_s1 = np.roll(b, -1, axis=1)
    # corners of a to edges of b: (M, 4 corners, 4 edges)
    d1 = _point_segment_dist(a[None, :, None, :], b_s0[:, None, :, :], b_s1[:, None, :, :])
    # corners of b to edges of a
    d2 = _point_segment_dist(b[:, :, None, :], a_s0[None, None, :, :], a_s1[None, None, :, :])
    dist = np.minimum(d1.min(axis=(1, 2)), d2.min(axis=(1, 2)))
    dist[rects_overlap(a, b)] = 0.0
    return dist
