"""A safety layer (shield) around any controller: RSS distances, lateral and road-edge clamps,
a curve-speed cap, MOBIL overtaking. Pure numpy; it sees observations only.

``Shield(inner, config, vehicle, step_length_s=...)`` returns ``inner``'s command where it is
safe and the nearest safe command where it is not (issue 9, parts 2 and 3). Every step it
decides again, so its response time ``rho`` is the env step (0.1 s): the env applies each
action for exactly one step, with no delay and no brake lag (``world/vehicle.py``).

1. **Longitudinal** (RSS, Shalev-Shwartz, Shammah, Shashua 2017, Definition 1, in
   :mod:`drl_safety.rss`): for every vehicle ahead in the ego's path, with the bumper-to-bumper
   gap ``s_gap - (L_ego + L_other) / 2``, the acceleration is capped by
   :func:`drl_safety.rss.acceleration_bound`: unchanged where even full throttle keeps the RSS
   safe distance; where it does not, the acceleration that keeps the gap at the safe distance
   after the response time; inside the safe distance, braking at least at
   :func:`drl_safety.rss.proper_braking` (the constant deceleration that never touches the
   leader braking at up to its maximum: it stops behind the leader's stopping point and, where
   it must brake harder than the leader, the gap stays positive when the speeds meet), up to
   the ego's full brake (command -1). Every safe distance has ``stop_margin_m`` (1 m) added:
   RSS's own leaves 0 m once both cars stand, and SUMO's collision check (lane positions,
   ``--collision.mingap-factor 0``) flags gaps that our footprints see as a few
   centimetres. The others' braking ``b_max`` is their ``decel`` column but at least
   ``b_max_other_min_mps2`` = 9 m/s^2 (SUMO's passenger ``emergencyDecel``): the env's
   default column is SUMO's ``decel`` (4.5), which the braking events (7-9 m/s^2) and SUMO's
   own drivers in emergencies exceed; the ego's ``b_min`` is half its full brake (SUMO's
   decel / emergencyDecel ratio). A vehicle is in the path when it is ahead (one alongside,
   overlapping along the lane but not across it, is left to the lateral rule) and its
   footprint, widened by its worst-case lateral travel
   (:func:`drl_safety.rss.lateral_displacement`) in the direction it moves, overlaps the lanes
   the ego occupies by more than 0.15 m (the ego's footprint widened likewise, plus the target
   lane of a lane change), or when the lateral RSS distance to it is violated (a cut-in).
2. **Lateral** (RSS Definition 6, with the ego's part predicted instead of assumed): a vehicle
   beside the ego that is longitudinally not safe (footprints overlapping along the lane, or
   inside either car's longitudinal safe distance) bounds the ego's lateral motion at its near
   side less the margin ``mu`` (0.6 m, SUMO's minGapLat) and its own worst-case lateral travel
   towards the ego. A steering command is allowed if, held for the response time, it leaves
   a recovery (full lock away, yaw rate capped at ``recovery_lat_accel_fraction`` = half the
   cornering limit, until the course is parallel to the road) whose predicted footprint stays
   inside that bound. The prediction (``lagged_lateral_model``, the default) is the linear
   single-track model's: each command's steady-state lateral acceleration with understeer,
   the recovery building up at the ego's yaw lag (``yaw_lag_s`` = 0.2 s, measured on the
   single-track model); with the option off, a kinematic bicycle (instant yaw) holding the
   command for the response time plus the yaw lag, which overstates the excursion by a third
   more. Steering away is free; where no command keeps the bound (already inside it), the one
   that intrudes least.
   **2b. Lane lines**: the inner controller may cross into the next lane only where that lane
   is *acceptable*: it continues along the route (with the ``laneChoice`` key; rule 10), RSS
   holds there for the new leader and follower (:meth:`Shield.lane_safe`) and MOBIL's
   incentive is at least ``-a_threshold`` (nobody is worse off by more than the changing
   threshold: on an empty road it is 0). Elsewhere the line is a bound like a
   vehicle's, ``lane_line_margin_m`` (0.1 m) inside it. So the learner changes lanes freely on
   a free road, and after an overtake it does not steer back in front of or behind the car it
   passed until that is safe and no worse.
3. **Road edge**: the same prediction (command for the response time and the yaw lag, then
   the recovery) relative to the road's edges, the road's curvature fitted to the rangefinder
   hits on each side; the steering is clamped so that the car's footprint stays
   ``road_edge_margin_m`` (0.3 m) inside the edges, and wins over the vehicle bounds. The edges
   come from the rangefinders more than 30 degrees off the heading (``track``, angles
   ``track_angles_deg``, the env's preset); without such rays, from the current lane's edges
   (``laneWidth``, ``laneOffset``), which also rules out lane changes. (Until today the
   command was held over the whole 1 s horizon: a bang-bang learner was clamped at 30-40 % of
   the steps on free roads although one step later the shield can always steer back.)
   **3b. Tight junction turns** (the ``pathAhead`` and ``turnAhead`` keys; flag ``turn``):
   from ``turn_steer_ahead_s`` (2 s, at least 6 m) before a junction path of radius below
   ``turn_steer_radius_m`` (30 m) through it, and after it until the car is back on its lane
   (``|laneOffset|`` < 0.3 m, heading error < 0.05 rad, at most 3 s), the shield steers along
   the route's path instead of the inner controller: pure pursuit from the rear axle to the
   path point ``pursuit_lookahead_s`` (0.8 s, 4-12 m) ahead, ``atan(L 2 y / (x^2 + y^2))``; and
   the speed stays under :meth:`Shield.turn_speed` of every such chord's radius below 30 m,
   reached braking at half b_min beyond the look-ahead point (a junction path's kink that the
   mean radius of ``turnAhead`` does not show). The road-edge clamp still applies on top.
   Why: the default car turns no tighter than 7 m (21 degrees of wheel angle), city junction
   paths are 4-6 m; the lane tracker reacts only once the heading error builds and swings 2 m
   wide, and a DDPG policy trained on circuits steers against the tracker (the blend's
   steering saturates at 0.7). On the built-in maps no route has such a turn (``turnAhead``'s
   radius is 200 m everywhere), so nothing changes there. It starts only from the route's
   own lane (where the ego is still in another, rule 10's strategic change comes first: from
   the lane beside, the path steering cut across into the car behind there, on the town).
4. **Speed in curves** (rule 5 in the flags): where the fitted road curvature has kept its sign
   for ``curvature_steps`` (5) steps, the speed is capped at
   ``sqrt(curve_lat_accel_fraction a_lat_max / |kappa|)`` (80 % of the cornering limit, the
   road generator's grip rule), braking at most at ``b_min``: the DDPG policy enters the test
   circuit's R 75 m curves at 26 m/s, which no steering can hold. A fit that flickers (ramps,
   junctions) is no curve. Optionally (``speed_limit_cap``, off by default) also the lane's
   ``speedLimit``, a legal limit rather than a safety one: on by default it would override a
   learner that drives above the limit at most steps.
   Rule 5b (the ``turnAhead`` key): before the route's next junction path of radius ``R``,
   ``d`` metres ahead, the speed stays under ``sqrt(v_turn^2 + b_min d)`` with
   ``v_turn = sqrt(turn_lat_accel_fraction a_lat_max R)`` (flag ``speed``).
5. **Overtaking** (MOBIL, :mod:`drl_safety.controllers.mobil`): with no lane change active the
   shield evaluates the left and the right lane (where the road edge says a lane of
   ``laneWidth`` exists) with IDM accelerations of the ego and of the old and new followers;
   a change starts when MOBIL's incentive and safety (the new follower need not brake harder
   than ``b_safe``) hold and RSS holds for the new leader (the ego's safe distance) and the new
   follower (its safe distance, braking at ``b_safe``). It is executed with the lane-centre
   tracker's law (:func:`drl_safety.controllers.tracking.tracking_steering`) towards the
   target lane's centre with the lateral error clipped so that the car crosses at about
   ``lane_change_lat_speed_mps`` (0.8 m/s: 3.2 m in 4 s, observed lane changes take 4.6 s on
   average, Toledo and Zohar 2007; the unclipped law swerves at full lock at highway speed),
   guarded by the lateral and edge clamps, and aborted (back to the old lane's centre) while
   the ego has not yet crossed if the target lane stops being safe. It ends once the ego is
   within ``lane_change_done_m`` of the target lane's centre (an abort also once the footprint
   is back inside the old lane); then the inner controller steers again, under rule 2b.
   Unless ``far_lane_check`` is off (it is on by default) a lane is also not safe while a car
   in the lane beyond it is alongside the ego (:meth:`Shield.far_lane_alongside`): it may move
   into the same lane, as an on-ramp's cars do, in one step. Optionally (``incentive_memory_s``, off
   by default) MOBIL decides on its incentive averaged over that time, as SUMO's LC2013
   accumulates its speed gain: behind a stop-and-go leader the better lane is often unsafe
   while the leader brakes and no better once it is back at speed.
   **Lanes available** (the ``laneChoice`` key, :mod:`drl_safety.controllers.lane_choice`;
   without it the rangefinders alone decide): a lane exists only where the ego's edge has one
   there as well, never inside a junction (a change in progress there is dropped); a lane that
   does not continue along the route is never picked; from a lane that does not continue, a
   change to one that does starts as soon as it is safe (RSS and MOBIL's safety criterion,
   any incentive: SUMO's strategic change; the rangefinders need only see room for the car
   there, the map having the lane). An aborted change of a standing car is dropped (it cannot
   steer back) and the choice made afresh. A lane line with road beyond it that is no lane
   of the ego's edge (the opposite carriageway) is not crossed (rule 2b).

6. **Traffic lights** (:mod:`drl_safety.controllers.signals`, from the ``signalDistance`` and
   ``signalState`` keys): on red, and on amber where the ego can stop braking at most the
   comfortable ``signal_decel_mps2`` (default: ``b_min`` of the ego, half its full brake, SUMO's
   decel / emergencyDecel ratio; the decision is kept through the amber phase), the point
   ``signal_margin_m`` (1 m) before the stop line is a standing leader: the acceleration is
   capped by :func:`drl_safety.rss.acceleration_bound` for that gap with the comfortable
   deceleration as ``b_min`` (harder, up to full brake, only where it must). Without a signal
   asking to stop (none in range, green, or no signal keys) nothing changes.

7. **No overtaking on the right** (``keep_right``, on by default; :meth:`Shield.
   _keep_right_bound`): above 60 km/h a slower car in the lane to the left whose front is
   ahead of the ego's is followed like a leader (comfortable braking on both sides, at most
   ``b_min``), as SUMO's LC2013 makes its own drivers do (``lcOvertakeRight`` 0; the law in
   most of Europe); flag ``longitudinal``.

8. **Grip** (``grip_steer_limit``, on by default; :meth:`Shield.grip_steer_bounds`; flag
   ``grip``): the steering is bounded so that the car's lateral acceleration one response
   time on stays within the cornering limit, as a car's stability control keeps it from
   sliding. The model: each command's steady-state lateral acceleration (linear single-track:
   wheel angle ``atan(L a_y / v^2) + K a_y``, ``K`` the understeer gradient), approached at
   the yaw lag ``yaw_lag_s`` from the lateral acceleration the model holds for the car now
   (updated from the shield's own commands), with the limit scaled by
   ``grip_lat_accel_fraction`` (1.25: the linear model overstates what saturating tyres give;
   held at the cap, the env's car reaches 93-95 % of its limit). Held, a command settles at
   the steady-state cap (:meth:`Shield.grip_steer_cap`, 21 % of full lock at 22 m/s); a short
   one may ask for more (54 % from straight at 22 m/s), so a bang-bang learner's flipping
   steering is mostly left alone. A learner holding full lock at highway speed asks for five
   times what the tyres hold at 22 m/s; the car slides (seen: 26 degrees of heading error,
   6.5 m/s sideways, into the next lane under full braking in ``stress_ramp_merge_heavy`` seed
   9), and the lateral and edge predictions above, kinematic, do not hold for a sliding car.

9. **Evade a car closing in from the side** (``evade_intruders``, on by default;
   :meth:`Shield.intruder`; flag ``evade``): a car beside the ego (footprints apart across the
   lane) moving towards it at ``evade_closing_min_mps`` or more, whose lateral gap closes
   within ``evade_horizon_s`` at that speed while the two overlap along the lane, is an
   intruder. RSS makes it responsible (it moves into the ego); rule 2 only stops the ego
   steering towards it. Rule 9 gets out of its way, as a driver does: (a) sideways, a lane
   change away when the lane there exists, continues along the route (with the ``laneChoice``
   key) and is safe for the ego (:meth:`Shield.lane_safe`), else towards the far side of its
   own lane, both at ``evade_lat_speed_mps``; (b) along the
   lane, whichever clears the overlap sooner, dropping back (braking at the ego's comfortable
   ``b_min``, or at full brake where that does not clear it before contact) or passing (then
   nothing is capped); during a lane change away only where the contact is less than
   ``evade_brake_within_s`` away. Found on the stress suite's gradual cut-ins
   (``stress_cut_in_left_gradual`` seed 11): the ego, passing a slower car on the right at
   60 km/h (rule 7's floor), held its speed and its line while the car moved over at 1.07 m/s
   and hit it 1.2 s later. With SUMO's default lane changes (a whole lane in one step) other
   cars have no lateral speed, so the rule acts only where lanes merge or bend (2.7 % of the
   steps of ``on_ramp_merge`` seed 0, none on ``highway_dense``).

10. **Lanes that run out** (``laneChoice`` and ``turnAhead``; :meth:`Shield.occupied_frame`,
    :meth:`Shield._lane_end_bound`): the rules work in the frame of the lane the ego occupies
    (the env's reference lane, which ``laneOffset`` is measured against, already moves to
    the nearest lane that continues 100 m before a lane that does not ends; seen from there
    an ego still in the ending lane is beyond its own lane's line, and rule 2b pushed it
    across into the car alongside). Rule 2b does not let the inner controller drift into a
    lane that does not continue. In one that does not (an on-ramp's acceleration lane, a turn
    lane off the route), the lane's end is a standing obstacle ``lane_end_room_m`` (10 m: room
    to move over from a stop) beyond the front bumper's stop point, braked for at the
    comfortable ``b_min``: a car that cannot move over yet drops back behind the car alongside
    and, failing a gap, waits, as SUMO's drivers do. Once the strategic change out of it is
    under way the room is 0 and the change crosses fast enough to leave the lane before its
    end (at most ``lane_end_lat_speed_mps``, 2 m/s). Found on the on-ramps
    (``on_ramp_merge`` seed 9, ``stress_ramp_merge_heavy``): the blend's APF pushed the ego
    into the acceleration lane, which ends at the junction; the ego left the road there or,
    boxed between the lane line rule and the edge, side-swiped the car alongside. Flag
    ``longitudinal``.

11. **The swept path of a tight turn** (``sweep_check``, the ``neighbourPoses`` key;
    :mod:`drl_safety.controllers.sweep`, :meth:`Shield._sweep_bound`): while rule 3b steers,
    the ego's next ``sweep_horizon_s`` along the path are predicted with rule 3b's law (at
    least ``sweep_creep_speed_mps``) against every other vehicle extrapolated along its
    heading (accelerating at up to ``sweep_other_accel_mps2``); where the ego's widened
    footprint would overlap what a vehicle sweeps while the ego may be there, the ego stops at
    the last pose before it where it could stand (before the junction while it is not yet in
    it) and goes once the prediction is clear. The car turns no tighter than 7 m; city junction
    paths are 4-6 m, so its front swings into the oncoming lane. Found on the test town
    (``tests/road_helpers.build_city``): the ego, stopped mid-turn behind a car, set off and
    swung into a car coming the other way, at its fault. Flag ``sweep``.

The intervention flags (``last_commands["flags"]``, :data:`FLAG_NAMES`) name the rule:
``longitudinal`` (1), ``lateral`` (2, 2b), ``edge`` (3), ``lane_change`` (5), ``speed`` (4),
``signal`` (6), ``turn`` (3b), ``grip`` (8), ``evade`` (9), ``sweep`` (11); rules 7 and 10
count as ``longitudinal``.

Observation
-----------
Besides the standard keys (``speedX``, ``speedY``, ``laneOffset``, ``laneHeadingError``,
``laneWidth``, ``speedLimit``, ``track``) the shield reads the key ``neighbours``
(:data:`NEIGHBOURS_KEY`): a float32 array of shape ``(N_NEIGHBOURS, 8)`` = ``(16, 8)``, one row
per other vehicle within :data:`NEIGHBOUR_RANGE_M` = 200 m (centre to centre), nearest first
(by ``hypot(s_gap, d)``); unused rows are all zeros (``present = 0``); more than 16 vehicles:
the 16 nearest. Columns (indices :data:`COL_PRESENT` ...):

=====  ===========  =====  ===================================================================
index  name         unit   meaning
=====  ===========  =====  ===================================================================
0      present      -      1 for a vehicle, 0 for padding
1      s_gap        m      its centre minus the ego's centre along the ego's lane / route
                           (arc length of the projections on the ego lane's centreline),
                           ahead positive; centre to centre, not bumper to bumper
2      d            m      lateral offset of its centre from the centreline of the EGO's
                           current lane, left positive (the ego's own is ``laneOffset``)
3      v_long       m/s    its speed along the lane (tangential component)
4      v_lat        m/s    its lateral speed relative to the lane, left positive
5      length       m      its length (SUMO vType length)
6      width        m      its width
7      decel        m/s^2  the largest braking it may apply: SUMO's ``decel`` (what SUMO's own
                           drivers assume of a leader) or ``emergencyDecel`` (worst case),
                           the env's choice; <= 0: ``b_max_other_fallback_mps2``
=====  ===========  =====  ===================================================================

Road (Frenet) coordinates, not the ego frame: in a curve a car in the next lane 40 m ahead has
an ego-frame y of several metres even when it is centred in its lane, so ego-frame positions
cannot say which lane a vehicle is in; ``s_gap`` and ``d`` measured along and across the ego's
lane can. :func:`neighbours_array` builds the array from plain rows (tests, the env).
Without the key the shield sees no vehicles (edge clamp only).

Parameters (:class:`ShieldConfig`, :class:`EgoLimits`) come from SUMO's and the models' own
assumptions: the response time defaults to the env step (the shield decides again after one
step, as SUMO's drivers with the default action step length do), the others' braking from the
``decel`` column (floored at ``b_max_other_min_mps2``), the ego's braking and cornering limit
from its :class:`~drl_safety.world.vehicle.VehicleParams` (brake force, axle load transfer and
friction; :meth:`EgoLimits.from_vehicle`). Each field's help names its source.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from drl_safety import rss
from drl_safety.config import Config, param
from drl_safety.controllers.base import Controller, clip_unit, make_action, obs_scalar
from drl_safety.controllers.config import TrackingConfig
from drl_safety.controllers.lane_choice import LaneChoice, read_lane_choice
from drl_safety.controllers.mobil import Car, IdmParams, MobilResult, mobil
from drl_safety.controllers.signals import SignalStop
from drl_safety.controllers.sweep import pursuit_poses, stop_pose
from drl_safety.controllers.tracking import tracking_steering
from drl_safety.env.sensors import (
    N_NEIGHBOURS,
    NEIGHBOUR_COLUMNS,
    NEIGHBOUR_POSES_KEY,
    NEIGHBOUR_POSES_SHAPE,
    NEIGHBOURS_KEY,
    NEIGHBOURS_SHAPE,
    PATH_AHEAD_KEY,
    PATH_AHEAD_M,
    SENSOR_RANGE_M,
    TRACK_PRESETS,
    TURN_AHEAD_KEY,
    TURN_RANGE_M,
)
from drl_safety.errors import ConfigError

#: Range of the neighbour list [m], centre to centre: the sensor range.
NEIGHBOUR_RANGE_M = SENSOR_RANGE_M
#: Column indices of the neighbour array (its key, shape and column names are defined once, in
#: :mod:`drl_safety.env.sensors`).
COL_PRESENT, COL_S_GAP, COL_D, COL_V_LONG, COL_V_LAT, COL_LENGTH, COL_WIDTH, COL_DECEL = range(8)
#: Names of the entries of ``last_commands["flags"]``.
FLAG_NAMES = (
    "intervened",
    "longitudinal",
    "lateral",
    "edge",
    "lane_change",
    "speed",
    "signal",
    "turn",
    "grip",
    "evade",
    "sweep",
)

_STANDING_MPS = 0.5  # below this an aborted lane change is dropped (it cannot steer back)
_MIN_SIDE_RAY_RAD = math.radians(30.0)  # rays at least this far off the heading see the edges
_FIT_MAX_AHEAD_M = 60.0  # edge points used for the curvature fit, along the road [m]
_MAX_CURVATURE = 1.0 / 20.0  # [1/m] clamp of the fitted road curvature
_EDGE_SAMPLES = 10  # time samples of the edge prediction
_BISECT_STEPS = 24
_KAPPAS = np.linspace(-_MAX_CURVATURE, _MAX_CURVATURE, 201)  # curvatures tried [1/m]
_NEWTON_STEPS = 6  # steady_lat_accel: converged to 1e-12 relative within 4-5
_LAG_DT_S = 0.05  # substep of the yaw-lag prediction [s]
_LAG_MIN_SPEED_MPS = 0.5  # below it the lateral prediction is kinematic
_EDGE_GRID = 21  # steering commands tried by the edge clamp before bisecting
_FALLBACK_GRID = 201  # commands tried for the least-bad one where none keeps the limit
_CORRIDOR_TOL_M = 0.15  # the corridor holds the lanes the footprint overlaps by more [m]
_CHANGE_EPS = 1e-6  # a command changed by more than this counts as an intervention
#: Rule 5b slows for a junction's turn at this fraction of b_min (a comfortable approach).
_TURN_DECEL_FRACTION = 0.5


def neighbours_array(rows: Sequence[Sequence[float] | Mapping[str, float]]) -> NDArray[np.float32]:
    """The ``neighbours`` observation from plain rows.

    Each row is ``(s_gap, d, v_long, v_lat, length, width, decel)`` (without ``present``) or a
    mapping with those names. Rows beyond :data:`NEIGHBOUR_RANGE_M` are dropped, the rest sorted
    nearest first by ``hypot(s_gap, d)`` and cut to :data:`N_NEIGHBOURS`. Non-finite values, a
    length or width <= 0 raise ValueError naming the row and column.
    """
    names = NEIGHBOUR_COLUMNS[1:]
    parsed: list[tuple[float, ...]] = []
    for i, row in enumerate(rows):
        values = [row[n] for n in names] if isinstance(row, Mapping) else list(row)
        if len(values) != len(names):
            raise ValueError(f"neighbours row {i}: {len(values)} values, need {names}")
        floats = tuple(float(v) for v in values)
        for name, v in zip(names, floats, strict=True):
            if not math.isfinite(v):
                raise ValueError(f"neighbours row {i}: {name} = {v!r} must be finite")
        if floats[4] <= 0.0 or floats[5] <= 0.0:
            raise ValueError(f"neighbours row {i}: length and width must be > 0, got {floats}")
        if math.hypot(floats[0], floats[1]) <= NEIGHBOUR_RANGE_M:
            parsed.append(floats)
    parsed.sort(key=lambda r: math.hypot(r[0], r[1]))
    out = np.zeros(NEIGHBOURS_SHAPE, dtype=np.float32)
    for i, r in enumerate(parsed[:N_NEIGHBOURS]):
        out[i, 0] = 1.0
        out[i, 1:] = r
    return out


class VehicleLike(Protocol):
    """The fields of :class:`drl_safety.world.vehicle.VehicleParams` the shield derives its
    limits from (controllers may not import ``world``, so it is duck-typed)."""

    @property
    def mass(self) -> float: ...
    @property
    def lf(self) -> float: ...
    @property
    def lr(self) -> float: ...
    @property
    def length(self) -> float: ...
    @property
    def width(self) -> float: ...
    @property
    def cg_height(self) -> float: ...
    @property
    def mu(self) -> float: ...
    @property
    def front_lateral_grip(self) -> float: ...
    @property
    def gravity(self) -> float: ...
    @property
    def wheel_radius(self) -> float: ...
    @property
    def max_wheel_angle(self) -> float: ...
    @property
    def cornering_stiffness_front(self) -> float: ...
    @property
    def cornering_stiffness_rear(self) -> float: ...
    @property
    def torque_curve(self) -> tuple[tuple[float, float], ...]: ...
    @property
    def idle_rpm(self) -> float: ...
    @property
    def redline_rpm(self) -> float: ...
    @property
    def gear_ratios(self) -> tuple[float, ...]: ...
    @property
    def final_drive(self) -> float: ...
    @property
    def drivetrain_efficiency(self) -> float: ...
    @property
    def max_brake_force(self) -> float: ...
    @property
    def brake_front_fraction(self) -> float: ...


#: Brake commands at which ``EgoLimits.brake_decel_mps2`` is tabulated: 0, 0.05, ..., 1.
BRAKE_COMMANDS = tuple(i / 20.0 for i in range(21))
#: Speeds at which ``EgoLimits.drive_accel_mps2`` is tabulated [m/s]: 0, 2.5, ..., 60.
DRIVE_SPEEDS_MPS = tuple(2.5 * i for i in range(25))

# Defaults = EgoLimits.from_vehicle(VehicleParams()) (tests/test_shield.py checks it).
_DEFAULT_BRAKE = (
    0.0, 0.4821, 0.9642, 1.4464, 1.9285, 2.4107, 2.8928, 3.3749, 3.8571, 4.3392, 4.8214, 5.3035,
    5.7857, 6.2678, 6.7499, 7.2321, 7.7142, 8.1964, 8.6785, 8.9371, 9.0555,
)  # fmt: skip
_DEFAULT_DRIVE = (
    4.0283, 4.2932, 5.351, 5.351, 5.351, 5.351, 5.351, 5.2572, 3.982, 3.8856, 3.6723, 3.4114,
    2.6547, 2.6119, 2.5553, 2.4482, 2.3411, 2.1886, 1.87, 1.8481, 1.8034, 1.7487, 1.6941,
    1.6333, 1.5458,
)  # fmt: skip


@dataclass(frozen=True)
class EgoLimits(Config):
    """What the shield needs of the ego car; defaults = the default ``VehicleParams``.

    Build it with :meth:`from_vehicle` from the env's ``VehicleParams``.
    """

    length_m: float = param(4.6, gt=0.0, unit="m", help="footprint length")
    width_m: float = param(1.8, gt=0.0, unit="m", help="footprint width")
    wheelbase_m: float = param(2.7, gt=0.0, unit="m", help="lf + lr")
    rear_axle_m: float = param(1.5, ge=0.0, unit="m", help="footprint centre to rear axle (lr)")
    max_wheel_angle_rad: float = param(
        0.366519, gt=0.0, lt=math.pi / 2, unit="rad", help="wheel angle at steering +-1"
    )
    lateral_accel_max_mps2: float = param(
        7.848,
        gt=0.0,
        unit="m/s^2",
        help="steady cornering limit front_lateral_grip mu g (caps the predicted yaw rate)",
    )
    understeer_gradient_rad_per_mps2: float = param(
        0.002419753086419753,
        ge=-0.1,
        le=0.1,
        unit="rad/(m/s^2)",
        help="linear single-track understeer gradient K = m / L (lr / C_f - lf / C_r): the "
        "steady-state wheel angle is L / R + K a_y (rule 8)",
    )
    brake_decel_mps2: tuple[float, ...] = param(
        _DEFAULT_BRAKE,
        ge=0.0,
        unit="m/s^2",
        help="deceleration at the brake commands BRAKE_COMMANDS (0, 0.05 .. 1), brakes only "
        "(no drag, no rolling resistance: a lower bound)",
    )
    drive_accel_mps2: tuple[float, ...] = param(
        _DEFAULT_DRIVE,
        ge=0.0,
        unit="m/s^2",
        help="upper bound of the full-throttle acceleration at DRIVE_SPEEDS_MPS (best gear, "
        "rear grip, no resistances)",
    )

    def check(self) -> None:
        """Table lengths; the brake table starts at 0 and strictly increases."""
        b = self.brake_decel_mps2
        if len(b) != len(BRAKE_COMMANDS):
            raise self.fail("brake_decel_mps2", f"needs {len(BRAKE_COMMANDS)} values")
        if b[0] != 0.0 or any(b[i + 1] <= b[i] for i in range(len(b) - 1)):
            raise self.fail("brake_decel_mps2", "must start at 0 and strictly increase")
        if len(self.drive_accel_mps2) != len(DRIVE_SPEEDS_MPS):
            raise self.fail("drive_accel_mps2", f"needs {len(DRIVE_SPEEDS_MPS)} values")

    @property
    def max_decel_mps2(self) -> float:
        """Deceleration at full brake (command -1) [m/s^2]."""
        return self.brake_decel_mps2[-1]

    def brake_command(self, decel_mps2: float) -> float:
        """The brake command in [0, 1] that gives at least ``decel_mps2`` (1 if none can)."""
        if decel_mps2 <= 0.0:
            return 0.0
        if not decel_mps2 < self.max_decel_mps2:
            return 1.0
        return float(np.interp(decel_mps2, self.brake_decel_mps2, BRAKE_COMMANDS))

    def decel_at(self, command: float) -> float:
        """Deceleration [m/s^2] at brake command ``command`` in [0, 1] (linear interpolation)."""
        return float(np.interp(command, BRAKE_COMMANDS, self.brake_decel_mps2))

    def drive_accel(self, v_mps: float) -> float:
        """Upper bound of the acceleration at full throttle at speed ``v_mps`` [m/s^2]."""
        return float(np.interp(v_mps, DRIVE_SPEEDS_MPS, self.drive_accel_mps2))

    @classmethod
    def of(cls, vehicle: EgoLimits | VehicleLike | None) -> EgoLimits:
        """Limits from a ``VehicleParams``, or given ones, or the defaults for None."""
        if vehicle is None:
            return cls()
        if isinstance(vehicle, EgoLimits):
            return vehicle
        return cls.from_vehicle(vehicle)

    @classmethod
    def from_vehicle(cls, p: VehicleLike) -> EgoLimits:
        """Derive the limits from a ``VehicleParams`` (same model as ``world/vehicle.py``).

        Braking at command ``c``: front ``c F_b f`` and rear ``c F_b (1 - f)`` brake forces,
        each capped by its axle's friction ``mu N`` with the longitudinal load transfer
        ``N_f = m g lr / L + m h a / L`` (solved for the deceleration ``a`` by fixed-point
        iteration); drag and rolling resistance are left out, so the table is a lower bound.
        Drive: the largest torque-curve force over the gears at the road-speed rpm (none at or
        above the redline), capped by the rear axle's friction with load transfer; rotating
        inertia and resistances are left out, so it is an upper bound.
        """
        wheelbase = p.lf + p.lr
        weight = p.mass * p.gravity
        transfer = p.mass * p.cg_height / wheelbase
        bf_max = p.max_brake_force * p.brake_front_fraction
        br_max = p.max_brake_force - bf_max
        brake = []
        for c in BRAKE_COMMANDS:
            a = 0.0
            for _ in range(200):
                nf = min(weight, weight * p.lr / wheelbase + transfer * a)
                cap_f = p.mu * nf
                cap_r = p.mu * weight - cap_f
                a_new = (min(c * bf_max, cap_f) + min(c * br_max, cap_r)) / p.mass
                if abs(a_new - a) < 1e-12:
                    break
                a = a_new
            brake.append(math.floor(a * 1e4) / 1e4)  # rounded down: a lower bound
        # Strictly increasing as the check requires (it is, for any sane vehicle).
        for i in range(1, len(brake)):
            brake[i] = max(brake[i], brake[i - 1] + 1e-4)
        # Rear friction with load transfer: a <= mu (m g lf / L + m h a / L) / m.
        grip_den = p.mass - p.mu * transfer
        a_grip = p.mu * weight * p.lf / wheelbase / grip_den if grip_den > 0 else math.inf
        rpms = [pt[0] for pt in p.torque_curve]
        torques = [pt[1] for pt in p.torque_curve]
        drive = []
        for v in DRIVE_SPEEDS_MPS:
            best = 0.0
            for g in p.gear_ratios:
                rpm = max(p.idle_rpm, v / p.wheel_radius * g * p.final_drive * 30.0 / math.pi)
                if rpm >= p.redline_rpm:
                    continue
                torque = float(np.interp(rpm, rpms, torques))
                force = torque * g * p.final_drive * p.drivetrain_efficiency / p.wheel_radius
                best = max(best, force / p.mass)
            drive.append(math.ceil(min(best, a_grip) * 1e4) / 1e4)  # rounded up: an upper bound
        return cls(
            length_m=p.length,
            width_m=p.width,
            wheelbase_m=wheelbase,
            rear_axle_m=p.lr,
            max_wheel_angle_rad=p.max_wheel_angle,
            lateral_accel_max_mps2=p.front_lateral_grip * p.mu * p.gravity,
            understeer_gradient_rad_per_mps2=p.mass
            / wheelbase
            * (p.lr / p.cornering_stiffness_front - p.lf / p.cornering_stiffness_rear),
            brake_decel_mps2=tuple(brake),
            drive_accel_mps2=tuple(drive),
        )


@dataclass(frozen=True)
class ShieldConfig(Config):
    """Parameters of the safety shield (see the module docstring for where each applies)."""

    rho_s: float | None = param(
        None,
        gt=0.0,
        unit="s",
        help="ego response time (RSS rho); none: the env step, the shield's own reaction time "
        "(SUMO's drivers also react after one action step); must be >= the step",
    )
    b_min_ego_fraction: float = param(
        0.5,
        gt=0.0,
        le=1.0,
        help="RSS b_min of the ego as a fraction of its full-brake deceleration: 0.5 is SUMO's "
        "passenger ratio decel / emergencyDecel = 4.5 / 9 (the rest is headroom for model "
        "error; 0.8 measured worse: the shorter gaps left the ego braking hard in front of "
        "followers and cut-ins); ignored if b_min_ego_mps2 is set",
    )
    b_min_ego_mps2: float | None = param(
        None,
        gt=0.0,
        unit="m/s^2",
        help="RSS b_min of the ego as a value (CARLA's RSS default: 4); <= full brake",
    )
    a_max_accel_mps2: float | None = param(
        None,
        ge=0.0,
        unit="m/s^2",
        help="RSS a_max the ego may reach during its response, for the safe distance the "
        "shield reports and the lane-change check (CARLA: 3.5); none: the ego's full-throttle "
        "capability at its speed. The acceleration cap itself always uses the capability",
    )
    b_max_other_fallback_mps2: float = param(
        9.0,
        gt=0.0,
        unit="m/s^2",
        help="braking assumed of a vehicle whose decel column is <= 0 (SUMO's passenger "
        "emergencyDecel)",
    )
    b_max_other_min_mps2: float = param(
        9.0,
        ge=0.0,
        unit="m/s^2",
        help="RSS b_max of the others: at least this, whatever the decel column says (SUMO's "
        "passenger emergencyDecel: the env's default column is SUMO's decel, 4.5, which "
        "SUMO's drivers exceed in emergencies and the braking events exceed by design); "
        "0: the column as given",
    )
    stop_margin_m: float = param(
        1.0,
        ge=0.0,
        unit="m",
        help="added to every longitudinal RSS safe distance: the gap left when both cars have "
        "stopped after the worst case (RSS's own is 0; SUMO's drivers keep minGap 2.5 m), room "
        "for the errors of the brake table and the positions",
    )
    mu_m: float = param(
        0.6,
        ge=0.0,
        unit="m",
        help="RSS lateral margin mu: SUMO's default minGapLat (the lateral gap its sublane "
        "drivers keep)",
    )
    a_lat_max_mps2: float = param(
        0.2,
        ge=0.0,
        unit="m/s^2",
        help="RSS lateral acceleration towards the other during the response (CARLA: 0.2)",
    )
    b_lat_min_mps2: float = param(
        0.8,
        gt=0.0,
        unit="m/s^2",
        help="RSS lateral braking after the response (CARLA: 0.8)",
    )
    recovery_lat_accel_fraction: float = param(
        0.5,
        gt=0.0,
        le=1.0,
        help="lateral acceleration the clamps assume of the ego's recovery (full lock away from "
        "an edge or a vehicle, after the response time), as a fraction of its cornering limit: "
        "half, since the single-track model's yaw response lags the kinematic prediction",
    )
    yaw_lag_s: float = param(
        0.2,
        ge=0.0,
        le=2.0,
        unit="s",
        help="the lateral clamps hold the command this much longer than the response time "
        "before the recovery: the ego's yaw response lag (in SUMO with the default "
        "VehicleParams at 20 m/s the heading keeps turning for about 0.2 s after the steering "
        "is reversed; the kinematic prediction has none)",
    )
    lagged_lateral_model: bool = param(
        True,
        help="rules 2 and 3 predict the ego with the linear single-track model (understeer "
        "included; the command at once for the response time, then the recovery building up "
        "at the yaw lag) instead of the kinematic bicycle held for the response time plus the "
        "yaw lag. Measured on the vehicle model: 32-40 % less excess over the real path at "
        "every speed, about the same worst miss (5 cm); about half the lateral and edge "
        "interventions. false: the kinematic prediction (off by default until rule 10: where "
        "the on-ramp's lane runs out it let the ego off the road, README)",
    )
    road_edge_margin_m: float = param(
        0.3, ge=0.0, unit="m", help="the footprint stays this far inside the road edge"
    )
    edge_horizon_s: float = param(
        1.5,
        gt=0.0,
        le=5.0,
        unit="s",
        help="horizon of the recovery in the lateral and road-edge clamps (after the response "
        "time): long enough to stop the lateral motion at the recovery acceleration",
    )
    curve_lat_accel_fraction: float = param(
        0.8,
        gt=0.0,
        le=1.0,
        help="rule 5: the speed is capped where the fitted road curvature would need more than "
        "this fraction of the cornering limit (the road generator's 80 % grip rule)",
    )
    turn_lat_accel_fraction: float = param(
        0.4,
        gt=0.0,
        le=1.0,
        help="rule 5b (the turnAhead key): the speed through the route's next junction path is "
        "capped at sqrt(this fraction of the cornering limit x the path's radius); below the "
        "curve rule's fraction since a tracker lags the path in a junction's tight turn",
    )
    turn_steer_radius_m: float = param(
        30.0,
        gt=0.0,
        unit="m",
        help="rule 3b (the pathAhead and turnAhead keys): before and through a junction path of "
        "a radius below this the shield steers along the route's path (pure pursuit) instead "
        "of the inner controller",
    )
    turn_steer_ahead_s: float = param(
        2.0,
        ge=0.0,
        unit="s",
        help="rule 3b starts this long (at the current speed) before the junction path",
    )
    turn_steer_ahead_min_m: float = param(
        6.0, ge=0.0, unit="m", help="rule 3b starts at least this far before the junction path"
    )
    turn_steer_settle_m: float = param(
        0.3,
        gt=0.0,
        unit="m",
        help="after the junction rule 3b steers until |laneOffset| is below this and the "
        "heading error below turn_steer_settle_rad",
    )
    turn_steer_settle_rad: float = param(0.05, gt=0.0, unit="rad", help="see turn_steer_settle_m")
    turn_steer_settle_max_s: float = param(
        3.0, ge=0.0, unit="s", help="rule 3b hands back at the latest this long after the junction"
    )
    pursuit_lookahead_s: float = param(
        0.8, gt=0.0, unit="s", help="rule 3b: pure pursuit's look-ahead time along the path"
    )
    pursuit_lookahead_min_m: float = param(
        4.0, gt=0.0, unit="m", help="rule 3b: shortest look-ahead along the path"
    )
    pursuit_lookahead_max_m: float = param(
        12.0, gt=0.0, unit="m", help="rule 3b: longest look-ahead along the path"
    )
    curvature_steps: int = param(
        5,
        ge=1,
        le=100,
        help="rule 5 acts on a curvature fitted with the same sign at this many consecutive "
        "steps (the smallest of them)",
    )
    speed_limit_cap: bool = param(
        False,
        help="rule 5: also cap the speed at the lane's speedLimit (a legal limit, not a safety "
        "one; off by default: it overrides a learner that drives above the limit at most steps)",
    )
    grip_steer_limit: bool = param(
        True,
        help="rule 8: no steering that takes the car past the tyres' grip within the response "
        "time (what stability control does; a first-order lateral-acceleration model with the "
        "yaw lag)",
    )
    grip_lat_accel_fraction: float = param(
        1.25,
        gt=0.0,
        le=2.0,
        help="rule 8's steady-state lateral acceleration of the linear model as a share of the "
        "cornering limit: the env's car, its tyres saturating, reaches 93-95 % of the limit "
        "at 1.25 (83-84 % at 1.0, where it ran wide out of a curve it could take)",
    )
    keep_right: bool = param(
        True,
        help="rule 7: no overtaking on the right above overtake_right_below_mps (StVO 5(1); "
        "SUMO's LC2013 default lcOvertakeRight=0): a slower car in the lane to the left is "
        "followed like a leader, comfortably",
    )
    overtake_right_below_mps: float = param(
        60.0 / 3.6,
        ge=0.0,
        unit="m/s",
        help="rule 7: below this speed passing on the right is allowed (SUMO's 'congested', "
        "60 km/h)",
    )
    keep_right_drop_back_mps: float = param(
        10.0 / 3.6,
        ge=0.0,
        unit="m/s",
        help="rule 7: alongside a slower car on the left the ego drops back to its speed "
        "less this (SUMO's HELP_OVERTAKE, 10 km/h)",
    )
    evade_intruders: bool = param(
        True,
        help="rule 9: get out of the way of a car closing in from the side (a lane change or "
        "a move within the lane away from it, and dropping back or passing)",
    )
    evade_horizon_s: float = param(
        3.0,
        gt=0.0,
        le=10.0,
        unit="s",
        help="rule 9: a car whose lateral gap to the ego closes within this time, at its "
        "lateral speed, is an intruder",
    )
    evade_closing_min_mps: float = param(
        0.3,
        gt=0.0,
        unit="m/s",
        help="rule 9: lateral speed towards the ego from which a car is closing in (SUMO's "
        "lane keeping has none)",
    )
    evade_lat_speed_mps: float = param(
        1.5,
        gt=0.0,
        le=5.0,
        unit="m/s",
        help="rule 9: lateral speed of the evasive move (a lane change of 3.2 m in about 2 s)",
    )
    evade_brake_within_s: float = param(
        1.0,
        ge=0.0,
        unit="s",
        help="rule 9: during a lane change away from the intruder the ego brakes only if the "
        "lateral contact is this close (the change alone gets it out of the way)",
    )
    evade_long_margin_m: float = param(
        1.0,
        ge=0.0,
        unit="m",
        help="rule 9: bumper-to-bumper gap along the lane at which the overlap counts as cleared",
    )
    sweep_check: bool = param(
        True,
        help="rule 11 (the neighbourPoses key): in a tight junction turn (rule 3b) the ego "
        "stops before a pose of its predicted swept path that another vehicle's extrapolated "
        "footprint would cover (drl_safety.controllers.sweep)",
    )
    sweep_horizon_s: float = param(
        3.0, gt=0.0, le=10.0, unit="s", help="rule 11: how far ahead the turn is predicted"
    )
    sweep_creep_speed_mps: float = param(
        2.0,
        gt=0.0,
        unit="m/s",
        help="rule 11: the prediction's speed is the ego's, at least this (a standing ego "
        "predicts the turn it would start)",
    )
    sweep_margin_m: float = param(
        0.3,
        ge=0.0,
        unit="m",
        help="rule 11: the ego's predicted footprint is widened by this on every side",
    )
    sweep_time_factor: float = param(
        2.0,
        ge=1.0,
        help="rule 11: the ego at a pose predicted at t may be there from t / this to t x this "
        "plus sweep_slack_s",
    )
    sweep_slack_s: float = param(
        0.5, ge=0.0, unit="s", help="rule 11: added to the end of each pose's time window"
    )
    sweep_other_accel_mps2: float = param(
        2.6,
        ge=0.0,
        unit="m/s^2",
        help="rule 11: other vehicles may accelerate at up to this (SUMO's passenger accel) to "
        "the lane's speed limit",
    )
    sweep_same_direction_deg: float = param(
        45.0,
        ge=0.0,
        le=180.0,
        unit="deg",
        help="rule 11: vehicles heading within this of the ego's are left to rules 1 and 2",
    )
    signal_decel_mps2: float | None = param(
        None,
        gt=0.0,
        unit="m/s^2",
        help="rule 6: comfortable deceleration for traffic lights (on amber the shield stops "
        "only if braking at most this suffices; the braking it plans for a red one); none: "
        "b_min of the ego (half its full brake); <= full brake",
    )
    signal_margin_m: float = param(
        1.0, ge=0.0, unit="m", help="rule 6: the front bumper stops this far before a stop line"
    )
    lane_end_room_m: float = param(
        10.0,
        ge=0.0,
        unit="m",
        help="rule 10: in a lane that does not continue, the front bumper stops this far before "
        "the lane's end until a change out of it is under way (room to move over from a stop)",
    )
    lane_end_lat_speed_mps: float = param(
        2.0,
        gt=0.0,
        le=5.0,
        unit="m/s",
        help="rule 10: a change out of a lane that does not continue crosses fast enough to "
        "leave it before its end, at most this fast sideways",
    )
    lane_changes: bool = param(True, help="let MOBIL start lane changes (false: never)")
    politeness: float = param(
        0.5, ge=0.0, le=1.0, help="MOBIL politeness p (Kesting et al. 2007: 0 .. 0.5)"
    )
    a_threshold_mps2: float = param(
        0.1, ge=0.0, unit="m/s^2", help="MOBIL changing threshold (Kesting et al. 2007: 0.1)"
    )
    b_safe_mps2: float = param(
        4.0,
        gt=0.0,
        unit="m/s^2",
        help="MOBIL: the new follower need not brake harder (Kesting et al. 2007: 4); also "
        "the braking assumed of a follower in the RSS checks",
    )
    right_bias_mps2: float = param(
        0.0, unit="m/s^2", help="MOBIL keep-right bias added to a right change's incentive"
    )
    incentive_memory_s: float = param(
        0.0,
        ge=0.0,
        le=60.0,
        unit="s",
        help="MOBIL decides on its incentive averaged over this time (an exponential moving "
        "average per side, each incentive clipped to the IDM decel; safety stays this step's), "
        "as SUMO's LC2013 accumulates its speed gain; 0: this step's incentive (Kesting et al.)",
    )
    far_lane_check: bool = param(
        True,
        help="a lane change also waits (and, not yet across, aborts) while a car in the lane "
        "beyond the target is alongside the ego, within far_lane_margin_m along the lane: it "
        "may move into the same lane (an on-ramp's merging cars, which SUMO moves in one step)",
    )
    far_lane_margin_m: float = param(
        2.5,
        ge=0.0,
        unit="m",
        help="far_lane_check: bumper gap along the lane under which a car beyond the target "
        "lane counts as alongside (SUMO's minGap)",
    )
    idm_accel_mps2: float = param(
        2.6, gt=0.0, unit="m/s^2", help="IDM a of every driver (SUMO passenger accel)"
    )
    idm_decel_mps2: float = param(
        4.5, gt=0.0, unit="m/s^2", help="IDM b of every driver (SUMO passenger decel)"
    )
    idm_time_headway_s: float = param(
        1.0, ge=0.0, unit="s", help="IDM T of every driver (SUMO's tau)"
    )
    idm_min_gap_m: float = param(
        2.5, ge=0.0, unit="m", help="IDM s0 of every driver (SUMO's minGap)"
    )
    lane_line_margin_m: float = param(
        0.1,
        ge=0.0,
        unit="m",
        help="the footprint stays this far inside a lane line it may not cross (rule 2b: room "
        "for the prediction's error, less than the road edge's since the lateral rule still "
        "guards the cars beyond the line)",
    )
    lane_change_lat_speed_mps: float = param(
        0.8,
        gt=0.0,
        unit="m/s",
        help="lateral speed of a shield lane change: 3.2 m in 4 s, about the mean duration of "
        "observed lane changes (4.6 s, Toledo and Zohar 2007)",
    )
    lane_change_done_m: float = param(
        0.3,
        gt=0.0,
        unit="m",
        help="a change ends once |laneOffset| in the target lane is below this (an aborted one "
        "also once the footprint is back inside the old lane)",
    )

    def check(self) -> None:
        """b_safe must not exceed what the fallback braking allows of a follower."""
        if self.b_safe_mps2 > self.b_max_other_fallback_mps2:
            raise self.fail(
                "b_safe_mps2",
                f"must be <= b_max_other_fallback_mps2 = {self.b_max_other_fallback_mps2:g} m/s^2",
            )

    @property
    def idm(self) -> IdmParams:
        """The IDM parameters of every driver in the MOBIL estimate."""
        return IdmParams(
            accel_mps2=self.idm_accel_mps2,
            decel_mps2=self.idm_decel_mps2,
            time_headway_s=self.idm_time_headway_s,
            min_gap_m=self.idm_min_gap_m,
        )


# ---------------------------------------------------------------------------------------------
# Observation parsing


@dataclass(frozen=True)
class EgoState:
    """The ego in road coordinates, from the observation."""

    v_long: float  # [m/s] along the lane, >= 0
    v_lat: float  # [m/s] across it, left +
    speed: float  # [m/s] total
    offset: float  # [m] laneOffset, left +
    heading: float  # [rad] car heading minus lane heading (= -laneHeadingError)
    heading_error: float  # [rad] laneHeadingError
    lane_width: float  # [m]
    speed_limit: float  # [m/s]


def ego_state(obs: Mapping[str, np.ndarray]) -> EgoState:
    """The ego's speeds in lane coordinates and its lane geometry."""
    vx, vy = obs_scalar(obs, "speedX"), obs_scalar(obs, "speedY")
    he = obs_scalar(obs, "laneHeadingError")
    c, s = math.cos(he), math.sin(he)
    return EgoState(
        v_long=max(0.0, vx * c + vy * s),
        v_lat=-vx * s + vy * c,
        speed=math.hypot(vx, vy),
        offset=obs_scalar(obs, "laneOffset"),
        heading=-he,
        heading_error=he,
        lane_width=max(obs_scalar(obs, "laneWidth"), 0.5),
        speed_limit=max(obs_scalar(obs, "speedLimit"), 1.0),
    )


