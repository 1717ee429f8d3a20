"""Ego vehicle dynamics: a single-track (bicycle) model with tyres, drivetrain and brakes.

Our own Python model drives the ego car; `sim.py` pushes the resulting pose into SUMO.

Frames and reference point
--------------------------
* World frame: x east, y north, heading ``psi`` counter-clockwise from +x [rad].
* Body frame: x forward, y left; yaw rate ``r`` counter-clockwise positive [rad/s].
* The reference point (``x``, ``y``) is the geometric centre of the car's footprint, and the
  centre of gravity (CG) is placed there: the front axle sits ``lf`` ahead of it, the rear axle
  ``lr`` behind it (front overhang ``length/2 - lf``, rear overhang ``length/2 - lr``).

Model
-----
* Lateral: single-track model. Each axle's lateral force demand saturates smoothly at its grip,
  ``Fy = -cap * tanh(C * alpha / cap)`` (initial slope = cornering stiffness ``C``). The front
  axle's lateral grip is ``front_lateral_grip * mu * N_f`` (friction ellipse); below 1 it stands
  in for what lateral load transfer costs the front tyres of a real car, and makes the car
  understeer at the limit. A car too fast for its steering therefore slides wide instead of
  following the kinematic radius: steady lateral acceleration tops out at
  `lateral_accel_limit` and never exceeds ``mu g``.
* Combined slip: longitudinal and lateral demands on an axle that leave its friction
  circle/ellipse are scaled back together, keeping their direction.
* Axle normal loads include longitudinal load transfer (``cg_height``); no lateral transfer.
* Low speed: below ``kinematic_speed`` the lateral state (vy, r) is that of a kinematic bicycle;
  up to ``dynamic_speed`` the dynamic update is blended linearly with it (by total speed). This
  keeps standstill well defined (no slip angles of 0/0).
* Drive: rear wheels. Engine torque = throttle * curve(rpm), zero at or above the redline (rev
  limiter), through gear, final drive and efficiency to a force at the rear tyres. While they
  grip, part of it spins up the rotating parts (engine + rear wheels, reflected inertia). Once
  the drive demand leaves the rear friction circle the rear wheels spin: ``rear_spin`` (wheel
  speed above rolling speed) integrates the excess torque, the sliding tyres transmit their full
  grip (split with the lateral demand), and the spin decays once the demand drops. Automatic
  gearbox shifting on road-speed (output shaft) rpm with hysteresis, with a kickdown
  (``kickdown_rpm``, 6000 rpm by default; 0 turns it off): at full throttle it shifts down, a
  gear per substep, while the lower gear's rpm stays under ``kickdown_rpm``. No engine
  braking: zero throttle coasts.
* Brakes: force proportional to the (negative) command up to ``max_brake_force``, split
  front/rear, capped by each axle's friction; wheel speeds follow the road (no locking).
* Resistances: aero drag ``0.5 rho CdA V^2`` opposing the velocity, rolling resistance
  ``c_rr m g``. Brakes and rolling resistance act as Coulomb friction: they bring the car to rest
  and hold it there, never push it backwards. No reverse driving: below ``dynamic_speed`` the
  forward velocity is floored at 0. (A spun car sliding backwards faster than that keeps
  its physics only approximately: slip angles are taken on |vx|.)
* Integration: explicit Euler for the velocities, trapezoidal rule for the pose, with a fixed
  substep (``VehicleParams.substep``).

Hot path (`VehicleModel.step`) uses plain floats and `math` only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from drl_safety.config import Config, param

__all__ = [
    "VehicleModel",
    "VehicleParams",
    "VehicleState",
    "lateral_accel_limit",
    "understeer_gradient",
]

_RPM_PER_RAD_S = 30.0 / math.pi  # [rpm per rad/s]
_TORQUE_TABLE_STEP = 10.0  # [rpm] resolution of the resampled torque curve
_MAX_SUBSTEP = 0.05  # [s] explicit integration of the tyre dynamics is unstable above this
_DT_REL_TOL = 1e-9  # relative tolerance of "dt is a multiple of the substep"
_DEFAULT_TORQUE_CURVE: tuple[tuple[float, float], ...] = (
    (800.0, 150.0),
    (1500.0, 185.0),
    (2500.0, 225.0),
    (3500.0, 245.0),
    (4500.0, 250.0),
    (5500.0, 240.0),
    (6500.0, 215.0),
    (7000.0, 195.0),
)


def _wrap_angle(a: float) -> float:
    """Wrap an angle [rad] to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _pos(
    default: float, unit: str, help: str, *, le: float | None = None, lt: float | None = None
) -> Any:
    """A physical parameter that must be > 0 (and ``le``/``lt`` where given)."""
    return param(default, gt=0.0, le=le, lt=lt, unit=unit, help=help)


