"""The controllers' reading of the ``laneChoice`` key (drl_safety.env.lanes): which lanes exist
beside the ego's and which of them continue along its route."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from drl_safety.env.sensors import LANE_CHOICE_FIELDS, LANE_CHOICE_KEY


@dataclass(frozen=True, slots=True)
class LaneChoice:
    """Lanes beside the ego's (same direction, drivable) and where the route goes on."""

    lanes_left: int
    lanes_right: int
    left_continues: bool
    here_continues: bool
    right_continues: bool
    in_junction: bool

    def exists(self, side: int) -> bool:
        """A lane on ``side`` (+1 left, -1 right) of the ego's, outside a junction."""
        n = self.lanes_left if side > 0 else self.lanes_right
        return n > 0 and not self.in_junction

    def continues(self, side: int) -> bool:
        """The lane on ``side`` (+1 left, 0 the ego's, -1 right) connects to the route's next
        edge."""
        if side == 0:
            return self.here_continues
        return self.left_continues if side > 0 else self.right_continues

    def seen_from(self, k: int) -> LaneChoice:
        """The same lanes seen from the lane ``k`` places to the left (+) or right (-) of the
        reference lane: where the ego occupies a lane beside its reference (the env hands the
        reference over to a lane that continues before a lane that does not ends).

        A lane two or more places from the reference is known only by its count; on the side
        of ``k`` it does not continue (the reference is the nearest lane that does), on the far
        side it is taken to continue like the reference's neighbour there."""

        def cont(j: int) -> bool:
            if abs(j) <= 1:
                return self.continues(j)
            if k != 0 and (j > 0) == (k > 0):
                return False
            return self.continues(1 if j > 0 else -1)

        return LaneChoice(
            lanes_left=max(self.lanes_left - k, 0),
            lanes_right=max(self.lanes_right + k, 0),
            left_continues=cont(k + 1),
            here_continues=cont(k),
            right_continues=cont(k - 1),
            in_junction=self.in_junction,
        )


def read_lane_choice(obs: Mapping[str, np.ndarray]) -> LaneChoice | None:
    """The ``laneChoice`` key of ``obs`` (None where the observation has none).

    Raises:
        ValueError: the key has the wrong number of values (named in the message).
    """
    raw = obs.get(LANE_CHOICE_KEY)
    if raw is None:
        return None
    v = np.asarray(raw, dtype=float).ravel()
    if v.shape[0] != len(LANE_CHOICE_FIELDS):
        raise ValueError(
            f"{LANE_CHOICE_KEY!r} has {v.shape[0]} values, expected {len(LANE_CHOICE_FIELDS)} "
            f"({', '.join(LANE_CHOICE_FIELDS)})"
        )
    return LaneChoice(
        lanes_left=round(v[0]),
        lanes_right=round(v[1]),
        left_continues=v[2] > 0.5,
        here_continues=v[3] > 0.5,
        right_continues=v[4] > 0.5,
        in_junction=v[5] > 0.5,
    )


__all__ = ["LaneChoice", "read_lane_choice"]