@dataclass(frozen=True)
class Other:
    """A neighbour row (see the module docstring)."""

    s: float
    d: float
    v_long: float
    v_lat: float
    length: float
    width: float
    decel: float


def parse_neighbours(
    obs: Mapping[str, np.ndarray], fallback_decel: float, min_decel: float = 0.0
) -> list[Other]:
    """The present rows of ``obs["neighbours"]`` (none without the key); each ``decel`` is the
    row's (``fallback_decel`` where <= 0), at least ``min_decel``."""
    raw = obs.get(NEIGHBOURS_KEY)
    if raw is None:
        return []
    arr = np.asarray(raw, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != len(NEIGHBOUR_COLUMNS):
        raise ValueError(f"{NEIGHBOURS_KEY} has shape {arr.shape}, expected {NEIGHBOURS_SHAPE}")
    out = []
    for row in arr:
        if row[COL_PRESENT] < 0.5 or not np.all(np.isfinite(row)):
            continue
        decel = max(row[COL_DECEL] if row[COL_DECEL] > 0.0 else fallback_decel, min_decel)
        out.append(
            Other(
                s=float(row[COL_S_GAP]),
                d=float(row[COL_D]),
                v_long=max(0.0, float(row[COL_V_LONG])),
                v_lat=float(row[COL_V_LAT]),
                length=max(float(row[COL_LENGTH]), 0.1),
                width=max(float(row[COL_WIDTH]), 0.1),
                decel=float(decel),
            )
        )
    return out


@dataclass(frozen=True)
class RoadEdges:
    """Lateral room [m] from the ego's centre to the road edges (road frame), the fitted road
    curvature [1/m, left +] and whether the rangefinders measured them."""

    left: float
    right: float
    curvature: float
    measured: bool


def road_edges(
    obs: Mapping[str, np.ndarray], angles_deg: Sequence[float], ego: EgoState
) -> RoadEdges:
    """Room to the left and right road edges and the road's curvature from the rangefinders.

    The road near the ego is modelled as two edges ``y = y_left + kappa x^2 / 2`` and
    ``y = -y_right + kappa x^2 / 2`` (road frame: x along the lane, y left). On each side the
    ray most nearly perpendicular to the lane among those at least 30 degrees off the heading
    fixes that edge's offset for a given ``kappa``; ``kappa`` is the value in
    [-1/20, 1/20] 1/m (steps of 1/2000) under which every ray hit within 60 m ahead lies
    closest to one of the two edges (least squares; in a curve the nearly straight rays on the
    inner side hit the outer edge, so each point is matched to the nearer edge). Without
    side rays (or with the car off the road: all -1), the current lane's edges and no
    curvature, ``measured`` False.
    """
    lane_left = 0.5 * ego.lane_width - ego.offset
    lane_right = 0.5 * ego.lane_width + ego.offset
    track = np.asarray(obs.get("track", np.full(len(angles_deg), -1.0)), dtype=np.float64)
    if track.shape != (len(angles_deg),) or np.all(track < 0.0):
        return RoadEdges(lane_left, lane_right, 0.0, False)
    theta = np.radians(np.asarray(angles_deg, dtype=np.float64))
    phi = theta + ego.heading
    xs, ys = track * np.cos(phi), track * np.sin(phi)
    hit = (track >= 0.0) & (track < SENSOR_RANGE_M * 0.999)
    widest: dict[int, tuple[float, float, bool] | None] = {}
    for side in (1, -1):
        cand = [
            i
            for i in range(len(theta))
            if track[i] >= 0.0
            and side * theta[i] >= _MIN_SIDE_RAY_RAD
            and side * math.sin(phi[i]) > 0.0
        ]
        if not cand:
            widest[side] = None
            continue
        i = max(cand, key=lambda j: abs(math.sin(phi[j])))
        widest[side] = (float(xs[i]), float(side * ys[i]), bool(hit[i]))
    left_ray, right_ray = widest[1], widest[-1]
    if left_ray is None or right_ray is None:
        return RoadEdges(lane_left, lane_right, 0.0, False)
    pts = hit & (xs >= 0.0) & (xs <= _FIT_MAX_AHEAD_M)
    px, py = xs[pts], ys[pts]

    def offsets(kappa: float) -> tuple[float, float]:
        yl = left_ray[1] - 0.5 * kappa * left_ray[0] ** 2 if left_ray[2] else SENSOR_RANGE_M
        yr = right_ray[1] + 0.5 * kappa * right_ray[0] ** 2 if right_ray[2] else SENSOR_RANGE_M
        return yl, yr

    best_kappa = 0.0
    if px.size >= 3:
        kappas = _KAPPAS[:, None]
        yl = left_ray[1] - 0.5 * kappas * left_ray[0] ** 2 if left_ray[2] else SENSOR_RANGE_M
        yr = right_ray[1] + 0.5 * kappas * right_ray[0] ** 2 if right_ray[2] else SENSOR_RANGE_M
        bend = 0.5 * kappas * (px * px)[None, :]
        res = np.minimum(np.abs(py - (yl + bend)), np.abs(py - (-yr + bend)))
        cost = np.sum(res * res, axis=1) + 1e-9 * np.abs(_KAPPAS)  # ties: the straightest
        best_kappa = float(_KAPPAS[int(np.argmin(cost))])
    left, right = offsets(best_kappa)
    return RoadEdges(max(left, 0.0), max(right, 0.0), best_kappa, True)


# ---------------------------------------------------------------------------------------------
# Pure safety functions


def steady_lat_accel(v: float, wheel_angle_rad: float, limits: EgoLimits) -> float:
    """Steady-state lateral acceleration [m/s^2, signed] of the linear single-track model at
    ``v`` and front wheel angle ``wheel_angle_rad``: the root of
    ``delta = atan(L a / v^2) + K a`` (``K`` the understeer gradient; ``K = 0`` is the kinematic
    bicycle, ``a = v^2 tan(delta) / L``). Newton's method from the small-angle root
    ``delta / (L / v^2 + K)``, from below: the right side is concave in ``a``, so the iterates
    rise monotonically to the root."""
    if v <= 0.1 or wheel_angle_rad == 0.0:
        return 0.0
    d = abs(wheel_angle_rad)
    length, k = limits.wheelbase_m, limits.understeer_gradient_rad_per_mps2
    if k == 0.0:
        return math.copysign(v * v * math.tan(d) / length, wheel_angle_rad)
    g = length / (v * v)
    a = d / (g + k)
    for _ in range(_NEWTON_STEPS):
        u = g * a
        f = math.atan(u) + k * a - d
        a -= f / (g / (1.0 + u * u) + k)
    return math.copysign(a, wheel_angle_rad)


def wheel_angle_for(v_mps: float, lat_accel_mps2: float, limits: EgoLimits) -> float:
    """Steady-state front wheel angle [rad, signed] for lateral acceleration
    ``lat_accel_mps2`` at ``v_mps``: ``atan(L a / v^2) + K a`` (linear single-track model);
    the inverse of :func:`steady_lat_accel`."""
    v2 = max(v_mps * v_mps, 1e-6)
    a = lat_accel_mps2
    return math.atan(limits.wheelbase_m * a / v2) + limits.understeer_gradient_rad_per_mps2 * a


def _yaw_rate(v: float, steering: float, limits: EgoLimits, lat_accel_cap: float) -> float:
    """Kinematic-bicycle yaw rate [rad/s] at steering command ``steering``, capped at
    ``lat_accel_cap / v``."""
    r = v * math.tan(clip_unit(steering) * limits.max_wheel_angle_rad) / limits.wheelbase_m
    if v > 0.1:
        cap = lat_accel_cap / v
        r = min(max(r, -cap), cap)
    return r


def predicted_lateral_extremes(
    ego: EgoState,
    steering: float,
    limits: EgoLimits,
    horizon_s: float,
    curvature: float = 0.0,
    *,
    hold_s: float | None = None,
    recovery: float = 0.0,
    recovery_accel_mps2: float | None = None,
    lag_s: float = 0.0,
) -> tuple[float, float]:
    """The highest left and lowest right lateral positions [m, relative to the ego's centre now,
    left +] of the ego's footprint edges.

    ``lag_s > 0`` (with ``hold_s``, above 0.5 m/s): the single-track model with the car's yaw
    lag in the recovery instead, :func:`_lagged_lateral_extremes` (the shield's
    ``lagged_lateral_model`` option).

    Kinematic bicycle in road coordinates: yaw rate ``v tan(cmd delta_max) / L`` capped at
    ``a_lat_max / v``, relative to the road turning at ``curvature v``; the footprint's lateral
    half-extent at relative heading ``psi`` is ``w/2 |cos psi| + l/2 |sin psi|``.

    ``hold_s=None``: the command ``steering`` held over ``horizon_s``. Otherwise two phases:
    ``steering`` for ``hold_s`` (the response time: the shield decides again only then), then
    the ``recovery`` command for ``horizon_s`` with its yaw rate capped at
    ``recovery_accel_mps2 / v`` (default ``a_lat_max``).
    """
    v = ego.speed
    course = ego.heading + (math.atan2(ego.v_lat, ego.v_long) - ego.heading if v > 0.1 else 0.0)
    a_max = limits.lateral_accel_max_mps2
    if lag_s > 0.0 and hold_s is not None and v > _LAG_MIN_SPEED_MPS:
        a_rec = a_max if recovery_accel_mps2 is None else recovery_accel_mps2
        return _lagged_lateral_extremes(
            ego, course, steering, limits, horizon_s, curvature, hold_s, recovery, a_rec, lag_s
        )
    if hold_s is None:
        phases = [(_yaw_rate(v, steering, limits, a_max), horizon_s, _EDGE_SAMPLES)]
    else:
        a_rec = a_max if recovery_accel_mps2 is None else recovery_accel_mps2
        phases = [
            (_yaw_rate(v, steering, limits, a_max), hold_s, 2),
            (_yaw_rate(v, recovery, limits, a_rec), horizon_s, _EDGE_SAMPLES),
        ]
    half_w, half_l = 0.5 * limits.width_m, 0.5 * limits.length_m
    top = half_w * abs(math.cos(ego.heading)) + half_l * abs(math.sin(ego.heading))
    bottom = -top
    y0, c0, psi0 = 0.0, course, ego.heading
    for k, (r, duration, samples) in enumerate(phases):
        r_rel = r - curvature * v
        if k == 1 and recovery != 0.0:
            # The recovery turns the course towards the road's direction and ends there
            # (then the car follows the road); it needs the whole horizon only where it
            # cannot turn that way (the curve turns faster than the car may).
            intent = 1.0 if recovery > 0.0 else -1.0
            if r_rel * intent <= 0.0:
                pass
            elif c0 * intent >= 0.0:
                duration = 0.0
            else:
                duration = min(duration, abs(c0 / r_rel))
            if duration <= 0.0:
                break
        for i in range(1, samples + 1):
            t = duration * i / samples
            if abs(r_rel) > 1e-9:
                y = y0 + v / r_rel * (math.cos(c0) - math.cos(c0 + r_rel * t))
            else:
                y = y0 + v * t * math.sin(c0)
            psi = psi0 + r_rel * t
            ext = half_w * abs(math.cos(psi)) + half_l * abs(math.sin(psi))
            top = max(top, y + ext)
            bottom = min(bottom, y - ext)
        if abs(r_rel) > 1e-9:
            y0 += v / r_rel * (math.cos(c0) - math.cos(c0 + r_rel * duration))
        else:
            y0 += v * duration * math.sin(c0)
        c0 += r_rel * duration
        psi0 += r_rel * duration
    return top, bottom


def _lagged_lateral_extremes(
    ego: EgoState,
    course: float,
    steering: float,
    limits: EgoLimits,
    horizon_s: float,
    curvature: float,
    hold_s: float,
    recovery: float,
    recovery_accel_mps2: float,
    lag_s: float,
) -> tuple[float, float]:
    """:func:`predicted_lateral_extremes` with the car's yaw lag in the recovery. ``steering``
    acts at once, at its steady-state lateral acceleration (:func:`steady_lat_accel`, the
    understeer gradient included, capped at ``a_lat_max``), for ``hold_s`` (the response
    time); then the lateral acceleration approaches the ``recovery`` command's (capped at
    ``recovery_accel_mps2``) first order with time constant ``lag_s``, until the course is back
    parallel to the road (from there the car moves away from that side) or for ``horizon_s``.
    The course turns at ``a / v`` relative to the road's ``curvature v``, integrated exactly per
    ``_LAG_DT_S`` substep (the lateral position by the trapezoid rule).

    Measured against the env's vehicle model (``tests/test_shield.py``): over 9 speeds of
    5-40 m/s and steady, turning and flipping states within the cornering limit, the real
    footprint under the command for one step and the grip-capped recovery after it exceeds
    this prediction by at most 5.4 cm (the kinematic prediction's worst miss: 4.9 cm; both
    inside the edge margin), while the prediction's excess over the real path is 32-40 %
    smaller at every speed (the kinematic model's instant full-grip yaw and its 0.3 s hold
    clamp commands the car can recover from)."""
    v = ego.speed
    inv_v = 1.0 / v
    lock = limits.max_wheel_angle_rad
    a_max = limits.lateral_accel_max_mps2
    a_cmd = min(max(steady_lat_accel(v, clip_unit(steering) * lock, limits), -a_max), a_max)
    a_rec = steady_lat_accel(v, clip_unit(recovery) * lock, limits)
    a_rec = min(max(a_rec, -recovery_accel_mps2), recovery_accel_mps2)
    half_w, half_l = 0.5 * limits.width_m, 0.5 * limits.length_m
    slip = ego.heading - course  # the heading keeps its angle to the course
    ext = half_w * abs(math.cos(ego.heading)) + half_l * abs(math.sin(ego.heading))
    top, bottom = ext, -ext
    y, c, a = 0.0, course, a_cmd
    road_turn = curvature * v
    intent = 1.0 if recovery > 0.0 else -1.0
    for k, duration in enumerate((hold_s, horizon_s)):
        target = a_cmd if k == 0 else a_rec
        n = max(1, math.ceil(duration / _LAG_DT_S - 1e-9))
        dt = duration / n
        e = math.exp(-dt / lag_s)
        for _ in range(n):
            c_new = c + (target * dt + (a - target) * lag_s * (1.0 - e)) * inv_v - road_turn * dt
            a = target + (a - target) * e
            y += 0.5 * v * dt * (math.sin(c) + math.sin(c_new))
            psi = c_new + slip
            ext = half_w * abs(math.cos(psi)) + half_l * abs(math.sin(psi))
            top = max(top, y + ext)
            bottom = min(bottom, y - ext)
            turned = (c_new - c) * intent > 0.0
            c = c_new
            if k == 1 and recovery != 0.0 and turned and c * intent >= 0.0:
                return top, bottom
    return top, bottom


def _largest_command(peak: Callable[[float], float], limit: float) -> float:
    """The largest command in [-1, 1] with ``peak(cmd) <= limit``; where none has, the largest
    command (of 201) with the smallest achievable peak (no creeping outwards).
    ``peak`` grows with the command except where turning away swings the car's corner out."""
    grid = [-1.0 + 2.0 * i / (_EDGE_GRID - 1) for i in range(_EDGE_GRID)]
    peaks = [peak(c) for c in grid]
    feasible = [i for i, p in enumerate(peaks) if p <= limit]
    if not feasible:
        fine = [-1.0 + 2.0 * i / (_FALLBACK_GRID - 1) for i in range(_FALLBACK_GRID)]
        fine_peaks = [peak(c) for c in fine]
        best = min(fine_peaks) + 1e-6
        return max(c for c, p in zip(fine, fine_peaks, strict=True) if p <= best)
    i = max(feasible)
    if i == len(grid) - 1:
        return 1.0
    lo_c, hi_c = grid[i], grid[i + 1]  # feasible, infeasible
    for _ in range(_BISECT_STEPS):
        mid = 0.5 * (lo_c + hi_c)
        lo_c, hi_c = (mid, hi_c) if peak(mid) <= limit else (lo_c, mid)
    return lo_c


def edge_steering_bounds(
    ego: EgoState,
    edges: RoadEdges,
    limits: EgoLimits,
    horizon_s: float,
    margin_m: float,
    *,
    hold_s: float | None = None,
    recovery_accel_mps2: float | None = None,
    lag_s: float = 0.0,
) -> tuple[float, float]:
    """(lo, hi): the steering commands keeping the predicted footprint ``margin_m`` inside the
    edges ``edges.left`` / ``edges.right`` (grid and bisection). ``hold_s=None``: the command
    held over the horizon; else the command for ``hold_s`` followed by the recovery away from
    that edge (full lock away, yaw rate capped at ``recovery_accel_mps2 / v``) over
    ``horizon_s`` (:func:`predicted_lateral_extremes`). Where no command can (the car is
    already inside the margin, or its lateral motion cannot be stopped in time), the bound is
    the command that keeps it least far out (so it never creeps further out)."""

    def top(cmd: float) -> float:
        return predicted_lateral_extremes(
            ego,
            cmd,
            limits,
            horizon_s,
            edges.curvature,
            hold_s=hold_s,
            recovery=-1.0,
            recovery_accel_mps2=recovery_accel_mps2,
            lag_s=lag_s,
        )[0]

    def bottom_mirrored(cmd: float) -> float:
        return -predicted_lateral_extremes(
            ego,
            -cmd,
            limits,
            horizon_s,
            edges.curvature,
            hold_s=hold_s,
            recovery=1.0,
            recovery_accel_mps2=recovery_accel_mps2,
            lag_s=lag_s,
        )[1]

    hi = _largest_command(top, edges.left - margin_m)
    lo = -_largest_command(bottom_mirrored, edges.right - margin_m)
    return lo, hi


def _min_bound(a: float | None, b: float | None) -> float | None:
    """The tighter of two optional upper bounds."""
    if a is None:
        return b
    return a if b is None else min(a, b)


def lateral_gap(ego: EgoState, other: Other, limits: EgoLimits) -> float:
    """Lateral gap [m] between the footprints (negative: overlapping laterally)."""
    ext = 0.5 * limits.width_m * abs(math.cos(ego.heading)) + 0.5 * limits.length_m * abs(
        math.sin(ego.heading)
    )
    return abs(other.d - ego.offset) - ext - 0.5 * other.width


def lateral_unsafe(
    ego: EgoState, other: Other, limits: EgoLimits, cfg: ShieldConfig, rho: float
) -> bool:
    """RSS lateral distance violated (both speeds measured towards the other)."""
    side = 1.0 if other.d >= ego.offset else -1.0
    need = rss.lateral_safe_distance(
        side * ego.v_lat, -side * other.v_lat, rho, cfg.a_lat_max_mps2, cfg.b_lat_min_mps2, cfg.mu_m
    )
    return lateral_gap(ego, other, limits) < need


def bumper_gap(other: Other, limits: EgoLimits) -> float:
    """Longitudinal gap [m] bumper to bumper (negative: overlapping along the lane)."""
    return abs(other.s) - 0.5 * (limits.length_m + other.length)


# ---------------------------------------------------------------------------------------------
# The shield


class Shield:
    """Safety layer around ``inner``: RSS longitudinal, lateral and road-edge clamps, MOBIL
    overtaking (module docstring).

    Per step it records ``last_commands`` (``"inner"``, ``"shield"``, ``"flags"`` = the
    :data:`FLAG_NAMES` as 0/1, ``"safe_distance"`` (RSS, with ``a_max_accel_mps2``) and
    ``"gap"`` (bumper to bumper) to the nearest leader in the path [m, inf if none],
    ``"target_lane"`` (the lane change's target relative to the current lane: +1 left, -1
    right; 0 with none, and once the ego has crossed into the target lane and settles), and
    the inner controller's own ``last_commands`` under ``"inner/<key>"``), plus the attributes
    ``intervened`` (bool: the command differs from the inner one) and ``reasons`` (dict of the
    four reason flags; ``lane_change`` is set on every step of a change).
    """

    def __init__(
        self,
        inner: Controller,
        config: ShieldConfig | None = None,
        vehicle: EgoLimits | VehicleLike | None = None,
        *,
        step_length_s: float = 0.1,
        tracking: TrackingConfig | None = None,
        track_angles_deg: Sequence[float] | None = None,
        name: str | None = None,
    ) -> None:
        """``vehicle``: the ego's ``VehicleParams`` (or ready ``EgoLimits``; None: defaults);
        ``step_length_s``: the env step [s]; ``tracking``: the lane-change steering law's gains
        (default Table 1); ``track_angles_deg``: the env's rangefinder angles (default the
        ``gym_torcs`` preset, the env's default). Raises ConfigError on inconsistent values."""
        self.inner = inner
        self.cfg = ShieldConfig() if config is None else config
        self.limits = EgoLimits.of(vehicle)
        if not (math.isfinite(step_length_s) and step_length_s > 0.0):
            raise ConfigError("Shield", "step_length_s", step_length_s, "must be finite and > 0")
        self.step_length_s = float(step_length_s)
        rho = self.step_length_s if self.cfg.rho_s is None else self.cfg.rho_s
        if rho < self.step_length_s * (1.0 - 1e-9):
            raise ConfigError(
                "ShieldConfig",
                "rho_s",
                self.cfg.rho_s,
                f"must be >= the step length {self.step_length_s:g} s (the shield cannot "
                "respond faster than it decides)",
            )
        self.rho_s = rho
        b_min = (
            self.cfg.b_min_ego_fraction * self.limits.max_decel_mps2
            if self.cfg.b_min_ego_mps2 is None
            else self.cfg.b_min_ego_mps2
        )
        if b_min > self.limits.max_decel_mps2:
            raise ConfigError(
                "ShieldConfig",
                "b_min_ego_mps2",
                b_min,
                f"must be <= the ego's full-brake deceleration {self.limits.max_decel_mps2:g} "
                "m/s^2",
            )
        self.b_min_ego = b_min
        signal_decel = b_min if self.cfg.signal_decel_mps2 is None else self.cfg.signal_decel_mps2
        if signal_decel > self.limits.max_decel_mps2:
            raise ConfigError(
                "ShieldConfig",
                "signal_decel_mps2",
                signal_decel,
                f"must be <= the ego's full-brake deceleration {self.limits.max_decel_mps2:g} "
                "m/s^2",
            )
        self.signals = SignalStop(signal_decel, self.cfg.signal_margin_m)
        self.recovery_accel_mps2 = (
            self.cfg.recovery_lat_accel_fraction * self.limits.lateral_accel_max_mps2
        )
        # The lateral and edge predictions: the command held for the response time plus the
        # yaw lag, kinematic, or for the response time with the lag in the recovery (default).
        self._hold_kw: dict[str, float] = (
            {"hold_s": self.rho_s, "lag_s": self.cfg.yaw_lag_s}
            if self.cfg.lagged_lateral_model
            else {"hold_s": self.rho_s + self.cfg.yaw_lag_s}
        )
        self.tracking = TrackingConfig() if tracking is None else tracking
        angles = TRACK_PRESETS["gym_torcs"] if track_angles_deg is None else track_angles_deg
        self.track_angles_deg = tuple(float(a) for a in angles)
        self.name = f"{getattr(inner, 'name', 'inner')}+shield" if name is None else name
        self.last_commands: dict[str, np.ndarray] = {}
        self.intervened = False
        self.reasons: dict[str, bool] = dict.fromkeys(FLAG_NAMES[1:], False)
        self.reset_state()

    # -- episode state ----------------------------------------------------------------------

    @property
    def apf_active(self) -> bool | None:
        """The inner controller's APF activity (None where it has no APF)."""
        active = getattr(self.inner, "apf_active", None)
        return None if active is None else bool(active)

    def reset_state(self) -> None:
        """Forget the lane change in progress."""
        self._target_rel = 0  # target lane relative to the current lane (-1, 0, +1)
        self._changing = False  # a change (or its abort / settling) is in progress
        self._crossed = False
        self._prev_offset: float | None = None
        self._curvatures: list[float] = []  # the last curvature fits (speed rule)
        self._lanes: LaneChoice | None = None  # this step's laneChoice key (None: no key)
        self._turn_steps = -1  # rule 3b: steps since the junction (-1: not steering)
        self._frame_shift = 0  # this step's lanes from the reference lane to the occupied one
        self._path_speed = math.inf  # rule 3b's speed limit of this step [m/s]
        self._a_lat_model = 0.0  # rule 8: the lateral acceleration its yaw-lag model predicts
        self._incentive_avg = {1: 0.0, -1: 0.0}  # incentive_memory_s: MOBIL's averaged incentive
        self.signals.reset()

    def _end_lane_change(self) -> None:
        """Forget the lane change in progress only (the rest of the episode state stays)."""
        self._target_rel = 0
        self._changing = False
        self._crossed = False

    def reset(self, seed: int | None = None) -> None:
        """Reset the inner controller and the lane-change state."""
        self.inner.reset(seed)
        self.reset_state()

    # -- the step ---------------------------------------------------------------------------

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """The inner command where safe, else the nearest safe one (module docstring)."""
        inner_cmd = np.asarray(self.inner.act(obs), dtype=np.float32).reshape(2)
        steer_in, accel_in = float(inner_cmd[0]), float(inner_cmd[1])
        ego, others, self._lanes = self.occupied_frame(obs)
        edges = road_edges(obs, self.track_angles_deg, ego)
        reasons = dict.fromkeys(FLAG_NAMES[1:], False)

        self._update_lane_change(ego, others, edges)
        steer = steer_in
        if self._changing:
            steer = self.lane_change_steering(ego, self._lane_end_lat_speed(obs, ego))
            reasons["lane_change"] = True
        turn_steer = self._turn_steering(obs, ego)
        if turn_steer is not None:
            if self._changing:
                self._end_lane_change()
                reasons["lane_change"] = False
            steer = turn_steer
            reasons["turn"] = True
        evade = self.intruder(ego, others) if self.cfg.evade_intruders else None
        if evade is not None and turn_steer is None:
            steer = self._evade_steering(ego, others, edges, evade[1], steer)
            reasons["evade"] = True
        if self.cfg.grip_steer_limit:
            lo_g, hi_g = self.grip_steer_bounds(ego.speed, self._a_lat_model)
            if not lo_g <= steer <= hi_g:
                steer = min(max(steer, lo_g), hi_g)
                reasons["grip"] = True

        # Lateral (vehicles) and road edge: the command, held for the response time, must
        # leave a recovery (full lock away at the recovery lateral acceleration) that keeps the
        # footprint out of every lateral conflict zone and inside the road edges.
        margin = self.cfg.road_edge_margin_m
        veh_left, veh_right = self._vehicle_limits(ego, others)
        line_left, line_right = self._lane_line_limits(ego, others, edges)
        veh_left, veh_right = min(veh_left, line_left), min(veh_right, line_right)
        road_left, road_right = edges.left - margin, edges.right - margin
        s_lat = steer
        if math.isfinite(veh_left) or math.isfinite(veh_right):
            lo_v, hi_v = self._steering_bounds(ego, veh_left, veh_right, edges.curvature, steer)
            if lo_v > hi_v:  # boxed in on both sides: the middle of the two least-bad bounds
                lo_v = hi_v = 0.5 * (lo_v + hi_v)
            s_lat = min(max(steer, lo_v), hi_v)
        if abs(s_lat - steer) > _CHANGE_EPS:
            reasons["lateral"] = True
        # Road edge (wins over the vehicle clamp).
        lo_e, hi_e = self._steering_bounds(ego, road_left, road_right, edges.curvature, s_lat)
        if lo_e > hi_e:
            lo_e = hi_e = 0.5 * (lo_e + hi_e)
        s_final = min(max(s_lat, lo_e), hi_e)
        if abs(s_final - s_lat) > _CHANGE_EPS:
            reasons["edge"] = True

        # Longitudinal.
        accel_bound, safe_d, gap = self._accel_bound(ego, others)
        accel = accel_in
        if accel_bound is not None and accel > accel_bound:
            accel = accel_bound
            reasons["longitudinal"] = True
        self._curvatures.append(edges.curvature if edges.measured else 0.0)
        del self._curvatures[: -self.cfg.curvature_steps]
        speed_bound = _min_bound(self._speed_bound(ego, edges), self._turn_bound(obs, ego))
        if turn_steer is not None and math.isfinite(self._path_speed):
            speed_bound = _min_bound(speed_bound, self._profile_bound(ego, self._path_speed))
        if speed_bound is not None and accel > speed_bound:
            accel = speed_bound
            reasons["speed"] = True
        keep_right = self._keep_right_bound(ego, others)
        if keep_right is not None and accel > keep_right:
            accel = keep_right
            reasons["longitudinal"] = True
        signal_bound = self._signal_bound(obs, ego)
        if signal_bound is not None and accel > signal_bound:
            accel = signal_bound
            reasons["signal"] = True
        end_bound = self._lane_end_bound(obs, ego)
        if end_bound is not None and accel > end_bound:
            accel = end_bound
            reasons["longitudinal"] = True
        escaping = self._changing and evade is not None and self._target_rel == -evade[1]
        if evade is not None and not (escaping and evade[2] > self.cfg.evade_brake_within_s):
            evade_bound = self._evade_accel(ego, evade[0], evade[2])
            if evade_bound is not None and accel > evade_bound:
                accel = evade_bound
                reasons["evade"] = True
        sweep_bound = self._sweep_bound(obs, ego) if turn_steer is not None else None
        if sweep_bound is not None and accel > sweep_bound:
            accel = sweep_bound
            reasons["sweep"] = True

        out = make_action(s_final, accel)
        self.intervened = bool(np.any(np.abs(out - make_action(steer_in, accel_in)) > _CHANGE_EPS))
        self.reasons = reasons
        flags = [float(self.intervened)] + [float(reasons[k]) for k in FLAG_NAMES[1:]]
        commands: dict[str, np.ndarray] = {
            "inner": inner_cmd.copy(),
            "shield": out.copy(),
            "flags": np.array(flags, dtype=np.float32),
            "safe_distance": np.array([safe_d], dtype=np.float32),
            "gap": np.array([gap], dtype=np.float32),
            "target_lane": np.array([float(self._target_rel if self._changing else 0)], np.float32),
        }
        inner_last = getattr(self.inner, "last_commands", None)
        if isinstance(inner_last, Mapping):
            for k, v in inner_last.items():
                commands[f"inner/{k}"] = np.asarray(v, dtype=np.float32)
        self.last_commands = commands
        self._prev_offset = ego.offset
        self._a_lat_model = self._lat_accel_after(ego.speed, float(out[0]), self._a_lat_model)
        return out

    def occupied_frame(
        self, obs: Mapping[str, np.ndarray]
    ) -> tuple[EgoState, list[Other], LaneChoice | None]:
        """The ego, its neighbours and the ``laneChoice`` key in the frame of the lane the ego
        occupies (the one its centre is in).

        The env measures ``laneOffset``, the neighbours' ``d`` and ``laneChoice`` against the
        ego's reference lane, which is the occupied one except within 100 m of the end of a
        lane that does not continue along the route: there the reference is already the
        nearest lane that does (:mod:`drl_safety.env.route`), so that a lane tracker moves over
        in time. The shield's rules are about the lanes the car is in: seen from the reference
        lane, an ego still in the ending lane would be beyond its own lane's line, and the
        lane-line rule would push it across into whatever is alongside. Shifted by whole
        lanes, the ending lane is the ego's own (``hereContinues`` 0) and the lane it must
        reach is its neighbour; nothing changes where the two lanes are the same."""
        ego = ego_state(obs)
        others = parse_neighbours(
            obs, self.cfg.b_max_other_fallback_mps2, self.cfg.b_max_other_min_mps2
        )
        lanes = read_lane_choice(obs)
        k = round(ego.offset / ego.lane_width)
        self._frame_shift = k  # lanes from the reference lane to the occupied one
        if k == 0:
            return ego, others, lanes
        shift = k * ego.lane_width
        ego = dataclasses.replace(ego, offset=ego.offset - shift)
        others = [dataclasses.replace(o, d=o.d - shift) for o in others]
        return ego, others, None if lanes is None else lanes.seen_from(k)

    def _lane_end_bound(self, obs: Mapping[str, np.ndarray], ego: EgoState) -> float | None:
        """Rule 10: in a lane that does not continue along the route (``laneChoice``), the
        acceleration command bound that stops the front bumper ``stop_margin_m`` plus
        ``lane_end_room_m`` (0 once a change out of the lane is under way) before the lane's end
        (``turnAhead``'s distance), braking at the comfortable b_min (harder, up to full brake,
        only where it must), as behind a standing car there: an on-ramp's
        acceleration lane runs out, and a car that cannot move over yet drops back and waits,
        as SUMO's drivers do. None elsewhere, or where full throttle stays safe."""
        dist = self._lane_end_distance(obs)
        if dist is None:
            return None
        room = 0.0 if self._leaving_ending_lane() else self.cfg.lane_end_room_m
        stop_m = dist - 0.5 * self.limits.length_m - self.cfg.stop_margin_m - room
        return self._standing_bound(stop_m, ego, self.b_min_ego)

    def _standing_bound(
        self, gap_m: float, ego: EgoState, b_mps2: float, b_front_mps2: float | None = None
    ) -> float | None:
        """The acceleration command bound for a standing obstacle ``gap_m`` ahead (RSS with
        ``b_mps2`` as the ego's braking, harder up to full brake only where it must); None
        where full throttle for the response time stays safe. ``b_front_mps2`` (default
        ``b_mps2``) is the front car's braking in RSS's proper response: for a standing
        obstacle it matters only where the ego must brake harder than it
        (:func:`drl_safety.rss.proper_braking`'s second condition, conservative there)."""
        a_cap = self._a_cap(ego)
        b_front = b_mps2 if b_front_mps2 is None else b_front_mps2
        a = rss.acceleration_bound(
            max(gap_m, 0.0), ego.v_long, 0.0, self.rho_s, a_cap, b_mps2, b_front
        )
        return None if a >= a_cap else self.command_for_accel(a, ego)

    def _lane_end_distance(self, obs: Mapping[str, np.ndarray]) -> float | None:
        """Distance [m] from the ego's centre to the end of the lane it occupies where that
        lane does not continue along the route (``laneChoice``, ``turnAhead``); None where it
        continues, or the keys are missing, or the end is out of range."""
        lanes = self._lanes
        raw = obs.get(TURN_AHEAD_KEY)
        if lanes is None or lanes.in_junction or lanes.here_continues or raw is None:
            return None
        dist = float(np.asarray(raw, dtype=float).ravel()[0])
        return dist if math.isfinite(dist) and dist < TURN_RANGE_M else None

    def _leaving_ending_lane(self) -> bool:
        """A shield lane change out of a lane that does not continue, into one that does, is
        under way (not aborted)."""
        lanes = self._lanes
        return (
            self._changing
            and self._target_rel != 0
            and lanes is not None
            and not lanes.here_continues
            and lanes.continues(self._target_rel)
        )

    def _lane_end_lat_speed(self, obs: Mapping[str, np.ndarray], ego: EgoState) -> float | None:
        """Rule 10: the lateral speed [m/s] of a change out of a lane that does not continue
        that takes the footprint out of it before its end (at least the normal
        ``lane_change_lat_speed_mps``, at most ``lane_end_lat_speed_mps``); None (the normal
        speed) for any other change."""
        dist = self._lane_end_distance(obs) if self._leaving_ending_lane() else None
        if dist is None:
            return None
        side = 1.0 if self._target_rel > 0 else -1.0
        across = 0.5 * (ego.lane_width + self.limits.width_m) - side * ego.offset
        t_end = max(dist - 0.5 * self.limits.length_m, 0.0) / max(ego.v_long, 1.0)
        need = across / max(t_end, 1e-3)
        return min(max(need, self.cfg.lane_change_lat_speed_mps), self.cfg.lane_end_lat_speed_mps)

    # -- lateral and edge clamps --------------------------------------------------------

    def _peaks(self, ego: EgoState, cmd: float, curvature: float) -> tuple[float, float]:
        """(top, bottom) of the footprint for ``cmd`` held for the response time, each followed
        by the recovery away from that side."""
        kw = {"recovery_accel_mps2": self.recovery_accel_mps2, **self._hold_kw}
        h = self.cfg.edge_horizon_s
        top = predicted_lateral_extremes(ego, cmd, self.limits, h, curvature, recovery=-1.0, **kw)[
            0
        ]
        bottom = predicted_lateral_extremes(
            ego, cmd, self.limits, h, curvature, recovery=1.0, **kw
        )[1]
        return top, bottom

    def _steering_bounds(
        self, ego: EgoState, left: float, right: float, curvature: float, cmd: float
    ) -> tuple[float, float]:
        """(lo, hi) steering bounds keeping the footprint below ``left`` and above ``-right``
        [m from the ego's centre]; (-1, 1) without computing where ``cmd`` is within both."""
        top, bottom = self._peaks(ego, cmd, curvature)
        if top <= left and bottom >= -right:
            return -1.0, 1.0
        return edge_steering_bounds(
            ego,
            RoadEdges(left, right, curvature, True),
            self.limits,
            self.cfg.edge_horizon_s,
            0.0,
            recovery_accel_mps2=self.recovery_accel_mps2,
            **self._hold_kw,
        )

    def _vehicle_limits(self, ego: EgoState, others: Sequence[Other]) -> tuple[float, float]:
        """Lateral room [m from the ego's centre] to the nearest lateral conflict zone on the
        left and on the right (inf: none).

        A vehicle beside the ego (footprints not overlapping across the lane) that is
        longitudinally not safe (:meth:`_lon_unsafe`) bounds the ego's lateral motion at its
        near side, less the RSS margin ``mu`` and its own worst-case lateral travel towards the
        ego (:func:`drl_safety.rss.lateral_displacement`: ``a_lat_max`` for the response time,
        then braking at ``b_lat_min``): the RSS lateral safe distance with the ego's part
        predicted from its command instead of assumed."""
        left, right = math.inf, math.inf
        for o in others:
            if lateral_gap(ego, o, self.limits) <= 0.0 or not self._lon_unsafe(ego, o):
                continue
            side = 1.0 if o.d >= ego.offset else -1.0
            disp = max(
                0.0,
                rss.lateral_displacement(
                    -side * o.v_lat, self.rho_s, self.cfg.a_lat_max_mps2, self.cfg.b_lat_min_mps2
                ),
            )
            room = abs(o.d - ego.offset) - 0.5 * o.width - self.cfg.mu_m - disp
            if side > 0:
                left = min(left, room)
            else:
                right = min(right, room)
        return left, right

    # -- longitudinal -----------------------------------------------------------------------

    def _a_cap(self, ego: EgoState) -> float:
        return self.limits.drive_accel(ego.v_long)

    def _a_rss(self, ego: EgoState) -> float:
        return self._a_cap(ego) if self.cfg.a_max_accel_mps2 is None else self.cfg.a_max_accel_mps2

    def ego_safe_distance(self, ego: EgoState, other: Other) -> float:
        """RSS safe distance [m] of the ego behind ``other``, plus ``stop_margin_m``."""
        return self.cfg.stop_margin_m + rss.longitudinal_safe_distance(
            ego.v_long, other.v_long, self.rho_s, self._a_rss(ego), self.b_min_ego, other.decel
        )

    def follower_safe_distance(self, ego: EgoState, other: Other) -> float:
        """RSS safe distance [m] of ``other`` behind the ego (it brakes at b_safe, may
        accelerate at the IDM a during the response), plus ``stop_margin_m``."""
        return self.cfg.stop_margin_m + rss.longitudinal_safe_distance(
            other.v_long,
            ego.v_long,
            self.rho_s,
            self.cfg.idm_accel_mps2,
            self.cfg.b_safe_mps2,
            self.limits.max_decel_mps2,
        )

    def _lon_unsafe(self, ego: EgoState, o: Other) -> bool:
        gap = bumper_gap(o, self.limits)
        if gap < 0.0:
            return True
        if o.s > 0.0:
            return gap < self.ego_safe_distance(ego, o)
        return gap < self.follower_safe_distance(ego, o)

    def _corridor(self, ego: EgoState) -> tuple[float, float]:
        """Lateral interval [m, ego-lane frame] of the lanes in the ego's path."""
        w = ego.lane_width
        ext = 0.5 * self.limits.width_m
        disp = rss.lateral_displacement(
            abs(ego.v_lat), self.rho_s, self.cfg.a_lat_max_mps2, self.cfg.b_lat_min_mps2
        )
        lo = ego.offset - ext - (max(0.0, disp) if ego.v_lat < 0.0 else 0.0)
        hi = ego.offset + ext + (max(0.0, disp) if ego.v_lat > 0.0 else 0.0)
        tol = _CORRIDOR_TOL_M  # a footprint just over a line is the lateral rule's business
        k_lo = math.floor((lo + tol) / w + 0.5)
        k_hi = math.floor((hi - tol) / w + 0.5)
        if self._changing:
            k_lo = min(k_lo, self._target_rel)
            k_hi = max(k_hi, self._target_rel)
        return (k_lo - 0.5) * w, (k_hi + 0.5) * w

    def in_path(self, ego: EgoState, o: Other) -> bool:
        """Whether ``o`` is ahead in the ego's path (module docstring)."""
        if o.s <= 0.0:
            return False
        if bumper_gap(o, self.limits) < 0.0 and lateral_gap(ego, o, self.limits) > 0.0:
            return False  # alongside: the lateral rule's business
        lo, hi = self._corridor(ego)
        disp = max(
            0.0,
            rss.lateral_displacement(
                abs(o.v_lat), self.rho_s, self.cfg.a_lat_max_mps2, self.cfg.b_lat_min_mps2
            ),
        )
        o_lo = o.d - 0.5 * o.width - (disp if o.v_lat < 0.0 else 0.0)
        o_hi = o.d + 0.5 * o.width + (disp if o.v_lat > 0.0 else 0.0)
        if o_hi > lo + 0.05 and o_lo < hi - 0.05:
            return True
        return lateral_unsafe(ego, o, self.limits, self.cfg, self.rho_s)

    def _accel_bound(
        self, ego: EgoState, others: Sequence[Other]
    ) -> tuple[float | None, float, float]:
        """(acceleration command bound or None, safe distance, gap) for the leaders in path."""
        bound = math.inf
        nearest_gap, nearest_safe = math.inf, math.inf
        a_cap = self._a_cap(ego)
        for o in others:
            if not self.in_path(ego, o):
                continue
            gap = bumper_gap(o, self.limits)
            a = rss.acceleration_bound(
                gap - self.cfg.stop_margin_m,
                ego.v_long,
                o.v_long,
                self.rho_s,
                a_cap,
                self.b_min_ego,
                o.decel,
            )
            if gap < nearest_gap:
                nearest_gap, nearest_safe = gap, self.ego_safe_distance(ego, o)
            if a < a_cap:
                bound = min(bound, a)
        if not math.isfinite(bound) and bound > 0.0:
            return None, nearest_safe, nearest_gap
        return self.command_for_accel(bound, ego), nearest_safe, nearest_gap

    def max_speed(self, ego: EgoState, edges: RoadEdges) -> float:
        """The speed [m/s] the ego may drive at (rule 5): within the grip in the fitted curve,
        ``sqrt(curve_lat_accel_fraction a_lat_max / |kappa|)``, and, with
        ``speed_limit_cap``, at most the lane's ``speedLimit``."""
        v_max = math.inf
        kappa = self._steady_curvature()
        if abs(kappa) > 1e-9:
            v_max = math.sqrt(
                self.cfg.curve_lat_accel_fraction * self.limits.lateral_accel_max_mps2 / abs(kappa)
            )
        if self.cfg.speed_limit_cap:
            v_max = min(v_max, ego.speed_limit)
        return v_max

    def _steady_curvature(self) -> float:
        """The road curvature [1/m] the speed rule uses: of the fits of the last
        ``curvature_steps`` steps, the smallest in magnitude if all have the same sign, else 0
        (a fit that flickers, as at a ramp or a junction where rays see other edges, is not a
        curve)."""
        fits = self._curvatures
        if len(fits) < self.cfg.curvature_steps:
            return 0.0
        if all(k > 0.0 for k in fits) or all(k < 0.0 for k in fits):
            return min(fits, key=abs)
        return 0.0

    def _speed_bound(self, ego: EgoState, edges: RoadEdges) -> float | None:
        """Acceleration command bound that brings the speed to :meth:`max_speed` within one
        response time, braking at most at b_min (it is no emergency: the speed is only above
        what the curve allows with headroom); None where full throttle cannot exceed it within
        one step."""
        v_max = self.max_speed(ego, edges)
        if not math.isfinite(v_max):
            return None
        if ego.v_long + self._a_cap(ego) * self.rho_s <= v_max:
            return None
        a = max((v_max - ego.v_long) / self.rho_s, -self.b_min_ego)
        return self.command_for_accel(a, ego)

    def turn_speed(self, radius_m: float) -> float:
        """Rule 5b's speed [m/s] through a junction path of radius ``radius_m``."""
        a_lat = self.cfg.turn_lat_accel_fraction * self.limits.lateral_accel_max_mps2
        return math.sqrt(a_lat * radius_m)

    def _turn_bound(self, obs: Mapping[str, np.ndarray], ego: EgoState) -> float | None:
        """Rule 5b: the acceleration command bound that keeps the speed under the profile
        ``sqrt(v_turn^2 + 2 b d)`` to the route's next junction path ``d`` metres ahead (the
        ``turnAhead`` key; ``v_turn`` its :meth:`turn_speed`, ``b`` half of b_min), reached
        within one response time, braking at most at b_min (full brake where the profile is
        already far below). None without the key or a turn in range, or where full throttle
        for a step stays under the profile."""
        raw = obs.get(TURN_AHEAD_KEY)
        if raw is None:
            return None
        dist, radius = (float(x) for x in np.asarray(raw, dtype=float).ravel()[:2])
        if radius >= TURN_RANGE_M:
            return None
        v_turn = self.turn_speed(radius)
        v_allowed = math.sqrt(v_turn * v_turn + _TURN_DECEL_FRACTION * self.b_min_ego * dist * 2.0)
        return self._profile_bound(ego, v_allowed)

    def _profile_bound(self, ego: EgoState, v_allowed: float) -> float | None:
        """The acceleration command that brings the speed to ``v_allowed`` within one response
        time, braking at most at b_min (up to full brake where the speed is far above); None
        where full throttle for a step stays under it."""
        v = ego.v_long
        if v + self._a_cap(ego) * self.rho_s <= v_allowed:
            return None
        a = (v_allowed - v) / self.rho_s
        if v - v_allowed > self.b_min_ego * self.rho_s * 2.0:  # far above: brake up to full
            a = max(a, -self.limits.max_decel_mps2)
        else:
            a = max(a, -self.b_min_ego)
        return self.command_for_accel(a, ego)

    def _turn_steering(self, obs: Mapping[str, np.ndarray], ego: EgoState) -> float | None:
        """Rule 3b: pure pursuit along the route's path (the ``pathAhead`` key) from
        ``turn_steer_ahead_s`` (at least ``turn_steer_ahead_min_m``) before a junction path of
        radius below ``turn_steer_radius_m`` (``turnAhead``) through it, and after it until the
        car is settled on its lane; None elsewhere or without the keys.

        The look-ahead point lies ``pursuit_lookahead_s`` of speed (clipped to the min and max)
        along the path; the chord from the rear axle to it gives the curvature, and the
        wheel angle ``atan(L kappa)`` the command."""
        raw_turn, raw_path = obs.get(TURN_AHEAD_KEY), obs.get(PATH_AHEAD_KEY)
        if raw_turn is None or raw_path is None:
            return None
        cfg = self.cfg
        self._path_speed = math.inf
        dist, radius = (float(v) for v in np.asarray(raw_turn, dtype=float).ravel()[:2])
        reach = max(cfg.turn_steer_ahead_min_m, cfg.turn_steer_ahead_s * ego.v_long)
        start = radius < cfg.turn_steer_radius_m and dist <= reach
        if start and self._frame_shift != 0 and self._turn_steps < 0 and dist > 0.0:
            # Not yet in the route's lane: the strategic change (rule 10) comes first; steering
            # along the route's path from here would cut across the lane between (found on
            # the town: into the car behind there, which the lane-change abort had seen).
            start = False
        if start:
            self._turn_steps = 0
        elif self._turn_steps >= 0:
            self._turn_steps += 1
            settled = (
                abs(ego.offset) < cfg.turn_steer_settle_m
                and abs(ego.heading_error) < cfg.turn_steer_settle_rad
            )
            if settled or self._turn_steps * self.step_length_s > cfg.turn_steer_settle_max_s:
                self._turn_steps = -1
                return None
        else:
            return None
        path = np.asarray(raw_path, dtype=float).reshape(-1, 2)
        look = self._pursuit_lookahead(ego.v_long)
        ahead = np.asarray(PATH_AHEAD_M[: len(path)], dtype=float)
        px = float(np.interp(look, ahead, path[:, 0]))
        py = float(np.interp(look, ahead, path[:, 1]))
        px += self.limits.rear_axle_m  # from the rear axle
        chord2 = px * px + py * py
        if chord2 < 1e-6:
            return None
        kappa = 2.0 * py / chord2
        wheel = math.atan(self.limits.wheelbase_m * kappa)
        self._path_speed = self._path_speed_limit(path, ahead, look)
        return clip_unit(wheel / self.limits.max_wheel_angle_rad)

    def _sweep_bound(self, obs: Mapping[str, np.ndarray], ego: EgoState) -> float | None:
        """Rule 11 (:mod:`drl_safety.controllers.sweep`): the acceleration command that stops
        the ego at the last predicted pose of its turn before the first one another vehicle's
        extrapolated footprint would cover; None where no pose conflicts, the option is off or
        the ``neighbourPoses``, ``neighbours`` or ``pathAhead`` key is missing."""
        cfg = self.cfg
        raw_poses, raw_nb = obs.get(NEIGHBOUR_POSES_KEY), obs.get(NEIGHBOURS_KEY)
        raw_path = obs.get(PATH_AHEAD_KEY)
        if not cfg.sweep_check or raw_poses is None or raw_nb is None or raw_path is None:
            return None
        nb = np.asarray(raw_nb, dtype=float).reshape(NEIGHBOURS_SHAPE)
        present = nb[:, COL_PRESENT] > 0.5
        if not present.any():
            return None
        radar = np.asarray(raw_poses, dtype=float).reshape(NEIGHBOUR_POSES_SHAPE)[present]
        others = np.column_stack((radar, nb[present, COL_LENGTH], nb[present, COL_WIDTH]))
        v = max(ego.v_long, cfg.sweep_creep_speed_mps)
        n = max(1, math.ceil(cfg.sweep_horizon_s / self.step_length_s - 1e-9))
        path = np.asarray(raw_path, dtype=float).reshape(-1, 2)
        look = self._pursuit_lookahead(v)
        lim = self.limits
        poses, travelled = pursuit_poses(
            path,
            np.asarray(PATH_AHEAD_M[: len(path)], dtype=float),
            speed_mps=v,
            step_s=self.step_length_s,
            n_steps=n,
            lookahead_m=look,
            wheelbase_m=lim.wheelbase_m,
            rear_axle_m=lim.rear_axle_m,
            max_wheel_angle_rad=lim.max_wheel_angle_rad,
        )
        j = stop_pose(
            poses,
            self.step_length_s * np.arange(n + 1, dtype=float),
            others,
            ego_length_m=lim.length_m,
            ego_width_m=lim.width_m,
            margin_m=cfg.sweep_margin_m,
            time_factor=cfg.sweep_time_factor,
            slack_s=cfg.sweep_slack_s,
            same_direction_rad=math.radians(cfg.sweep_same_direction_deg),
            accel_mps2=cfg.sweep_other_accel_mps2,
            speed_cap_mps=ego.speed_limit,
        )
        if j is None:
            return None
        room = float(travelled[j])
        raw_turn = obs.get(TURN_AHEAD_KEY)
        to_junction = float(np.asarray(raw_turn).ravel()[0]) if raw_turn is not None else 0.0
        if to_junction > 0.0:  # not yet in the junction: wait before it, blocking no one
            room = min(room, max(0.0, to_junction - 0.5 * lim.length_m - cfg.sweep_margin_m))
        return self._standing_bound(room, ego, self.b_min_ego, self.cfg.b_max_other_min_mps2)

    def _pursuit_lookahead(self, speed_mps: float) -> float:
        """Rule 3b's look-ahead distance along the path [m]: ``pursuit_lookahead_s`` of
        ``speed_mps``, clipped to the configured min and max."""
        cfg = self.cfg
        return min(
            max(cfg.pursuit_lookahead_s * speed_mps, cfg.pursuit_lookahead_min_m),
            cfg.pursuit_lookahead_max_m,
        )

    def _path_speed_limit(
        self, path: NDArray[np.float64], ahead: NDArray[np.float64], look: float
    ) -> float:
        """Rule 3b's speed [m/s]: for each point of the path, the arc from the rear axle to
        it has curvature ``2 y / (x^2 + y^2)``; where its radius is below
        ``turn_steer_radius_m`` the speed stays under :meth:`turn_speed` of it, reached
        braking at half b_min over the path beyond the look-ahead distance (a junction's kink
        that ``turnAhead``'s mean radius does not show)."""
        x = path[:, 0] + self.limits.rear_axle_m
        y = path[:, 1]
        kappa = np.abs(2.0 * y / np.maximum(x * x + y * y, 1e-6))
        radius = 1.0 / np.maximum(kappa, 1e-9)
        tight = radius < self.cfg.turn_steer_radius_m
        if not tight.any():
            return math.inf
        a_lat = self.cfg.turn_lat_accel_fraction * self.limits.lateral_accel_max_mps2
        room = np.maximum(ahead - look, 0.0)
        v = np.sqrt(a_lat * radius + _TURN_DECEL_FRACTION * self.b_min_ego * room * 2.0)
        return float(np.min(v[tight]))

    def _signal_bound(self, obs: Mapping[str, np.ndarray], ego: EgoState) -> float | None:
        """Rule 6: the acceleration command bound that stops the ego before a red (or amber)
        stop line, as behind a standing leader there; None where no signal asks to stop or
        full throttle stays safe."""
        stop_m = self.signals.stop_distance(obs, ego.v_long)
        if stop_m is None:
            return None
        return self._standing_bound(stop_m, ego, self.signals.comfort_decel_mps2)

    def _keep_right_bound(self, ego: EgoState, others: Sequence[Other]) -> float | None:
        """Rule 7: the acceleration command bound that keeps the ego from passing a slower car
        in the lane to its left (None: no such car, the rule is off, or the ego is below
        ``overtake_right_below_mps``).

        As SUMO's LC2013 does for its own drivers (``lcOvertakeRight`` 0): the nearest such car
        whose front is ahead of the ego's is followed like a leader, with both cars' braking
        the ego's comfortable ``b_min`` and the ego braking at most that; one alongside (gaps
        overlapping) makes the ego drop back at ``b_min`` to ``keep_right_drop_back_mps``
        below its speed. The rule never takes the ego below ``overtake_right_below_mps``.
        Besides the law, it keeps the ego out of the blind spot of a car that may move right:
        on the stress suite's cut-ins from the left, the shielded learners that passed on the
        right were side-swiped where SUMO's driver, holding back, was not.
        """
        cfg = self.cfg
        v_free = cfg.overtake_right_below_mps
        if not cfg.keep_right or ego.v_long <= v_free:
            return None
        w = ego.lane_width
        half_ego = 0.5 * self.limits.length_m
        lead: Other | None = None
        for o in others:
            if math.floor(o.d / w + 0.5) != 1 or o.s + 0.5 * o.length <= half_ego:
                continue  # not in the lane to the left, or its front is not ahead
            if o.v_long >= ego.v_long:
                continue  # not being passed
            if lead is None or o.s < lead.s:
                lead = o
        if lead is None:
            return None
        b = self.b_min_ego
        gap = bumper_gap(lead, self.limits) if lead.s > 0.0 else -1.0
        if gap <= 0.0:
            a = -b if ego.v_long > lead.v_long - cfg.keep_right_drop_back_mps else math.inf
        else:
            a = max(
                rss.acceleration_bound(
                    gap, ego.v_long, lead.v_long, self.rho_s, self._a_cap(ego), b, b
                ),
                -b,
            )
        a = max(a, (v_free - ego.v_long) / self.rho_s)  # never below the free speed
        return None if a >= self._a_cap(ego) else self.command_for_accel(a, ego)

    def command_for_accel(self, accel_mps2: float, ego: EgoState) -> float:
        """The acceleration command that keeps the ego's acceleration <= ``accel_mps2``:
        a brake command of at least that deceleration (clipped to -1), or a throttle fraction
        of the full-throttle bound at this speed."""
        if accel_mps2 < 0.0:
            return -self.limits.brake_command(-accel_mps2)
        cap = self._a_cap(ego)
        return 1.0 if cap <= 0.0 else min(1.0, accel_mps2 / cap)

    # -- lateral ------------------------------------------------------------------------------

    def _hold_command(self, ego: EgoState, *, left: bool) -> float:
        """Tracker command (eq 20) that does not move towards a vehicle on the left (``left``)
        or right: towards the lane centre if the ego is off-centre on that side, else holding
        the current lateral position."""
        err = max(ego.offset, 0.0) if left else min(ego.offset, 0.0)
        return clip_unit(tracking_steering(ego.heading_error, err, self.tracking))

    def lane_change_steering(self, ego: EgoState, lat_speed_mps: float | None = None) -> float:
        """Steering of a lane change (or its abort): eq 20 towards the target lane's centre
        with the lateral error clipped to ``e_max = v_lat eta_1 e_scale / (eta_2 v)``, the error
        at which eq 20's steady heading, ``eta_2 e / (eta_1 e_scale)``, moves the car across
        at ``lane_change_lat_speed_mps`` (or ``lat_speed_mps``): a gentle change at any speed,
        not a full-lock swerve."""
        return self._steer_to_offset(ego, self._target_rel * ego.lane_width, lat_speed_mps)

    def _steer_to_offset(
        self, ego: EgoState, target_m: float, lat_speed_mps: float | None = None
    ) -> float:
        """Eq 20 towards the lateral position ``target_m`` [m, ego-lane frame], crossing at
        about ``lat_speed_mps`` (default ``lane_change_lat_speed_mps``)."""
        tr = self.tracking
        err = ego.offset - target_m
        if tr.eta_2 > 0.0:
            v_lat = self.cfg.lane_change_lat_speed_mps if lat_speed_mps is None else lat_speed_mps
            e_max = v_lat * tr.eta_1 * tr.e_scale_m / (tr.eta_2 * max(ego.v_long, 1.0))
            err = min(max(err, -e_max), e_max)
        return clip_unit(tracking_steering(ego.heading_error, err, tr))

    def intruder(self, ego: EgoState, others: Sequence[Other]) -> tuple[Other, float, float] | None:
        """Rule 9: the car closing in from the side soonest, its side (+1 left, -1 right) and
        the time until its lateral gap closes at its lateral speed [s]; None if there is none.

        A car beside the ego (lateral gap > 0) moving towards it at ``evade_closing_min_mps``
        or more, whose lateral gap closes within ``evade_horizon_s``, and which overlaps the
        ego along the lane at some time before that (both holding their speeds)."""
        cfg = self.cfg
        best: tuple[Other, float, float] | None = None
        for o in others:
            gap = lateral_gap(ego, o, self.limits)
            if gap <= 0.0:
                continue
            side = 1.0 if o.d >= ego.offset else -1.0
            closing = -side * o.v_lat
            if closing < cfg.evade_closing_min_mps:
                continue
            t_hit = gap / closing
            if t_hit > cfg.evade_horizon_s:
                continue
            half = 0.5 * (self.limits.length_m + o.length)
            s_end = o.s + (o.v_long - ego.v_long) * t_hit
            if min(o.s, s_end) >= half or max(o.s, s_end) <= -half:
                continue  # never alongside before contact: rule 1's (ahead) or its (behind)
            if best is None or t_hit < best[2]:
                best = (o, side, t_hit)
        return best

    def _evade_steering(
        self, ego: EgoState, others: Sequence[Other], edges: RoadEdges, side: float, steer: float
    ) -> float:
        """Rule 9 (a): the steering away from an intruder on ``side``: a lane change away where
        that lane exists and is safe (started here), else towards the far side of the own
        lane; never less far away than ``steer``."""
        away = -int(side)
        lanes = self._lanes
        in_junction = lanes is not None and lanes.in_junction
        # Never into a lane that does not continue along the route, as MOBIL never picks one
        # (found on on_ramp_merge seed 3, blend+shield: evading a car moving over from the left,
        # the ego changed into the acceleration lane and stood 15 s at its end waiting to merge).
        goes_on = lanes is None or lanes.continues(away)
        already_away = self._changing and self._target_rel == away
        if already_away or (
            not in_junction
            and goes_on
            and self.lane_exists(ego, edges, away)
            and self.lane_safe(ego, others, away)
        ):
            self._changing, self._crossed = True, self._crossed and already_away
            self._target_rel = away
            target = away * ego.lane_width  # the centre of the lane away from it
        else:
            self._end_lane_change()
            room = max(0.0, 0.5 * ego.lane_width - 0.5 * self.limits.width_m - 0.2)
            target = away * room  # the far side of its own lane
        cmd = self._steer_to_offset(ego, target, self.cfg.evade_lat_speed_mps)
        return min(steer, cmd) if side > 0 else max(steer, cmd)

    def _evade_accel(self, ego: EgoState, o: Other, t_hit: float) -> float | None:
        """Rule 9 (b): the acceleration command bound that drops the ego back behind the
        intruder ``o`` where that clears the overlap along the lane sooner than passing it
        (None: pass, or already clear): braking at ``b_min`` if that clears it before the
        lateral contact ``t_hit`` from now, else at full brake."""
        clear = 0.5 * (self.limits.length_m + o.length) + self.cfg.evade_long_margin_m
        if abs(o.s) >= clear:
            return None
        dv = o.v_long - ego.v_long
        b_max = self.limits.max_decel_mps2

        def reach(target: float, accel: float) -> float:
            # smallest t >= 0 with o.s + dv t + accel t^2 / 2 = target (inf: never)
            a2, b1, c0 = 0.5 * accel, dv, o.s - target
            if abs(a2) < 1e-12:
                t = -c0 / b1 if abs(b1) > 1e-12 else math.inf
                return t if t >= 0.0 else math.inf
            disc = b1 * b1 - 4.0 * a2 * c0
            if disc < 0.0:
                return math.inf
            roots = [(-b1 - math.sqrt(disc)) / (2 * a2), (-b1 + math.sqrt(disc)) / (2 * a2)]
            ok = [t for t in roots if t >= 0.0]
            return min(ok) if ok else math.inf

        t_pass = reach(-clear, -self._a_cap(ego))
        t_back_max = reach(clear, b_max)
        if t_pass < t_back_max:
            return None
        b = self.b_min_ego if reach(clear, self.b_min_ego) <= t_hit else b_max
        return self.command_for_accel(-b, ego)

    def grip_steer_cap(self, speed: float) -> float:
        """Rule 8: the largest steering command in [0, 1] that, held, settles at the lateral
        acceleration ``grip_lat_accel_fraction`` of the cornering limit (the steady state of
        :meth:`_wheel_angle_for`, the linear single-track model with the understeer gradient);
        1 at speeds where full lock stays inside it. What :meth:`grip_steer_bounds` allows once
        the car is at the limit; at the default fraction 1.25 the env's car, its tyres
        saturating, reaches 93-95 % of its cornering limit there."""
        if speed <= 0.0:
            return 1.0
        a_y = self.cfg.grip_lat_accel_fraction * self.limits.lateral_accel_max_mps2
        delta = self._wheel_angle_for(speed, a_y)
        return min(1.0, max(delta, 0.0) / self.limits.max_wheel_angle_rad)

    def _wheel_angle_for(self, speed: float, a_lat: float) -> float:
        """Steady-state wheel angle [rad] for lateral acceleration ``a_lat`` (signed) at
        ``speed`` (:func:`wheel_angle_for`)."""
        return wheel_angle_for(speed, a_lat, self.limits)

    def _steady_lat_accel(self, speed: float, steer: float) -> float:
        """Steady-state lateral acceleration [m/s^2] of steering command ``steer`` at ``speed``
        (:func:`steady_lat_accel`, the inverse of :meth:`_wheel_angle_for`; signed)."""
        return steady_lat_accel(
            speed, clip_unit(steer) * self.limits.max_wheel_angle_rad, self.limits
        )

    def _lat_accel_after(self, speed: float, steer: float, a_now: float) -> float:
        """Rule 8's model: the lateral acceleration one response time after commanding
        ``steer``, from ``a_now``: first order towards the steady state with the yaw lag."""
        e = math.exp(-self.rho_s / self.cfg.yaw_lag_s)
        return self._steady_lat_accel(speed, steer) * (1.0 - e) + a_now * e

    def grip_steer_bounds(self, speed: float, a_now: float = 0.0) -> tuple[float, float]:
        """Rule 8: (lo, hi) steering commands whose lateral acceleration one response time on
        stays within ``grip_lat_accel_fraction`` of the cornering limit, with the car's lateral
        acceleration approaching each command's steady state :meth:`_steady_lat_accel` at the
        yaw lag from ``a_now`` (the shield's own estimate of it, from the commands it gave).

        Held, a command settles at :meth:`grip_steer_cap`; a short one may ask for more, as
        long as the car does not get there before the next decision (as stability control
        acts on the car's state, not on the steering wheel): a bang-bang learner's steering
        flipping every step is left alone, full lock held at 22 m/s is not."""
        g = self.cfg.grip_lat_accel_fraction * self.limits.lateral_accel_max_mps2
        e = math.exp(-self.rho_s / self.cfg.yaw_lag_s)
        a_hi = (g - a_now * e) / (1.0 - e)
        a_lo = (-g - a_now * e) / (1.0 - e)
        lock = self.limits.max_wheel_angle_rad
        hi = clip_unit(self._wheel_angle_for(speed, a_hi) / lock)
        lo = clip_unit(self._wheel_angle_for(speed, a_lo) / lock)
        return lo, hi

    def lane_acceptable(
        self, ego: EgoState, others: Sequence[Other], edges: RoadEdges, side: int
    ) -> bool:
        """Whether the ego may move into the lane on ``side`` (+1 left, -1 right) of its own:
        it continues along the route (``laneChoice``), RSS holds there (:meth:`lane_safe`) and
        MOBIL's incentive is at least ``-a_threshold`` (the move makes nobody's situation worse
        by more than the changing threshold; on an empty road it is 0). No lane there: the road
        edge rule applies, except where the rangefinders see road beyond the line that is no
        lane of the ego's (``laneChoice``: the opposite carriageway, a bus lane): that line is
        not crossed."""
        if not self.lane_exists(ego, edges, side):
            return not self._phantom_lane(ego, edges, side)
        if self._lanes is not None and not self._lanes.continues(side):
            return False
        if not self.lane_safe(ego, others, side):
            return False
        return self._mobil(ego, others, side).incentive >= -self.cfg.a_threshold_mps2

    def _lane_line_limits(
        self, ego: EgoState, others: Sequence[Other], edges: RoadEdges
    ) -> tuple[float, float]:
        """Lateral room [m from the ego's centre] to the lane lines the inner controller may
        not cross (rule 2b): the line to a lane that is not acceptable
        (:meth:`lane_acceptable`); inf where it may. During a shield lane change the line
        towards the target is free."""
        limits = [math.inf, math.inf]
        for i, side in enumerate((1, -1)):
            if self._changing and self._target_rel * side > 0:
                continue
            if not self.lane_acceptable(ego, others, edges, side):
                limits[i] = 0.5 * ego.lane_width - side * ego.offset - self.cfg.lane_line_margin_m
        return limits[0], limits[1]

    # -- lane changes -------------------------------------------------------------------------

    def lane_exists(self, ego: EgoState, edges: RoadEdges, side: int) -> bool:
        """A lane of ``laneWidth`` lies beside the ego's lane on ``side`` (+1 left, -1 right):
        the rangefinders see the room for it and, where the observation has the
        ``laneChoice`` key, the ego's edge has a lane there (never inside a junction)."""
        if self._lanes is not None and not self._lanes.exists(side):
            return False
        return self._room_for_lane(ego, edges, side)

    def _phantom_lane(self, ego: EgoState, edges: RoadEdges, side: int) -> bool:
        """The rangefinders see room for a lane on ``side`` that ``laneChoice`` says is none of
        the ego's edge's lanes (outside junctions, whose lane lines are no rule)."""
        lanes = self._lanes
        if lanes is None or lanes.in_junction or lanes.exists(side):
            return False
        return self._room_for_lane(ego, edges, side)

    def _room_for_lane(
        self, ego: EgoState, edges: RoadEdges, side: int, *, car_only: bool = False
    ) -> bool:
        """The rangefinders see room for a lane of ``laneWidth`` beside the ego's on ``side``
        (``car_only``: room for the car and the edge margins, where the map says a lane is
        there)."""
        if not edges.measured:
            return False
        room = edges.left if side > 0 else edges.right
        beyond = room - (0.5 * ego.lane_width - side * ego.offset)
        need = self.limits.width_m + 2 * self.cfg.road_edge_margin_m
        return beyond >= (need if car_only else max(0.9 * ego.lane_width, need))

    def _lane_cars(
        self, ego: EgoState, others: Sequence[Other], k: int
    ) -> tuple[Other | None, Other | None, bool]:
        """(leader, follower, overlap) in lane ``k`` relative to the ego's: overlap if a car
        there overlaps the ego along the lane."""
        w = ego.lane_width
        leader: Other | None = None
        follower: Other | None = None
        overlap = False
        for o in others:
            if round(o.d / w) != k:
                continue
            if bumper_gap(o, self.limits) < 0.0:
                overlap = True
            elif o.s > 0.0 and (leader is None or o.s < leader.s):
                leader = o
            elif o.s <= 0.0 and (follower is None or o.s > follower.s):
                follower = o
        return leader, follower, overlap

    def lane_safe(self, ego: EgoState, others: Sequence[Other], k: int) -> bool:
        """RSS holds in lane ``k`` for the new leader (the ego's safe distance) and the new
        follower (its safe distance), and nobody there overlaps the ego along the lane; with
        ``far_lane_check``, nobody in the lane beyond it either (:meth:`far_lane_alongside`)."""
        leader, follower, overlap = self._lane_cars(ego, others, k)
        if overlap or (self.cfg.far_lane_check and self.far_lane_alongside(ego, others, k)):
            return False
        if leader is not None and bumper_gap(leader, self.limits) < self.ego_safe_distance(
            ego, leader
        ):
            return False
        return not (
            follower is not None
            and bumper_gap(follower, self.limits) < self.follower_safe_distance(ego, follower)
        )

    def far_lane_alongside(self, ego: EgoState, others: Sequence[Other], k: int) -> bool:
        """A car in the lane beyond lane ``k`` (on the same side, ``k != 0``) whose bumper gap
        to the ego along the lane is under ``far_lane_margin_m``: it could move into lane ``k``
        as the ego does. Found on the on-ramp: the layer's change to the right lane as a ramp
        car, one lane beyond, merged into it in one step (README *Findings*)."""
        if k == 0:
            return False
        beyond = k + (1 if k > 0 else -1)
        w = ego.lane_width
        return any(
            round(o.d / w) == beyond and bumper_gap(o, self.limits) < self.cfg.far_lane_margin_m
            for o in others
        )

    def _mobil(self, ego: EgoState, others: Sequence[Other], side: int) -> MobilResult:
        """MOBIL's evaluation of a change to the lane on ``side``."""
        own_leader, own_follower, _ = self._lane_cars(ego, others, 0)
        leader, follower, _ = self._lane_cars(ego, others, side)
        me: Car = (0.0, ego.v_long, self.limits.length_m)

        def car(o: Other | None) -> Car | None:
            return None if o is None else (o.s, o.v_long, o.length)

        return mobil(
            me,
            car(own_leader),
            car(own_follower),
            car(leader),
            car(follower),
            v0=ego.speed_limit,
            params=self.cfg.idm,
            politeness=self.cfg.politeness,
            a_threshold=self.cfg.a_threshold_mps2,
            b_safe=self.cfg.b_safe_mps2,
            bias=self.cfg.right_bias_mps2 if side < 0 else 0.0,
        )

    def mobil_choice(self, ego: EgoState, others: Sequence[Other], edges: RoadEdges) -> int:
        """The lane MOBIL picks: +1 left, -1 right, 0 stay (left wins a tie).

        With the ``laneChoice`` key, a lane that does not continue along the route is never
        picked, and from a lane that does not continue a change to one that does is taken
        whenever it is safe (RSS and MOBIL's safety criterion), whatever the incentive (SUMO's
        strategic lane change)."""
        lanes = self._lanes
        best, best_incentive = 0, -math.inf
        for side in (1, -1):
            # Out of a lane that does not continue, into one the map says is there and does:
            # room for the car is enough (found on the town: waiting at a lane's end before a
            # junction, the rangefinders' edge, bent by the corner ahead, left 2.84 m of the
            # 2.88 a lane needs, and the ego waited for ever).
            must = (
                lanes is not None
                and not lanes.in_junction
                and not lanes.continues(0)
                and lanes.exists(side)
                and lanes.continues(side)
            )
            exists = (
                self._room_for_lane(ego, edges, side, car_only=True)
                if must
                else self.lane_exists(ego, edges, side)
            )
            wanted = exists and (lanes is None or lanes.continues(side))
            memory = self.cfg.incentive_memory_s > 0.0
            res = self._mobil(ego, others, side) if wanted and memory else None
            if memory:
                # the average follows every step the lane could be wanted, safe or not
                self._remember_incentive(res.incentive if res else None, side)
            if not wanted or not self.lane_safe(ego, others, side):
                continue
            if res is None:
                res = self._mobil(ego, others, side)
            strategic = lanes is not None and not lanes.continues(0) and res.safe
            incentive = math.inf if strategic else res.incentive
            change = res.change
            if memory and not strategic:
                incentive = self._incentive_avg[side]
                change = res.safe and incentive > self.cfg.a_threshold_mps2
            if (change or strategic) and incentive > best_incentive:
                best, best_incentive = side, incentive
        return best

    def _remember_incentive(self, incentive: float | None, side: int) -> None:
        """``incentive_memory_s``: fold this step's MOBIL incentive for ``side`` (clipped to
        +-the IDM decel, so that one step behind a braking car cannot dominate) into its
        exponential moving average; None (no lane there to want) forgets it."""
        if incentive is None:
            self._incentive_avg[side] = 0.0
            return
        cap = self.cfg.idm.decel_mps2
        clipped = min(max(incentive, -cap), cap)
        weight = min(1.0, self.step_length_s / self.cfg.incentive_memory_s)
        self._incentive_avg[side] += weight * (clipped - self._incentive_avg[side])

    def _update_lane_change(self, ego: EgoState, others: Sequence[Other], edges: RoadEdges) -> None:
        w = ego.lane_width
        if self._lanes is not None and self._lanes.in_junction:
            self._end_lane_change()  # no lane changes inside junctions: the inner steers
            return
        if self._changing and self._prev_offset is not None:
            jump = ego.offset - self._prev_offset
            if jump < -0.5 * w:  # now in the lane to the left of the previous one
                self._target_rel -= 1
                self._crossed = True
            elif jump > 0.5 * w:
                self._target_rel += 1
                self._crossed = True
        if self._changing:
            inside = abs(ego.offset) + 0.5 * self.limits.width_m <= 0.5 * ego.lane_width
            if self._crossed and self._target_rel == 0:
                if abs(ego.offset) < self.cfg.lane_change_done_m:
                    # Settled in the target lane: the inner controller drives again (the
                    # lane-line rule keeps it from going back while the old lane is not
                    # acceptable).
                    self._end_lane_change()
                return
            if self._target_rel != 0 and not self.lane_safe(ego, others, self._target_rel):
                self._target_rel = 0  # abort: back to the old lane's centre
            if self._target_rel == 0 and (abs(ego.offset) < self.cfg.lane_change_done_m or inside):
                self._end_lane_change()  # abort done: the footprint is back inside the old lane
            elif self._target_rel == 0 and ego.v_long < _STANDING_MPS:
                # A standing car cannot steer back (found on the town: stopped at the end of a
                # lane that runs out after an abort, it waited for ever); decide afresh, the
                # strategic change out of the lane included, once it is safe.
                self._end_lane_change()
            return
        if not self.cfg.lane_changes:
            return
        side = self.mobil_choice(ego, others, edges)
        if side != 0:
            self._changing = True
            self._crossed = False
            self._target_rel = side
            self._incentive_avg = {1: 0.0, -1: 0.0}  # the next change is wanted afresh


__all__ = [
    "BRAKE_COMMANDS",
    "COL_D",
    "COL_DECEL",
    "COL_LENGTH",
    "COL_PRESENT",
    "COL_S_GAP",
    "COL_V_LAT",
    "COL_V_LONG",
    "COL_WIDTH",
    "DRIVE_SPEEDS_MPS",
    "FLAG_NAMES",
    "NEIGHBOURS_KEY",
    "NEIGHBOURS_SHAPE",
    "NEIGHBOUR_COLUMNS",
    "NEIGHBOUR_RANGE_M",
    "N_NEIGHBOURS",
    "EgoLimits",
    "EgoState",
    "Other",
    "RoadEdges",
    "Shield",
    "ShieldConfig",
    "VehicleLike",
    "bumper_gap",
    "edge_steering_bounds",
    "ego_state",
    "lateral_gap",
    "lateral_unsafe",
    "neighbours_array",
    "parse_neighbours",
    "predicted_lateral_extremes",
    "road_edges",
    "steady_lat_accel",
    "wheel_angle_for",
]