@dataclass(frozen=True)
class VehicleParams(Config):
    """Physical parameters of the ego car (defaults: a rear-driven ~1.4 t passenger car).

    Validated on construction; a bad value raises `ConfigError("VehicleParams", field, value,
    reason)`.
    """

    mass: float = _pos(1400.0, "kg", "vehicle mass")
    yaw_inertia: float = _pos(2500.0, "kg m^2", "about the vertical axis through the CG")
    lf: float = _pos(1.2, "m", "CG (= footprint centre) to front axle; < length/2")
    lr: float = _pos(1.5, "m", "CG (= footprint centre) to rear axle; < length/2")
    length: float = _pos(4.6, "m", "footprint length")
    width: float = _pos(1.8, "m", "footprint width")
    track_width: float = _pos(1.55, "m", "lateral distance between left and right wheels")
    cg_height: float = _pos(0.5, "m", "CG height above the road (longitudinal load transfer)")
    mu: float = _pos(1.0, "", "tyre-road friction coefficient")
    front_lateral_grip: float = _pos(
        0.8, "", "front lateral friction / mu (friction ellipse)", le=1.0
    )
    cornering_stiffness_front: float = _pos(90_000.0, "N/rad", "front axle (both tyres)")
    cornering_stiffness_rear: float = _pos(100_000.0, "N/rad", "rear axle (both tyres)")
    wheel_radius: float = _pos(0.31, "m", "rolling radius")
    wheel_inertia: float = _pos(1.2, "kg m^2", "per wheel, about its axle")
    max_wheel_angle: float = _pos(
        0.366519, "rad", "front wheel angle at steering command +-1 (TORCS)", lt=0.5 * math.pi
    )
    max_steer_rate: float = param(
        math.inf, gt=0.0, allow_inf=True, unit="rad/s", help="wheel angle rate limit (inf: none)"
    )
    torque_curve: tuple[tuple[float, float], ...] = param(
        _DEFAULT_TORQUE_CURVE,
        ge=0.0,
        help="(rpm, N m) points, rpm strictly increasing, covering idle_rpm .. redline_rpm",
    )
    idle_rpm: float = _pos(800.0, "rpm", "engine speed floor (clutch/converter slips below)")
    redline_rpm: float = _pos(7000.0, "rpm", "rev limiter: no torque at or above")
    engine_inertia: float = _pos(0.2, "kg m^2", "crankshaft + flywheel")
    gear_ratios: tuple[float, ...] = param(
        (3.5, 2.1, 1.4, 1.0, 0.8), gt=0.0, help="forward gears 1..n, strictly decreasing"
    )
    final_drive: float = _pos(3.7, "", "differential ratio")
    drivetrain_efficiency: float = _pos(0.9, "", "engine-to-wheel torque efficiency", le=1.0)
    upshift_rpm: float = _pos(6500.0, "rpm", "road-speed engine rpm above which to shift up")
    downshift_rpm: float = _pos(2000.0, "rpm", "road-speed engine rpm below which to shift down")
    kickdown_rpm: float = param(
        6000.0,
        ge=0.0,
        unit="rpm",
        help="kickdown: at a throttle of kickdown_throttle or more, shift down while the next "
        "lower gear's road-speed rpm stays below this (between downshift_rpm and upshift_rpm); "
        "0: none (shifts by road-speed rpm alone, as TORCS's simple gearbox; the default until "
        "2026-12-22)",
    )
    kickdown_throttle: float = param(
        0.9, gt=0.0, le=1.0, help="throttle command from which the kickdown acts"
    )
    max_brake_force: float = _pos(
        13_500.0, "N", "total brake force at command -1 (before friction)"
    )
    brake_front_fraction: float = param(
        0.8, ge=0.0, le=1.0, help="share of the brake force on the front axle"
    )
    air_density: float = _pos(1.225, "kg/m^3", "air density")
    drag_area: float = param(
        0.7, ge=0.0, unit="m^2", help="drag coefficient times frontal area (CdA)"
    )
    rolling_resistance: float = param(0.012, ge=0.0, help="rolling resistance coefficient c_rr")
    gravity: float = _pos(9.81, "m/s^2", "gravitational acceleration")
    kinematic_speed: float = _pos(3.0, "m/s", "purely kinematic lateral model below this speed")
    dynamic_speed: float = _pos(6.0, "m/s", "purely dynamic lateral model above this speed")
    substep: float = _pos(
        0.02,
        "s",
        "integration step; a control step must be a multiple of it (stability)",
        le=_MAX_SUBSTEP,
    )

    @property
    def wheelbase(self) -> float:
        """Distance between the axles [m]."""
        return self.lf + self.lr

    def check(self) -> None:
        """Raise `ConfigError` naming the first field whose value makes no physical sense
        together with the others (each field's own bounds are checked before)."""
        half = 0.5 * self.length
        for name in ("lf", "lr"):
            if getattr(self, name) >= half:
                raise self.fail(name, f"axle must lie inside the footprint (< length/2 = {half})")
        if self.track_width > self.width:
            raise self.fail("track_width", f"must be <= width = {self.width}")
        if self.kinematic_speed >= self.dynamic_speed:
            raise self.fail("kinematic_speed", f"must be < dynamic_speed = {self.dynamic_speed}")
        self._check_drivetrain()

    def _check_drivetrain(self) -> None:
        """Check gears, shift thresholds and the torque curve."""
        ratios = self.gear_ratios
        for i in range(1, len(ratios)):
            if ratios[i] >= ratios[i - 1]:
                raise self.fail(
                    f"gear_ratios[{i}]", "gear ratios must strictly decrease", ratios[i]
                )
        if not self.idle_rpm < self.downshift_rpm < self.upshift_rpm < self.redline_rpm:
            raise self.fail(
                "downshift_rpm", "need idle_rpm < downshift_rpm < upshift_rpm < redline_rpm"
            )
        if self.kickdown_rpm and not self.downshift_rpm < self.kickdown_rpm < self.upshift_rpm:
            raise self.fail(
                "kickdown_rpm",
                f"must be 0 (none) or between downshift_rpm = {self.downshift_rpm} and "
                f"upshift_rpm = {self.upshift_rpm} (else the gearbox hunts)",
            )
        steps = [ratios[i + 1] / ratios[i] for i in range(len(ratios) - 1)]
        if steps and self.downshift_rpm >= self.upshift_rpm * min(steps):
            raise self.fail(
                "downshift_rpm",
                f"must be < upshift_rpm * smallest ratio step = "
                f"{self.upshift_rpm * min(steps):.1f} (else the gearbox hunts)",
            )
        curve = self.torque_curve
        if len(curve) < 2:
            raise self.fail("torque_curve", "needs at least two (rpm, N m) points")
        for i in range(1, len(curve)):
            if curve[i][0] <= curve[i - 1][0]:
                raise self.fail(f"torque_curve[{i}]", "rpm must strictly increase", curve[i])
        if curve[0][0] > self.idle_rpm or curve[-1][0] < self.redline_rpm:
            raise self.fail("torque_curve", "must cover idle_rpm .. redline_rpm")


