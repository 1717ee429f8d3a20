"""Rule 11 of the shield (:mod:`drl_safety.controllers.shield`): the swept path of a tight turn.

A car turns no tighter than its full lock allows (7 m for the default car at 21 degrees of
wheel angle); a city junction path is often tighter (4-6 m), so a car following it swings
wide, into the lane of the oncoming traffic or across the crossing street's stop line, as a
truck does. Rule 3b steers such turns along the route's path; rule 11 says *when*: before
every step of a tight turn the ego's motion is predicted along the path with the same pure
pursuit law (kinematic bicycle from the rear axle, steering clipped to full lock, at the
ego's speed but at least a creep speed, :func:`pursuit_poses`), and each other vehicle's
footprint is extrapolated along its heading at its speed (``neighbourPoses``, the radar's
view). A predicted pose of the ego conflicts with a vehicle when the ego's footprint there,
widened by a margin, overlaps the rectangle that vehicle's footprint sweeps while the ego may
be there: from half to twice the predicted time, plus a slack (the ego may go slower or
faster than predicted); other vehicles may also speed up (to the lane's limit). The ego then
stops at the last pose before the first conflicting one where it could stand to the end of
the horizon (:func:`stop_pose`; the shield brakes for it as for a standing obstacle, with
RSS's response), and goes when the others have passed: it waits for the oncoming car instead
of swinging into it.

Vehicles heading the ego's way (within ``same_direction_rad``) are left to the other rules: a
leader to rule 1, a car alongside to rule 2, a follower is responsible for its own gap.

Found on the test town (``tests/road_helpers.build_city``): a right turn from a two-lane
street into a one-lane one; the ego, stopped mid-turn behind a car, set off and its front
corner swung 0.8 m into the street's oncoming lane, where a car coming the other way hit it.

Pure numpy; everything in the ego frame at the current step (x forward, y left, from the
ego's centre; headings relative to the ego's).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from drl_safety.world.geometry import rect_corners, rects_overlap_pairs

FloatArray = NDArray[np.float64]


def _along(path: FloatArray, ahead: FloatArray, q: FloatArray) -> FloatArray:
    """The points (N, 2) ``q`` metres along the path (points ``path`` at arc lengths
    ``ahead``), continued straight beyond its ends."""
    i = np.clip(np.searchsorted(ahead, q) - 1, 0, len(ahead) - 2)
    f = (q - ahead[i]) / (ahead[i + 1] - ahead[i])
    return path[i] + f[:, None] * (path[i + 1] - path[i])


def pursuit_poses(
    path: FloatArray,
    ahead: FloatArray,
    *,
    speed_mps: float,
    step_s: float,
    n_steps: int,
    lookahead_m: float,
    wheelbase_m: float,
    rear_axle_m: float,
    max_wheel_angle_rad: float,
) -> tuple[FloatArray, FloatArray]:
    """The ego's predicted poses following ``path`` by pure pursuit at a constant speed.

    ``path`` (P, 2): points of the route's path in the ego frame at arc lengths ``ahead`` (P,)
    from the ego's projection onto it (the ``pathAhead`` key). Each step the look-ahead point
    lies ``lookahead_m`` beyond the distance travelled along the path; the arc from the rear
    axle to it gives the curvature ``2 y / (x^2 + y^2)`` (in the predicted car's frame),
    clipped to ``tan(max_wheel_angle) / wheelbase``; the rear axle moves on it (kinematic
    bicycle). Returns ``(poses, travelled)``: (n_steps + 1, 3) centre x, y and heading at
    t = 0, step_s, ..., and the distance travelled [m] to each.
    """
    kappa_max = math.tan(max_wheel_angle_rad) / wheelbase_m
    rx, ry, psi = -rear_axle_m, 0.0, 0.0  # the rear axle, from the centre at t = 0
    ds = speed_mps * step_s
    targets = _along(path, ahead, ds * np.arange(n_steps, dtype=float) + lookahead_m).tolist()
    out = [(0.0, 0.0, 0.0)]
    for tx, ty in targets:
        c, s = math.cos(psi), math.sin(psi)
        lx = (tx - rx) * c + (ty - ry) * s
        ly = (ty - ry) * c - (tx - rx) * s
        chord2 = lx * lx + ly * ly
        kappa = 2.0 * ly / chord2 if chord2 > 1e-9 else 0.0
        kappa = min(max(kappa, -kappa_max), kappa_max)
        # exact arc of length ds at curvature kappa
        dpsi = kappa * ds
        if abs(dpsi) > 1e-9:
            rx += (math.sin(psi + dpsi) - s) / kappa
            ry += (c - math.cos(psi + dpsi)) / kappa
        else:
            rx += ds * c
            ry += ds * s
        psi += dpsi
        out.append((rx + rear_axle_m * math.cos(psi), ry + rear_axle_m * math.sin(psi), psi))
    poses = np.array(out)
    return poses, ds * np.arange(n_steps + 1, dtype=float)


def _swept(
    others: FloatArray, t0: FloatArray, t1: FloatArray, accel_mps2: float, speed_cap_mps: float
) -> tuple[FloatArray, FloatArray]:
    """Centres (K, M, 2) and half sizes (K, M, 2) of the rectangles vehicle j's footprint
    sweeps from ``t0[k]`` to ``t1[k]``: from where it is at ``t0`` at its speed to where it is
    at ``t1`` accelerating at ``accel_mps2`` up to ``max(speed, speed_cap_mps)``."""
    v = others[None, :, 3]
    vmax = np.maximum(v, speed_cap_mps)
    near = v * t0[:, None]
    if accel_mps2 > 0.0:
        t_cap = (vmax - v) / accel_mps2  # when it reaches vmax
        tt = t1[:, None]
        a_part = np.minimum(tt, t_cap)
        far = v * tt + 0.5 * accel_mps2 * a_part * a_part + (vmax - v) * np.maximum(tt - t_cap, 0.0)
    else:
        far = v * t1[:, None]
    u = np.stack((np.cos(others[:, 2]), np.sin(others[:, 2])), axis=-1)  # (M, 2)
    centres = others[None, :, :2] + (0.5 * (near + far))[..., None] * u[None]
    half = np.empty(centres.shape)
    half[..., 0] = 0.5 * others[None, :, 4] + 0.5 * (far - near)
    half[..., 1] = 0.5 * others[None, :, 5]
    return centres, half


def _hits(
    poses: FloatArray,
    others: FloatArray,
    t0: FloatArray,
    t1: FloatArray,
    half_ego: FloatArray,
    accel_mps2: float,
    speed_cap_mps: float,
) -> NDArray[np.bool_]:
    """(K,) whether the ego's (widened) footprint at each pose overlaps a swept rectangle."""
    centres, half = _swept(others, t0, t1, accel_mps2, speed_cap_mps)
    k, m = centres.shape[:2]
    ego = rect_corners(
        poses[:, 0], poses[:, 1], poses[:, 2], 2.0 * half_ego[0], 2.0 * half_ego[1]
    )  # (K, 4, 2)
    swept = rect_corners(
        centres[..., 0],
        centres[..., 1],
        np.broadcast_to(others[None, :, 2], (k, m)),
        2.0 * half[..., 0],
        2.0 * half[..., 1],
    )  # (K, M, 4, 2)
    return np.asarray(rects_overlap_pairs(ego[:, None], swept).any(axis=1), dtype=bool)


def stop_pose(
    poses: FloatArray,
    times_s: FloatArray,
    others: FloatArray,
    *,
    ego_length_m: float,
    ego_width_m: float,
    margin_m: float,
    time_factor: float,
    slack_s: float,
    same_direction_rad: float,
    accel_mps2: float = 0.0,
    speed_cap_mps: float = 0.0,
) -> int | None:
    """Where the ego must stop along its predicted turn: None where no pose conflicts, else the
    index of the last pose before the first conflicting one (from 1) at which the ego could
    stand until the end of the horizon without conflict, 0 (where it is) if none can.

    ``poses`` (K, 3) and ``times_s`` (K,): the ego's predicted centre, heading and time;
    ``others`` (M, 6): x, y, heading, speed, length, width of the other vehicles (ego frame).
    The ego at pose k, its footprint widened by ``margin_m`` on every side, may be there from
    ``t_k / time_factor`` to ``t_k * time_factor + slack_s`` (standing: to ``t_K * time_factor +
    slack_s``); over that window vehicle j moves straight along its heading from where constant
    speed puts it to where accelerating at ``accel_mps2`` (up to ``max(speed, speed_cap_mps)``)
    does, sweeping a rectangle its length plus the distance between long. Vehicles within
    ``same_direction_rad`` of the ego's heading are skipped (module docstring)."""
    if others.shape[0] == 0 or poses.shape[0] < 2:
        return None
    o = others[np.abs(others[:, 2]) >= same_direction_rad]
    if o.shape[0] == 0:
        return None
    half_ego = np.array([0.5 * ego_length_m + margin_m, 0.5 * ego_width_m + margin_m])
    # only vehicles that can reach the ego's predicted footprints within the horizon
    t_end = times_s[-1] * time_factor + slack_s
    v = o[:, 3]
    reach = np.minimum(
        v * t_end + 0.5 * accel_mps2 * t_end * t_end, np.maximum(v, speed_cap_mps) * t_end
    )
    ego_reach = float(np.hypot(poses[:, 0], poses[:, 1]).max()) + float(np.hypot(*half_ego))
    o = o[np.hypot(o[:, 0], o[:, 1]) <= ego_reach + reach + 0.5 * np.hypot(o[:, 4], o[:, 5])]
    if o.shape[0] == 0:
        return None
    p, t = poses[1:], times_s[1:]
    t0 = t / time_factor
    moving = _hits(p, o, t0, t * time_factor + slack_s, half_ego, accel_mps2, speed_cap_mps)
    idx = np.flatnonzero(moving)
    if not idx.size:
        return None
    k = int(idx[0]) + 1  # first conflicting pose
    if k == 1:
        return 0
    end = np.full(k - 1, t_end)
    standing = _hits(poses[1:k], o, t0[: k - 1], end, half_ego, accel_mps2, speed_cap_mps)
    free = np.flatnonzero(~standing)
    return int(free[-1]) + 1 if free.size else 0
