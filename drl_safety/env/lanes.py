"""The ``laneChoice`` key: the lanes the ego may change to on its route edge.

For the ego's reference lane (:mod:`drl_safety.env.route`, the lane ``laneOffset`` and the
``neighbours`` rows are measured against) the key holds, in the order of
:data:`~drl_safety.env.sensors.LANE_CHOICE_FIELDS`:

- ``lanesLeft``, ``lanesRight``: the number of the edge's lanes the ego may drive on
  (same direction, its vehicle class allowed) to the left / right of the reference lane; the
  opposite carriageway, sidewalks, bus and bike lanes are not counted;
- ``leftContinues``, ``hereContinues``, ``rightContinues``: 1 where the lane to the left, the
  reference lane itself, the lane to the right connects to the route's next edge (SUMO's
  "best lanes", :attr:`drl_safety.world.road.Route.connecting`), else 0 (0 also where there
  is no such lane); on the last edge of an open route, and on edges off the route, every lane
  continues;
- ``inJunction``: 1 on an internal (junction) lane, where there is no lane to change to
  (both counts 0, ``hereContinues`` 1).

The values depend only on the lane, so they are computed once per lane and cached (read-only
arrays shared by every step on that lane).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from drl_safety.env.sensors import LANE_CHOICE_FIELDS
from drl_safety.world.road import Road, Route


class LaneChoices:
    """The ``laneChoice`` values of each lane of ``road`` for ``route`` (module docstring)."""

    def __init__(self, road: Road, route: Route) -> None:
        self.road = road
        self.route = route
        self._cache: dict[int, NDArray[np.float32]] = {}

    def __call__(self, lane: int) -> NDArray[np.float32]:
        """The key's values for Road lane index ``lane`` (a read-only array)."""
        out = self._cache.get(lane)
        if out is None:
            out = np.array(self._compute(lane), np.float32)
            out.setflags(write=False)
            self._cache[lane] = out
        return out

    def _compute(self, lane: int) -> tuple[float, ...]:
        info = self.road.lanes[lane]
        if info.internal:
            return (0.0, 0.0, 0.0, 1.0, 0.0, 1.0)
        by_index = {self.road.lanes[k].index: k for k in self.road.edge_lanes[info.edge_id]}
        conn = self.route.connecting.get(info.edge_id)

        def continues(index: int) -> float:
            k = by_index.get(index)
            if k is None:
                return 0.0
            return 1.0 if conn is None or not conn or k in conn else 0.0

        i = info.index
        left = sum(1 for j in by_index if j > i)
        right = sum(1 for j in by_index if j < i)
        values = (left, right, continues(i + 1), continues(i), continues(i - 1), 0.0)
        assert len(values) == len(LANE_CHOICE_FIELDS)
        return tuple(float(v) for v in values)


__all__ = ["LaneChoices"]