def lateral_accel_limit(params: VehicleParams) -> float:
    """Steady-state cornering limit front_lateral_grip * mu * g [m/s^2] (front-axle limited).

    Transiently the lateral acceleration can exceed it, but never mu * g.
    """
    return params.front_lateral_grip * params.mu * params.gravity


def understeer_gradient(params: VehicleParams) -> float:
    """Linear-range understeer gradient K [rad/(m/s^2)]: delta = L/R + K * a_y at steady state."""
    p = params
    return (
        p.mass
        / p.wheelbase
        * (p.lr / p.cornering_stiffness_front - p.lf / p.cornering_stiffness_rear)
    )


@dataclass(slots=True)
class VehicleState:
    """Dynamic state of the ego car (mutated in place by `VehicleModel.step`)."""

    x: float  # [m] world x of the footprint centre (= CG)
    y: float  # [m] world y of the footprint centre (= CG)
    psi: float  # [rad] heading, CCW from +x, wrapped to [-pi, pi)
    vx: float  # [m/s] body-frame velocity, forward
    vy: float  # [m/s] body-frame velocity, to the left
    r: float  # [rad/s] yaw rate, CCW positive
    delta: float  # [rad] front wheel angle, positive = left
    wheel_speeds: tuple[float, float, float, float]  # [rad/s] FL, FR, RL, RR
    rpm: float  # [1/min] engine speed
    gear: int  # forward gear 1..n
    ax: float = 0.0  # [m/s^2] body-frame CG acceleration, forward (mean over the last step)
    ay: float = 0.0  # [m/s^2] body-frame CG acceleration, to the left (mean over the last step)
    rear_spin: float = 0.0  # [rad/s] rear wheel speed in excess of rolling speed (wheel spin)

    @property
    def speed(self) -> float:
        """Magnitude of the CG velocity [m/s]."""
        return math.hypot(self.vx, self.vy)

    def copy(self) -> VehicleState:
        """Return an independent copy."""
        return VehicleState(
            self.x,
            self.y,
            self.psi,
            self.vx,
            self.vy,
            self.r,
            self.delta,
            self.wheel_speeds,
            self.rpm,
            self.gear,
            self.ax,
            self.ay,
            self.rear_spin,
        )


