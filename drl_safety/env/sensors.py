"""TORCS/SCR sensors (Loiacono et al. 2013) computed from the ego state, the road and opponents.

Sign conventions (one place): ray angles are degrees relative to the car heading,
counter-clockwise positive (positive = left); index 0 of a fan is its rightmost ray. Opponent
sector ``i`` covers ego-frame angles ``[-pi + i*pi/18, -pi + (i+1)*pi/18)``: sector 0 starts
directly behind the car on its right, 9 is right, 18 starts straight ahead going left, 27 is
left. Opponent distances are centre to centre (as TORCS), capped at the range (200 m).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from drl_safety.config import Config, param
from drl_safety.errors import ConfigError
from drl_safety.world.geometry import FloatArray, ray_cast

SENSOR_RANGE_M = 200.0  # TORCS rangefinder and opponent range [m]
N_SECTORS = 36
SECTOR_WIDTH = 2.0 * math.pi / N_SECTORS  # [rad]
SECTOR_CENTRES = -math.pi + (np.arange(N_SECTORS) + 0.5) * SECTOR_WIDTH  # [rad], ego frame
SECTOR_CENTRES.setflags(write=False)
FEW_OPPONENTS = 48  # up to this many, opponent_sectors runs on plain floats (faster up to ~50)

TRACK_PRESETS: dict[str, tuple[float, ...]] = {
    # SCR manual default: -90..+90 degrees every 10 degrees
    "scr": tuple(float(a) for a in range(-90, 91, 10)),
    # gym_torcs fan, denser straight ahead
    "gym_torcs": (
        -45,
        -19,
        -12,
        -7,
        -4,
        -2.5,
        -1.7,
        -1,
        -0.5,
        0,
        0.5,
        1,
        1.7,
        2.5,
        4,
        7,
        12,
        19,
        45,
    ),
}

#: The ``neighbours`` observation (the safety layer's input, drl_safety.controllers.shield): one
#: row per other vehicle within NEIGHBOUR_RANGE_M, nearest first, zero rows padding, columns
#: NEIGHBOUR_COLUMNS in road (Frenet) coordinates of the ego's lane (README, driving_env).
NEIGHBOURS_KEY = "neighbours"
N_NEIGHBOURS = 16
NEIGHBOUR_RANGE_M = SENSOR_RANGE_M
NEIGHBOUR_COLUMNS = ("present", "s_gap", "d", "v_long", "v_lat", "length", "width", "decel")
NEIGHBOURS_SHAPE = (N_NEIGHBOURS, len(NEIGHBOUR_COLUMNS))
#: The same vehicles, row for row, as a radar sees them (drl_safety.controllers.sweep): the
#: centre (x forward, y left) [m] in the ego frame from the ego's centre, the heading relative
#: to the ego's [rad, wrapped to (-pi, pi]] and the speed [m/s]; padding rows all zeros (the
#: ``present`` column of ``neighbours`` says which rows are vehicles). Not part of the paper's
#: DDPG inputs.
NEIGHBOUR_POSES_KEY = "neighbourPoses"
NEIGHBOUR_POSE_COLUMNS = ("x", "y", "heading", "speed")
NEIGHBOUR_POSES_SHAPE = (N_NEIGHBOURS, len(NEIGHBOUR_POSE_COLUMNS))

#: The next traffic light on the ego's route (README "Signals"): ``signalDistance`` is the
#: distance [m] from the ego's front bumper to the stop line of its next signal within
#: SIGNAL_RANGE_M (SIGNAL_RANGE_M when there is none); ``signalState`` is one-hot over
#: SIGNAL_STATES (all zero when there is none). Not part of the paper's DDPG inputs.
SIGNAL_DISTANCE_KEY = "signalDistance"
SIGNAL_STATE_KEY = "signalState"
SIGNAL_STATES = ("red", "amber", "green")
SIGNAL_RANGE_M = SENSOR_RANGE_M

#: The lanes the ego may change to (README "Lanes available", drl_safety.env.lanes): counts of
#: the route edge's drivable same-direction lanes left and right of the reference lane, whether
#: the lane left / the reference lane / the lane right connects to the route's next edge (1/0),
#: and 1 inside a junction. Not part of the paper's DDPG inputs.
LANE_CHOICE_KEY = "laneChoice"
LANE_CHOICE_FIELDS = (
    "lanesLeft",
    "lanesRight",
    "leftContinues",
    "hereContinues",
    "rightContinues",
    "inJunction",
)

#: The route's next turn (README "Lanes available", drl_safety.env.lanes): the distance [m]
#: along the reference lane to the route's next junction path (0 inside a junction) and that
#: path's radius [m] (its length over its heading change), both capped at TURN_RANGE_M (a
#: straight path: radius TURN_RANGE_M; the route's last edge: both). Not part of the paper's
#: DDPG inputs.
TURN_AHEAD_KEY = "turnAhead"
TURN_RANGE_M = SENSOR_RANGE_M

#: The route's path ahead (drl_safety.env.lanes.PathAhead): the points of the reference lane's
#: centreline continued along the route (through the junction path to the route's next edge
#: and on) at PATH_AHEAD_M metres of path ahead of the ego's projection onto it, as (x forward,
#: y left) [m] in the ego frame from its centre. A navigation map's path, not one of the paper's
#: DDPG inputs.
PATH_AHEAD_KEY = "pathAhead"
PATH_AHEAD_M: tuple[float, ...] = (2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 14.0)
PATH_AHEAD_SHAPE = (len(PATH_AHEAD_M), 2)

CURVATURE_AHEAD_M: tuple[float, ...] = (0.0, 25.0, 50.0, 100.0, 150.0)
"""Look-ahead distances of the ``curvatureAhead`` values [m of route ahead of the car centre]
(:mod:`drl_safety.env.lookahead` computes them)."""

# Observation keys and their (size, low, high, normalising scale) for the flat vector; a key of
# OBS_SHAPES has that shape (``size`` values in all, flattened row by row).
OBS_LAYOUT: dict[str, tuple[int, float, float, float]] = {
    "angle": (1, -math.pi, math.pi, math.pi),
    "trackPos": (1, -np.inf, np.inf, 1.0),
    "speedX": (1, -np.inf, np.inf, 50.0),
    "speedY": (1, -np.inf, np.inf, 50.0),
    "rpm": (1, 0.0, np.inf, 10000.0),
    "wheelSpinVel": (4, -np.inf, np.inf, 200.0),
    "track": (19, -1.0, SENSOR_RANGE_M, SENSOR_RANGE_M),
    "focus": (5, -1.0, SENSOR_RANGE_M, SENSOR_RANGE_M),
    "opponents": (N_SECTORS, 0.0, SENSOR_RANGE_M, SENSOR_RANGE_M),
    "laneOffset": (1, -np.inf, np.inf, 3.2),
    "laneHeadingError": (1, -math.pi, math.pi, math.pi),
    "laneWidth": (1, 0.0, np.inf, 3.2),
    "speedLimit": (1, 0.0, np.inf, 50.0),
    "sumoSafeSpeed": (1, 0.0, np.inf, 50.0),
    # curvature [1/m] of the route lane at CURVATURE_AHEAD_M ahead (env.lookahead)
    "curvatureAhead": (len(CURVATURE_AHEAD_M), -np.inf, np.inf, 0.02),
    # speedX over the lane's limit (1.0: at the limit) and the lateral acceleration
    # speedX^2 * curvatureAhead would need, over the car's steady grip (signed, left +)
    "speedRatio": (1, -np.inf, np.inf, 1.0),
    "latAccelAhead": (5, -np.inf, np.inf, 1.0),
    NEIGHBOURS_KEY: (N_NEIGHBOURS * len(NEIGHBOUR_COLUMNS), -np.inf, np.inf, SENSOR_RANGE_M),
    NEIGHBOUR_POSES_KEY: (
        N_NEIGHBOURS * len(NEIGHBOUR_POSE_COLUMNS),
        -np.inf,
        np.inf,
        SENSOR_RANGE_M,
    ),
    SIGNAL_DISTANCE_KEY: (1, 0.0, SIGNAL_RANGE_M, SIGNAL_RANGE_M),
    SIGNAL_STATE_KEY: (len(SIGNAL_STATES), 0.0, 1.0, 1.0),
    LANE_CHOICE_KEY: (len(LANE_CHOICE_FIELDS), 0.0, np.inf, 1.0),
    TURN_AHEAD_KEY: (2, 0.0, TURN_RANGE_M, TURN_RANGE_M),
    PATH_AHEAD_KEY: (2 * len(PATH_AHEAD_M), -np.inf, np.inf, SENSOR_RANGE_M),
}
#: Keys whose observation is not a vector.
OBS_SHAPES: dict[str, tuple[int, ...]] = {
    NEIGHBOURS_KEY: NEIGHBOURS_SHAPE,
    NEIGHBOUR_POSES_KEY: NEIGHBOUR_POSES_SHAPE,
    PATH_AHEAD_KEY: PATH_AHEAD_SHAPE,
}

# The paper's DDPG inputs (section 4.1): no opponent sensors.
DDPG_KEYS: tuple[str, ...] = (
    "focus",
    "track",
    "speedX",
    "speedY",
    "rpm",
    "wheelSpinVel",
    "trackPos",
    "angle",
)


@dataclass(frozen=True)
class SensorConfig(Config):
    """Rangefinder configuration. Angles in degrees relative to the heading, positive = left."""

    track_preset: str | None = param(
        "gym_torcs", help=f"rangefinder fan, one of {sorted(TRACK_PRESETS)}"
    )
    track_angles_deg: tuple[float, ...] | None = param(
        None, unit="deg", ge=-180.0, le=180.0, help="19 angles, overriding the preset"
    )
    focus_deg: float = param(0.0, unit="deg", ge=-90.0, le=90.0, help="focus direction")
    range_m: float = param(SENSOR_RANGE_M, unit="m", gt=0.0, help="rangefinder range")

    def check(self) -> None:
        if self.track_angles_deg is None:
            if self.track_preset not in TRACK_PRESETS:
                raise self.fail(
                    "track_preset",
                    f"unknown sensor preset; choose one of {sorted(TRACK_PRESETS)}",
                )
        elif len(self.track_angles_deg) != 19:
            raise self.fail("track_angles_deg", "need 19 finite angles in [-180, 180] degrees")

    @property
    def track_angles(self) -> FloatArray:
        """Rangefinder angles [rad], relative to the heading."""
        deg = self.track_angles_deg or TRACK_PRESETS[str(self.track_preset)]
        return np.radians(np.asarray(deg, dtype=float))

    @property
    def focus_angles(self) -> FloatArray:
        """The five focus-sensor angles [rad]: focus-2 .. focus+2 degrees."""
        return np.radians(self.focus_deg + np.arange(-2.0, 3.0))


def rangefinders(
    x: float,
    y: float,
    heading: float,
    rel_angles: FloatArray,
    seg_a: FloatArray,
    seg_d: FloatArray,
    range_m: float,
) -> FloatArray:
    """Distances [m] from ``(x, y)`` along heading-relative rays to the road boundary.

    When every ray points within +-90 degrees of the heading, segments wholly behind the car
    cannot be hit and are dropped before the (rays x segments) intersection.
    """
    if seg_a.shape[0] > 32 and float(np.abs(rel_angles).max()) <= 0.5 * math.pi:
        c, s = math.cos(heading), math.sin(heading)
        ahead0 = (seg_a[:, 0] - x) * c + (seg_a[:, 1] - y) * s
        ahead1 = ahead0 + seg_d[:, 0] * c + seg_d[:, 1] * s
        keep = (ahead0 >= 0.0) | (ahead1 >= 0.0)
        seg_a, seg_d = seg_a[keep], seg_d[keep]
    return ray_cast(x, y, rel_angles + heading, seg_a, seg_d, range_m)


def opponent_sectors(
    x: float, y: float, heading: float, opp_xy: FloatArray, range_m: float = SENSOR_RANGE_M
) -> tuple[FloatArray, FloatArray]:
    """36 sector distances [m] to the closest opponent centre, and each opponent's distance.

    ``opp_xy`` (M, 2) holds opponent centres in world coordinates.
    """
    if opp_xy.shape[0] == 0:
        return np.full(N_SECTORS, range_m), np.zeros(0)
    dx = opp_xy[:, 0] - x
    dy = opp_xy[:, 1] - y
    dist = np.hypot(dx, dy)
    c, s = math.cos(heading), math.sin(heading)
    if dx.shape[0] > FEW_OPPONENTS:
        phi = np.arctan2(-s * dx + c * dy, c * dx + s * dy)  # ego-frame angle
        sector = np.floor((phi + math.pi) / SECTOR_WIDTH).astype(np.intp) % N_SECTORS
        out = np.full(N_SECTORS, range_m)
        np.minimum.at(out, sector, np.minimum(dist, range_m))
        return out, dist
    # a few opponents: plain floats beat a dozen numpy calls (math.atan2 and math.floor give
    # np.arctan2's and np.floor's values), and a loop beats ufunc.at
    best = [float(range_m)] * N_SECTORS
    pi, width = math.pi, SECTOR_WIDTH
    for ox, oy, d in zip(dx.tolist(), dy.tolist(), dist.tolist(), strict=True):
        angle = math.atan2(-s * ox + c * oy, c * ox + s * oy)
        k = math.floor((angle + pi) / width) % N_SECTORS
        if d < best[k]:
            best[k] = d
    return np.array(best), dist


def flatten(
    obs: Mapping[str, NDArray[np.floating]],
    keys: Sequence[str] = DDPG_KEYS,
) -> NDArray[np.float32]:
    """Concatenate ``keys`` of an observation into one vector, each scaled to about [-1, 1]."""
    return np.concatenate(
        [np.asarray(obs[k], dtype=np.float32).ravel() / np.float32(OBS_LAYOUT[k][3]) for k in keys]
    ).astype(np.float32, copy=False)


#: Row keys for :func:`mirror_map`: (columns per row, the columns that change sign).
_ROW_FLIPS: dict[str, tuple[int, tuple[int, ...]]] = {
    NEIGHBOURS_KEY: (len(NEIGHBOUR_COLUMNS), (2, 4)),  # d, v_lat
    NEIGHBOUR_POSES_KEY: (len(NEIGHBOUR_POSE_COLUMNS), (1, 2)),  # y, heading
}


def mirror_map(
    keys: Sequence[str] = DDPG_KEYS,
    track_angles_deg: Sequence[float] | None = None,
    focus_deg: float = 0.0,
) -> tuple[NDArray[np.intp], NDArray[np.float32]]:
    """Index permutation and signs that mirror a :func:`flatten` vector left <-> right.

    ``mirrored = flat[perm] * sign`` is the observation of the same state on the mirror-image
    road: fans reversed, wheel pairs swapped, lateral quantities negated. Needs a fan symmetric
    about the heading (both presets are) and focus straight ahead.
    """
    fan = np.asarray(
        track_angles_deg if track_angles_deg is not None else TRACK_PRESETS["gym_torcs"],
        dtype=float,
    )
    if not np.allclose(fan, -fan[::-1]) or focus_deg != 0.0:
        raise ConfigError(
            "mirror_map",
            "track_angles_deg/focus_deg",
            (tuple(fan), focus_deg),
            "mirroring needs a fan symmetric about the heading and focus 0",
        )
    flip = {
        "speedY",
        "trackPos",
        "angle",
        "laneOffset",
        "laneHeadingError",
        "curvatureAhead",
        "latAccelAhead",
    }
    perm: list[int] = []
    sign: list[float] = []
    start = 0
    for k in keys:
        n = len(fan) if k == "track" else OBS_LAYOUT[k][0]
        if k in ("track", "focus"):
            local = list(range(n - 1, -1, -1))
        elif k in _ROW_FLIPS:  # per-vehicle rows: the lateral columns change sign
            width, flipped = _ROW_FLIPS[k]
            perm.extend(range(start, start + n))
            sign.extend(-1.0 if i % width in flipped else 1.0 for i in range(n))
            start += n
            continue
        elif k == "wheelSpinVel":
            local = [1, 0, 3, 2]  # FL <-> FR, RL <-> RR
        elif k == "opponents":
            # sector i (angles [-pi + i w, ...)) mirrors to sector N - 1 - i
            local = list(range(n - 1, -1, -1))
        else:
            local = list(range(n))
        perm.extend(start + i for i in local)
        sign.extend([-1.0 if k in flip else 1.0] * n)
        start += n
    return np.asarray(perm, dtype=np.intp), np.asarray(sign, dtype=np.float32)


def flat_size(keys: Sequence[str] = DDPG_KEYS) -> int:
    """Length of :func:`flatten`'s output for ``keys``."""
    return sum(OBS_LAYOUT[k][0] for k in keys)
