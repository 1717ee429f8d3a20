"""Curvature of the ego's route lane ahead (the ``curvatureAhead`` observation).

A map-based input, as a car's navigation map gives it (not one of the paper's TORCS sensors):
the signed curvature [1/m] (left positive, ``1 / R``) of the lane with the ego's lane index, at
:data:`CURVATURE_AHEAD_M` metres of route ahead of the car's centre. A profile per lane index
is sampled once per env from the road geometry (:meth:`drl_safety.world.road.Road.route_pose`
every :data:`PROFILE_STEP_M`), each value the turn between the chords from half a
:data:`CURVATURE_WINDOW_M` behind the point to it and from it to half a window ahead, divided by
their mean length (exact on a circle up to the chord/arc ratio, smooth over the 1-2 m polyline
pieces of SUMO's curve shapes; an inner lane's curvature is its own, tighter one). On a closed
route the profile wraps around; on an open one it is held at its last value past the end.
Values are clipped to +-CURVATURE_MAX.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from drl_safety.env.sensors import CURVATURE_AHEAD_M
from drl_safety.world.geometry import interp_at
from drl_safety.world.road import Road, Route

PROFILE_STEP_M = 2.0  # sampling of a profile [m]
CURVATURE_WINDOW_M = 10.0  # heading change over this much path, centred [m]
CURVATURE_MAX = 0.05  # [1/m] clip (R 20 m): where a lane index's lane jumps sideways between
# edges (lanes added or dropped, e.g. at an on-ramp) the chords see a kink, not a curve


def curvature_profile(
    road: Road, route: Route, lane_index: int, step_m: float = PROFILE_STEP_M
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Route coordinates [m] and the signed curvature [1/m] of lane ``lane_index`` there."""
    half = max(1, round(0.5 * CURVATURE_WINDOW_M / step_m))
    n = max(math.ceil(route.length / step_m), 2)
    coords = (np.arange(-half, n + half + 1) * (route.length / n)).astype(np.float64)
    if not route.closed:
        coords = np.clip(coords, 0.0, route.length).astype(np.float64)
    xy = _route_points(road, route, lane_index, coords)
    back = xy[half:-half] - xy[: -2 * half]  # chord from half a window behind to the point
    front = xy[2 * half :] - xy[half:-half]  # and from the point to half a window ahead
    turn = np.arctan2(
        back[:, 0] * front[:, 1] - back[:, 1] * front[:, 0], np.sum(back * front, axis=1)
    )
    ds = 0.5 * (np.hypot(*back.T) + np.hypot(*front.T))
    kappa = np.where(ds > 1e-6, turn / np.maximum(ds, 1e-6), 0.0)
    kappa = np.clip(kappa, -CURVATURE_MAX, CURVATURE_MAX).astype(np.float64)
    return coords[half:-half].astype(np.float64), kappa


def _route_points(
    road: Road, route: Route, lane_index: int, coords: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``road.route_pose(route, c, lane_index)[:2]`` for every ``c`` of ``coords``, vectorised."""
    where = np.mod(coords, route.length) if route.closed else coords
    starts = np.array([route.edge_start[e] for e in route.edges])
    edge_of = np.clip(np.searchsorted(starts, where, side="right") - 1, 0, len(starts) - 1)
    xy = np.empty((len(where), 2))
    for k, e in enumerate(route.edges):
        sel = edge_of == k
        if not sel.any():
            continue
        lanes = road.edge_lanes[e]
        shape = road.lane_shapes[lanes[min(max(lane_index, 0), len(lanes) - 1)]]
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(shape, axis=0).T))])
        s = where[sel] - starts[k]
        xy[sel, 0] = np.interp(s, arc, shape[:, 0])
        xy[sel, 1] = np.interp(s, arc, shape[:, 1])
    return xy


class CurvatureAhead:
    """Curvature profiles of one route, one per lane index (built on first use)."""

    def __init__(self, road: Road, route: Route, ahead_m: tuple[float, ...] = CURVATURE_AHEAD_M):
        self.road, self.route = road, route
        self.ahead_m = np.asarray(ahead_m, dtype=float)
        self._ahead = self.ahead_m.tolist()
        self._profiles: dict[int, tuple[list[float], list[float]]] = {}

    def at(self, coord: float, lane_index: int) -> NDArray[np.float64]:
        """Curvature [1/m] at ``coord + ahead_m`` on lane index ``lane_index`` of the route."""
        return np.array(self.values(coord, lane_index))

    def values(self, coord: float, lane_index: int) -> list[float]:
        """:meth:`at` as floats: for five points, plain floats are several times cheaper than
        the numpy calls, and give the same numbers (``%`` is ``np.mod``, ``interp_at`` is
        ``np.interp``)."""
        profile = self._profiles.get(lane_index)
        if profile is None:
            coords, kappa = curvature_profile(self.road, self.route, lane_index)
            profile = self._profiles[lane_index] = (coords.tolist(), kappa.tolist())
        coords_l, kappa_l = profile
        length = self.route.length if self.route.closed else None
        out: list[float] = []
        for a in self._ahead:
            where = coord + a
            if length is not None:
                where %= length
            out.append(interp_at(where, coords_l, kappa_l))
        return out


__all__ = ["CURVATURE_AHEAD_M", "CurvatureAhead", "curvature_profile"]