class VehicleModel:
    """Integrates `VehicleState` under steering/acceleration commands (see module docstring)."""

    __slots__ = (
        "_blend_inv",
        "_brake_front",
        "_brake_rear",
        "_cd_half",
        "_cf",
        "_cr",
        "_down",
        "_f_rr",
        "_front_lat",
        "_gear_consts",
        "_h",
        "_half_track",
        "_idle",
        "_inv_iz",
        "_inv_l",
        "_inv_m",
        "_inv_r",
        "_kick",
        "_kick_throttle",
        "_kin_vy",
        "_last_dt",
        "_last_n",
        "_lf",
        "_lr",
        "_max_angle",
        "_max_dd",
        "_mu",
        "_nf_static",
        "_redline",
        "_slope",
        "_table",
        "_top",
        "_transfer",
        "_up",
        "_v_dyn",
        "_v_kin",
        "_weight",
        "params",
    )

    def __init__(self, params: VehicleParams | None = None) -> None:
        p = VehicleParams() if params is None else params
        self.params = p
        wheelbase = p.wheelbase
        self._h = p.substep  # [s]
        self._inv_m = 1.0 / p.mass  # [1/kg]
        self._inv_iz = 1.0 / p.yaw_inertia  # [1/(kg m^2)]
        self._inv_l = 1.0 / wheelbase  # [1/m]
        self._inv_r = 1.0 / p.wheel_radius  # [1/m]
        self._kin_vy = p.lr / wheelbase  # [-] kinematic vy = vx * tan(delta) * lr / L
        self._lf = p.lf
        self._lr = p.lr
        self._half_track = 0.5 * p.track_width  # [m]
        self._mu = p.mu
        self._front_lat = p.front_lateral_grip
        self._cf = p.cornering_stiffness_front  # [N/rad]
        self._cr = p.cornering_stiffness_rear  # [N/rad]
        self._weight = p.mass * p.gravity  # [N]
        self._nf_static = self._weight * p.lr / wheelbase  # [N] static front axle load
        self._transfer = p.mass * p.cg_height / wheelbase  # [N per m/s^2] load transfer
        self._f_rr = p.rolling_resistance * self._weight  # [N]
        self._cd_half = 0.5 * p.air_density * p.drag_area  # [kg/m]
        self._brake_front = p.max_brake_force * p.brake_front_fraction  # [N]
        self._brake_rear = p.max_brake_force - self._brake_front  # [N]
        self._max_angle = p.max_wheel_angle  # [rad]
        self._max_dd = p.max_steer_rate * p.substep  # [rad] per substep (inf: no limit)
        self._v_kin = p.kinematic_speed  # [m/s]
        self._v_dyn = p.dynamic_speed  # [m/s]
        self._blend_inv = 1.0 / (p.dynamic_speed - p.kinematic_speed)  # [s/m]
        self._idle = p.idle_rpm
        self._redline = p.redline_rpm
        self._up = p.upshift_rpm
        self._down = p.downshift_rpm
        self._kick = p.kickdown_rpm  # 0.0: no kickdown
        self._kick_throttle = p.kickdown_throttle
        self._top = len(p.gear_ratios) - 1  # index of the top gear
        self._gear_consts = [self._gear_constants(g) for g in p.gear_ratios]
        self._table, self._slope = _resample_curve(p.torque_curve, p.redline_rpm)
        self._last_dt = math.nan
        self._last_n = 0

    def _gear_constants(self, ratio: float) -> tuple[float, float, float, float, float]:
        """Per-gear constants used in `step`.

        Returns (engine rpm per rear-wheel rad/s, tyre force per engine N m [1/m], share of the
        gripping drive force that reaches the road [-], spin gain [rad/s per N per substep],
        rear wheel speed at the redline [rad/s]).
        """
        p = self.params
        total = ratio * p.final_drive
        radius = p.wheel_radius
        inertia = p.engine_inertia * total * total + 2.0 * p.wheel_inertia  # [kg m^2] at wheels
        grip_share = p.mass / (p.mass + inertia / (radius * radius))
        return (
            total * _RPM_PER_RAD_S,
            total * p.drivetrain_efficiency / radius,
            grip_share,
            radius * p.substep / inertia,
            p.redline_rpm / (total * _RPM_PER_RAD_S),
        )

    def _substeps(self, dt: float) -> int:
        """Number of substeps in a control step `dt` [s]; ValueError if not a multiple."""
        n = round(dt / self._h) if math.isfinite(dt) else 0
        if n < 1 or abs(n * self._h - dt) > _DT_REL_TOL * dt:
            raise ValueError(
                f"dt = {dt!r} s must be a positive multiple of the substep {self._h} s"
            )
        return n

    def reset(
        self, x: float, y: float, psi: float, speed: float, gear: int | None = None
    ) -> VehicleState:
        """State driving straight along heading `psi` [rad] at `speed` [m/s] from (x, y) [m].

        The gear is `gear` (1-based) if given, else the highest one whose rpm at this speed is
        at least `downshift_rpm` (gear 1 below that); all wheels roll at speed / wheel_radius.
        """
        for name, value in (("x", x), ("y", y), ("psi", psi), ("speed", speed)):
            if not math.isfinite(value):
                raise ValueError(f"{name} = {value!r} must be finite")
        if speed < 0.0:
            raise ValueError(f"speed = {speed!r} m/s must be >= 0 (no reverse driving)")
        omega = speed * self._inv_r  # [rad/s]
        if gear is not None:
            if not 1 <= gear <= len(self._gear_consts):
                raise ValueError(f"gear = {gear!r} must be 1 .. {len(self._gear_consts)}")
        else:
            gear = 1
            for i, consts in enumerate(self._gear_consts):
                if omega * consts[0] >= self._down:
                    gear = i + 1
        rpm = min(max(omega * self._gear_consts[gear - 1][0], self._idle), self._redline)
        return VehicleState(
            float(x),
            float(y),
            _wrap_angle(float(psi)),
            float(speed),
            0.0,
            0.0,
            0.0,
            (omega, omega, omega, omega),
            rpm,
            gear,
        )

    def road_gear(self, gear: int, vx: float) -> int:
        """The gear the automatic gearbox is in at forward speed ``vx`` [m/s] coming from
        ``gear`` (1-based): the shift rule of `step` (road-speed rpm above ``upshift_rpm``: up,
        below ``downshift_rpm``: down), applied until it holds."""
        gi = min(max(int(gear), 1), self._top + 1) - 1
        omega = vx * self._inv_r if vx > 0.0 else 0.0
        for _ in range(self._top + 1):
            rpm = omega * self._gear_consts[gi][0]
            if rpm > self._up and gi < self._top:
                gi += 1
            elif rpm < self._down and gi > 0:
                gi -= 1
            else:
                break
        return gi + 1

    def full_throttle_accel(self, state: VehicleState, dt: float) -> float:
        """Mean forward acceleration [m/s^2] over ``dt`` [s] that full throttle, straight ahead,
        would give the car in ``state`` (its speed, gear and wheel spin; ``state`` untouched):
        what this car can accelerate, for comparing against a driver with another car."""
        probe = state.copy()
        probe.vy = probe.r = probe.delta = 0.0
        v0 = probe.vx
        self.step(probe, 0.0, 1.0, dt)
        return (probe.vx - v0) / dt

    def step(
        self, state: VehicleState, steer_cmd: float, accel_cmd: float, dt: float
    ) -> VehicleState:
        """Advance `state` by `dt` [s] IN PLACE and return it.

        `steer_cmd` in [-1, 1] (+1 = full left = +max_wheel_angle), `accel_cmd` in [-1, 1]
        (> 0 throttle fraction, < 0 brake fraction); values outside are clipped. Non-finite
        commands raise ValueError naming the command; `dt` must be a positive multiple of
        `params.substep` (relative tolerance 1e-9) or ValueError is raised.

        Hand-inlined hot path, the one function of the package over 80 lines on purpose: it
        runs 5 substeps per env step, and local floats with no calls between the tyre, drive
        and integration stages are what keep it cheap in CPython.
        """
        steer = float(steer_cmd)
        accel = float(accel_cmd)
        if not math.isfinite(steer):
            raise ValueError(f"steer_cmd must be finite, got {steer_cmd!r}")
        if not math.isfinite(accel):
            raise ValueError(f"accel_cmd must be finite, got {accel_cmd!r}")
        if dt != self._last_dt:
            self._last_n = self._substeps(dt)
            self._last_dt = dt
        steer = 1.0 if steer > 1.0 else (-1.0 if steer < -1.0 else steer)
        accel = 1.0 if accel > 1.0 else (-1.0 if accel < -1.0 else accel)
        if accel > 0.0:
            throttle, b_front, b_rear = accel, 0.0, 0.0  # [-], [N], [N]
        else:
            throttle, b_front, b_rear = 0.0, -accel * self._brake_front, -accel * self._brake_rear
        kick = self._kick if throttle >= self._kick_throttle else 0.0  # [rpm]; 0.0: none

        cos, sin, atan2, tanh, sqrt = math.cos, math.sin, math.atan2, math.tanh, math.sqrt
        h = self._h
        inv_h = 1.0 / h
        half_h = 0.5 * h
        inv_m, inv_iz, inv_l, inv_r = self._inv_m, self._inv_iz, self._inv_l, self._inv_r
        lf, lr, kin_vy, cf, cr = self._lf, self._lr, self._kin_vy, self._cf, self._cr
        mu, front_lat = self._mu, self._front_lat
        inv_front_lat2 = 1.0 / (front_lat * front_lat)
        weight, nf_static, transfer = self._weight, self._nf_static, self._transfer
        mu_weight = mu * weight
        f_rr, cd_half, max_dd = self._f_rr, self._cd_half, self._max_dd
        v_kin, v_dyn, blend_inv = self._v_kin, self._v_dyn, self._blend_inv
        idle, redline, up, down, top = self._idle, self._redline, self._up, self._down, self._top
        table, slope, gear_consts = self._table, self._slope, self._gear_consts
        inv_tab = 1.0 / _TORQUE_TABLE_STEP
        target = steer * self._max_angle  # [rad]

        x, y, psi, vx, vy, r = state.x, state.y, state.psi, state.vx, state.vy, state.r
        delta, spin, ax = state.delta, state.rear_spin, state.ax
        gi = state.gear - 1
        rpm_per_omega, drive_gain, grip_share, spin_gain, omega_cap = gear_consts[gi]
        inv_grip = 1.0 / grip_share
        cd, sd = cos(delta), sin(delta)
        td = sd / cd
        sum_ax = 0.0
        sum_ay = 0.0

        for _ in range(self._last_n):
            if delta != target:  # steering actuator, rate limited
                dd = target - delta
                if dd > max_dd:
                    delta += max_dd
                elif dd < -max_dd:
                    delta -= max_dd
                else:
                    delta = target
                cd, sd = cos(delta), sin(delta)
                td = sd / cd
            # Axle loads with longitudinal load transfer (from the previous substep's ax).
            nf = nf_static - transfer * ax
            nf = 0.0 if nf < 0.0 else (weight if nf > weight else nf)
            cap_f = mu * nf  # [N] front axle friction capacity
            cap_r = mu_weight - cap_f  # [N] rear axle friction capacity
            # Automatic gearbox: shift on road-speed rpm, so wheel spin does not shift up.
            omega_roll = vx * inv_r if vx > 0.0 else 0.0  # [rad/s] rear wheel rolling speed
            rpm_road = omega_roll * rpm_per_omega
            if (rpm_road > up and gi < top) or (rpm_road < down and gi > 0):
                gi += 1 if rpm_road > up else -1
                rpm_per_omega, drive_gain, grip_share, spin_gain, omega_cap = gear_consts[gi]
                inv_grip = 1.0 / grip_share
            elif kick and gi > 0 and omega_roll * gear_consts[gi - 1][0] < kick:
                gi -= 1  # kickdown: one gear per substep
                rpm_per_omega, drive_gain, grip_share, spin_gain, omega_cap = gear_consts[gi]
                inv_grip = 1.0 / grip_share
            f_drive = 0.0  # [N] engine force at the rear tyres' radius
            if throttle > 0.0:
                rpm = (omega_roll + spin) * rpm_per_omega
                if rpm < idle:
                    rpm = idle
                if rpm < redline:
                    u = rpm * inv_tab
                    i = int(u)
                    f_drive = throttle * (table[i] + (u - i) * slope[i]) * drive_gain
            speed = sqrt(vx * vx + vy * vy)
            if speed >= v_dyn:
                w = 1.0
            elif speed <= v_kin:
                w = 0.0
            else:
                w = (speed - v_kin) * blend_inv
            if w > 0.0:  # lateral tyre demands (wheel frames), each saturating at its axle's grip
                avx = vx if vx > 0.0 else -vx
                alpha_f = atan2(vy + lf * r, avx) - delta
                alpha_r = atan2(vy - lr * r, avx)
                cap_fy = front_lat * cap_f
                fyf = -cap_fy * tanh(cf * alpha_f / cap_fy) if cap_fy > 0.0 else 0.0
                fyr = -cap_r * tanh(cr * alpha_r / cap_r) if cap_r > 0.0 else 0.0
            else:
                fyf = fyr = 0.0
            # Front: brake and lateral force share the friction ellipse (scaled back together).
            bf = b_front
            d2 = bf * bf + fyf * fyf * inv_front_lat2
            if d2 > cap_f * cap_f:
                k = cap_f / sqrt(d2)
                bf *= k
                fyf *= k
            # Rear: grip (the rotating parts take their share of the drive force), or wheel
            # spin once the drive force leaves the friction circle: the sliding tyre then
            # transmits its full grip, split with the lateral demand.
            fx_drive = f_drive * grip_share  # [N]
            br = b_rear
            fxr = fx_drive + br  # [N] longitudinal demand magnitude (drive xor brake)
            d2 = fxr * fxr + fyr * fyr
            if spin > 0.0 or (fx_drive > 0.0 and d2 > cap_r * cap_r):
                den = cap_r * cap_r + fyr * fyr
                k = cap_r / sqrt(den) if den > 0.0 else 0.0
                fx_drive = cap_r * k
                fyr *= k
                spin += (f_drive - fx_drive * inv_grip - b_rear) * spin_gain
                if spin < 0.0:
                    spin = 0.0
                elif omega_roll + spin > omega_cap:
                    spin = omega_cap - omega_roll if omega_cap > omega_roll else 0.0
                br = 0.0
            elif d2 > cap_r * cap_r:
                k = cap_r / sqrt(d2)
                br *= k
                fyr *= k

            kv = cd_half * speed  # [kg/s] drag force per unit velocity
            resist = bf * cd + br + f_rr  # [N] Coulomb-like forces opposing vx
            a_free = (fx_drive - kv * vx) * inv_m  # [m/s^2] other longitudinal accelerations
            if w > 0.0:  # dynamic single-track model
                fy_front = fyf * cd - bf * sd  # [N] front axle force along body y
                fy = fy_front + fyr - kv * vy
                a_free += w * (vy * r - fyf * sd * inv_m)
                vy_dyn = vy + (fy * inv_m - vx * r) * h
                r_dyn = r + (lf * fy_front - lr * fyr) * inv_iz * h
            # Longitudinal: resistances stop the car but never reverse it.
            v_free = vx + a_free * h
            dv = resist * inv_m * h
            if v_free > dv:
                vx_new = v_free - dv
            elif v_free < -dv and w >= 1.0:
                vx_new = v_free + dv
            else:
                vx_new = 0.0
            if w >= 1.0:
                vy_new, r_new, ay = vy_dyn, r_dyn, fy * inv_m
            else:
                vy_k = vx_new * kin_vy * td  # kinematic bicycle lateral state
                r_k = vx_new * td * inv_l
                ay = vx_new * r_k
                if w > 0.0:
                    vy_new = vy_k + w * (vy_dyn - vy_k)
                    r_new = r_k + w * (r_dyn - r_k)
                    ay += w * (fy * inv_m - ay)
                else:
                    vy_new, r_new = vy_k, r_k
            ax = (vx_new - vx) * inv_h - vy * r
            # Trapezoidal position update along the mid-substep heading.
            psi_mid = psi + 0.25 * h * (r + r_new)
            c, s = cos(psi_mid), sin(psi_mid)
            u_x = vx + vx_new
            u_y = vy + vy_new
            x += (u_x * c - u_y * s) * half_h
            y += (u_x * s + u_y * c) * half_h
            psi += (r + r_new) * half_h
            vx, vy, r = vx_new, vy_new, r_new
            sum_ax += ax
            sum_ay += ay

        omega_roll = vx * inv_r if vx > 0.0 else 0.0
        rpm = (omega_roll + spin) * rpm_per_omega
        yaw_track = r * self._half_track  # [m/s] left/right wheel speed difference / 2
        front_roll = (vy + lf * r) * sd  # [m/s] lateral velocity seen along the steered wheels
        inv_n = 1.0 / self._last_n
        state.x, state.y, state.psi = x, y, (psi + math.pi) % (2.0 * math.pi) - math.pi
        state.vx, state.vy, state.r, state.delta = vx, vy, r, delta
        state.wheel_speeds = (
            ((vx - yaw_track) * cd + front_roll) * inv_r,
            ((vx + yaw_track) * cd + front_roll) * inv_r,
            (vx - yaw_track) * inv_r + spin,
            (vx + yaw_track) * inv_r + spin,
        )
        state.rpm = idle if rpm < idle else (redline if rpm > redline else rpm)
        state.gear = gi + 1
        state.ax = sum_ax * inv_n
        state.ay = sum_ay * inv_n
        state.rear_spin = spin
        return state


def _resample_curve(
    curve: tuple[tuple[float, float], ...], redline: float
) -> tuple[list[float], list[float]]:
    """Torque curve resampled every `_TORQUE_TABLE_STEP` rpm from 0 to past `redline`.

    Returns (torque [N m] at each grid rpm, torque increase to the next grid point [N m]);
    linear interpolation between curve points, held constant outside them.
    """
    n = int(redline / _TORQUE_TABLE_STEP) + 2
    rpms = [p[0] for p in curve]
    torques = [p[1] for p in curve]
    table: list[float] = []
    k = 0
    for j in range(n):
        rpm = j * _TORQUE_TABLE_STEP
        while k < len(rpms) - 2 and rpm > rpms[k + 1]:
            k += 1
        frac = (rpm - rpms[k]) / (rpms[k + 1] - rpms[k])
        table.append(torques[k] + min(max(frac, 0.0), 1.0) * (torques[k + 1] - torques[k]))
    slope = [table[j + 1] - table[j] for j in range(n - 1)] + [0.0]
    return table, slope
