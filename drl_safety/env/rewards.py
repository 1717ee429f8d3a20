"""The ``lane_limit`` reward (beyond the paper): drive in the lane at the speed limit.

Its terms, in the paper's scale (speed in km/h / 150, :data:`REWARD_SCALE` per m/s), each a
named entry of ``info["reward_terms"]``; ``v`` is the speed along the lane axis, ``v_lim`` the
lane's limit:

- ``progress``       ``min(v, v_lim)``: pays for speed up to the limit, nothing beyond;
- ``speeding``       ``-SPEEDING_WEIGHT * max(v - v_lim, 0)``: so every m/s above the limit
  loses more than the m/s below it earned;
- ``lane_offset``    ``-LANE_OFFSET_WEIGHT * |offset| * v_lim``: the offset [m] from the lane
  centreline, relative to the pay at the limit (0.5 per m: at 0.3 m it costs 15 % of the pay);
- ``heading``        ``-|v_x sin(lane heading error)|``: speed across the lane (weaving), as
  the gym_torcs reward's lateral term;
- ``lateral_accel``  ``-LATERAL_WEIGHT * max(|a_y| / grip - LATERAL_FREE, 0) * v_lim``: lateral
  acceleration above 80 % of the car's steady cornering grip (the goal's ceiling is 90 %);
- ``steering_change`` ``-STEERING_WEIGHT * |steer_t - steer_{t-1}| * v_lim``: the change of the
  steering command since the last step (0 at the first step of an episode). Off by default
  (weight 0, so the lane5 recipe trains as it did). Without it the policies steer bang-bang
  (+-0.9 every few steps on a straight, +-60 % of the grip in lateral acceleration); at 0.05 a
  flip from -0.9 to +0.9 costs 9 % of the step's pay and the policies steer smoothly, at 0.25
  they ran wide out of curves; over five seeds neither made more episodes meet the goal
  (README, Training).

The weights are the env's ``reward_speeding_weight``, ``reward_lane_offset_weight``,
``reward_lateral_weight``, ``reward_lateral_free`` and ``reward_steering_weight`` keys
(defaults: the constants below).
The weights scale with the limit so that the same offset or grip use costs the same share of the
pay on a 50 km/h and a 130 km/h road.
"""

from __future__ import annotations

import math

REWARD_SCALE = 3.6 / 150.0  # the paper: speed [km/h] / 150 -> one-step reward in about [0, 2]
SPEEDING_WEIGHT = 3.0  # per m/s above the limit, against 1 per m/s of progress below it
LANE_OFFSET_WEIGHT = 0.5  # [1/m], times the pay at the limit
LATERAL_FREE = 0.8  # share of the grip used without cost
LATERAL_WEIGHT = 5.0  # per unit of grip share above LATERAL_FREE, times the pay at the limit
STEERING_WEIGHT = 0.0  # per unit of steering command change, times the pay at the limit (off)


def lane_limit_terms(
    v_axis: float,
    v_limit: float,
    lane_offset_m: float,
    vx: float,
    heading_error: float,
    lat_accel: float,
    grip: float,
    *,
    speeding_weight: float = SPEEDING_WEIGHT,
    lane_offset_weight: float = LANE_OFFSET_WEIGHT,
    lateral_weight: float = LATERAL_WEIGHT,
    lateral_free: float = LATERAL_FREE,
    steering_change: float = 0.0,
    steering_weight: float = STEERING_WEIGHT,
) -> dict[str, float]:
    """The ``lane_limit`` reward's named terms (their sum is the step's reward).

    ``v_axis`` speed along the lane [m/s], ``v_limit`` its limit [m/s], ``lane_offset_m`` from
    the lane centreline [m], ``vx`` speed along the car [m/s], ``heading_error`` lane heading
    minus car heading [rad], ``lat_accel`` [m/s^2], ``grip`` the car's lateral limit [m/s^2],
    ``steering_change`` the steering command's change since the last step;
    the weights default to the module's constants (the env's ``reward_*`` keys set them).
    """
    pay = v_limit * REWARD_SCALE
    grip_share = abs(lat_accel) / grip if grip > 0.0 else 0.0
    return {
        "progress": min(v_axis, v_limit) * REWARD_SCALE,
        "speeding": -speeding_weight * max(v_axis - v_limit, 0.0) * REWARD_SCALE,
        "lane_offset": -lane_offset_weight * abs(lane_offset_m) * pay,
        "heading": -abs(vx * math.sin(heading_error)) * REWARD_SCALE,
        "lateral_accel": -lateral_weight * max(grip_share - lateral_free, 0.0) * pay,
        "steering_change": -steering_weight * steering_change * pay,
    }


__all__ = [
    "LANE_OFFSET_WEIGHT",
    "LATERAL_FREE",
    "LATERAL_WEIGHT",
    "REWARD_SCALE",
    "SPEEDING_WEIGHT",
    "STEERING_WEIGHT",
    "lane_limit_terms",
]
