"""Per-episode metrics from the env's per-step ``info`` dicts (used by evaluate and batch).

Feed :class:`EpisodeMetrics` the reset ``info`` with :meth:`~EpisodeMetrics.start`, then every
step's ``info`` (plus the observation the controller acted on and its ``last_commands``) with
:meth:`~EpisodeMetrics.update`; :meth:`~EpisodeMetrics.record` returns one flat record
(:data:`METRIC_FIELDS`). Only the info keys of docs/ARCHITECTURE.md are used.

Definitions:

- ``sim_time_s``: simulated time from reset to the last step [s].
- ``distance_m``: progress along the ego route at the last step [m] (info ``distance_m``).
- ``mean_speed_mps``: average of the per-step speed ``speed_mps`` [m/s] (a time average).
- ``collision`` / ``off_road``: 1 if any step reported it, else 0.
- ``termination``: the env's termination reason of the last step, else its truncation reason
  (e.g. ``"time_limit"``), else ``"max_steps"`` (the runner stopped the episode itself);
  ``"not_started"`` before any step.
- ``min_ttc_s`` / ``min_gap_m``: minimum over the steps (inf if never any opponent).
- ``mean_abs_lane_offset_m``: average of ``|lane_offset_m|`` [m].
- ``max_lat_accel_mps2``: maximum of ``|lat_accel_mps2|`` [m/s^2].
- ``max_decel_mps2``: maximum deceleration, i.e. of ``-long_accel_mps2``, at least 0 [m/s^2].
- ``apf_active_frac``: fraction of the steps at which the controller's repulsive field (eqs
  16-19) was active, as the controller reports it: ``commands["apf_active"]`` (the runner fills
  it from the controller's ``apf_active`` attribute, which the blends have) or an
  ``"<prefix>/apf_active"`` entry (a wrapped controller's report, e.g. ``"inner/apf_active"``
  under a shield). Over the steps that report it; NaN (an empty CSV cell) when no step does,
  i.e. for controllers without an APF (it no longer guesses from the opponent sectors).
- ``collision_kind``, ``collision_other``, ``ego_at_fault``: of the episode's first collision
  step (info ``collision``), the env's attribution (:mod:`drl_safety.env.attribution`, RSS
  responsibility): its kind (``ego_rear_ends``, ``rear_ended``, ``cut_in``, ``ego_cut_in``,
  ``side_swipe``, ``angle``, ``head_on``, ``unknown``), the other vehicle's vType id (info
  ``collision_other_type``) and 1/0 for the ego at fault; None (empty) without a collision.
- ``shield_active_frac``: fraction of the steps at which a safety layer changed the
  controller's command: ``commands["flags"][0]`` (the shield's ``intervened`` flag, first of
  ``drl_safety.controllers.shield.FLAG_NAMES``) or ``commands["intervened"]``. Over the steps
  that report it; NaN when no step does (no safety layer).
- ``max_jerk_mps3``: maximum of ``|d long_accel_mps2 / dt|`` between consecutive infos (the
  reset's included), ``dt`` from ``sim_time_s`` [m/s^3]; 0 before a second info.
- ``standstill_s``: time [s] (the steps' ``sim_time_s`` increments) at which the ego stood
  (``speed_mps`` < :data:`STANDSTILL_MPS` = 0.1 m/s after the step) while the lane ahead was
  free in the observation acted on: no ``neighbours`` row with ``present``, ``0 < s_gap <=
  free_ahead_m`` (default 30 m, centre to centre) and ``|d| < laneWidth / 2`` (the ego's lane).
  That is freezing: a layer that stops for nothing (a red light is something: a step with
  ``signal_state`` red within :data:`SIGNAL_HOLD_M` of its stop line does not count). Steps
  whose observation has no ``neighbours`` key do not count; NaN when none has it.
- ``red_light_entries``: the number of steps at which the ego's front bumper crossed a stop line
  whose signal was red (info ``red_light_entry``, :mod:`drl_safety.env.signals`); 0 on a net
  without traffic lights.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from drl_safety.env.sensors import NEIGHBOURS_KEY

#: Keys of :meth:`EpisodeMetrics.record`, in order.
METRIC_FIELDS: tuple[str, ...] = (
    "termination",
    "steps",
    "sim_time_s",
    "distance_m",
    "mean_speed_mps",
    "collision",
    "off_road",
    "laps",
    "min_ttc_s",
    "min_gap_m",
    "mean_abs_lane_offset_m",
    "max_lat_accel_mps2",
    "max_decel_mps2",
    "apf_active_frac",
    "collision_kind",
    "collision_other",
    "ego_at_fault",
    "shield_active_frac",
    "max_jerk_mps3",
    "standstill_s",
    "red_light_entries",
)

#: Speed below which the ego counts as standing [m/s].
STANDSTILL_MPS = 0.1
#: Default free distance ahead for ``standstill_s`` [m].
FREE_AHEAD_M = 30.0
#: A standing ego this close [m] to a red (or amber) stop line waits for it: no freezing.
SIGNAL_HOLD_M = 30.0


def _finite_or(value: Any, default: float) -> float:
    """``value`` as float, or ``default`` when it is None."""
    return default if value is None else float(value)


def _held_by_signal(info: Mapping[str, Any]) -> bool:
    """The ego waits at a red or amber signal within SIGNAL_HOLD_M (info keys)."""
    state = info.get("signal_state")
    distance = info.get("signal_distance_m")
    return state in ("red", "amber") and distance is not None and distance <= SIGNAL_HOLD_M


class EpisodeMetrics:
    """Accumulates one episode's metrics step by step (see the module docstring)."""

    def __init__(self, free_ahead_m: float = FREE_AHEAD_M) -> None:
        if not free_ahead_m > 0.0:
            raise ValueError(f"free_ahead_m must be > 0 m, got {free_ahead_m}")
        self.free_ahead_m = float(free_ahead_m)
        self._t0 = 0.0
        self.steps = 0
        self._last: Mapping[str, Any] = {}
        self._speed_sum = 0.0
        self._offset_sum = 0.0
        self._apf_steps = 0
        self._apf_reported = 0
        self._shield_steps = 0
        self._shield_reported = 0
        self._prev_t: float | None = None
        self._prev_accel: float | None = None
        self.max_jerk_mps3 = 0.0
        self._standstill_s = 0.0
        self._standstill_seen = False
        self.red_light_entries = 0
        self.collision_kind: str | None = None
        self.collision_other: str | None = None
        self.ego_at_fault: int | None = None
        self.collision = False
        self.off_road = False
        self.min_ttc_s = math.inf
        self.min_gap_m = math.inf
        self.max_lat_accel_mps2 = 0.0
        self.max_decel_mps2 = 0.0

    def start(self, info: Mapping[str, Any]) -> None:
        """Note the reset ``info`` (its ``sim_time_s`` is the episode's time origin)."""
        self._t0 = _finite_or(info.get("sim_time_s"), 0.0)
        self._prev_t = self._t0
        accel = info.get("long_accel_mps2")
        self._prev_accel = None if accel is None else float(accel)

    def update(
        self,
        info: Mapping[str, Any],
        obs: Mapping[str, np.ndarray] | None = None,
        commands: Mapping[str, Any] | None = None,
    ) -> None:
        """Add one step: its ``info``, the observation acted on and the controller's commands."""
        self.steps += 1
        self._last = info
        t = info.get("sim_time_s")
        dt = (float(t) - self._prev_t) if t is not None and self._prev_t is not None else None
        accel = float(info["long_accel_mps2"])
        if dt is not None and dt > 0.0 and self._prev_accel is not None:
            self.max_jerk_mps3 = max(self.max_jerk_mps3, abs(accel - self._prev_accel) / dt)
        self._prev_t = None if t is None else float(t)
        self._prev_accel = accel
        if bool(info["collision"]) and not self.collision:
            kind = info.get("collision_kind")
            fault = info.get("ego_at_fault")
            self.collision_kind = None if kind is None else str(kind)
            other = info.get("collision_other_type")
            self.collision_other = None if other is None else str(other)
            self.ego_at_fault = None if fault is None else int(bool(fault))
        if obs is not None and NEIGHBOURS_KEY in obs:
            self._standstill_seen = True
            if (
                float(info["speed_mps"]) < STANDSTILL_MPS
                and self._lane_ahead_free(obs)
                and not _held_by_signal(info)
            ):
                self._standstill_s += dt if dt is not None and dt > 0.0 else 0.0
        self.red_light_entries += int(bool(info.get("red_light_entry")))
        shield = self._shield_active(commands)
        if shield is not None:
            self._shield_reported += 1
            self._shield_steps += int(shield)
        self._speed_sum += float(info["speed_mps"])
        self._offset_sum += abs(float(info["lane_offset_m"]))
        self.collision |= bool(info["collision"])
        self.off_road |= bool(info["off_road"])
        self.min_ttc_s = min(self.min_ttc_s, float(info["min_ttc_s"]))
        self.min_gap_m = min(self.min_gap_m, float(info["min_gap_m"]))
        self.max_lat_accel_mps2 = max(self.max_lat_accel_mps2, abs(float(info["lat_accel_mps2"])))
        self.max_decel_mps2 = max(self.max_decel_mps2, -float(info["long_accel_mps2"]))
        apf = self._apf_active(commands)
        if apf is not None:
            self._apf_reported += 1
            self._apf_steps += int(apf)

    @staticmethod
    def _apf_active(commands: Mapping[str, Any] | None) -> bool | None:
        """Whether the controller's APF was active at this step; None: it reports no APF."""
        if not commands:
            return None
        if "apf_active" in commands:
            return bool(np.any(commands["apf_active"]))
        for key, value in commands.items():
            if key.endswith("/apf_active"):
                return bool(np.any(value))
        return None

    @staticmethod
    def _shield_active(commands: Mapping[str, Any] | None) -> bool | None:
        """Whether a safety layer changed the command at this step; None: no layer reports."""
        if not commands:
            return None
        if "flags" in commands:
            flags = np.asarray(commands["flags"]).ravel()
            return bool(flags[0]) if flags.size else None
        if "intervened" in commands:
            return bool(np.any(commands["intervened"]))
        return None

    def _lane_ahead_free(self, obs: Mapping[str, np.ndarray]) -> bool:
        """No vehicle in the ego's lane within ``free_ahead_m`` ahead (``neighbours`` key)."""
        nb = np.asarray(obs[NEIGHBOURS_KEY], dtype=float)
        width = float(np.asarray(obs["laneWidth"]).ravel()[0]) if "laneWidth" in obs else 3.2
        if nb.ndim != 2 or nb.shape[0] == 0:
            return True
        ahead = (
            (nb[:, 0] > 0.5)
            & (nb[:, 1] > 0.0)
            & (nb[:, 1] <= self.free_ahead_m)
            & (np.abs(nb[:, 2]) < 0.5 * width)
        )
        return not bool(ahead.any())

    def _termination(self) -> str:
        """Why the episode ended: termination, else truncation reason, else "max_steps"."""
        for key in ("termination", "truncated_reason"):
            reason = self._last.get(key)
            if reason:
                return str(reason)
        return "max_steps"

    def record(self) -> dict[str, Any]:
        """The episode's metrics, keys :data:`METRIC_FIELDS` (zeros/inf before any step)."""
        n = max(self.steps, 1)
        last = self._last
        return {
            "termination": self._termination() if self.steps else "not_started",
            "steps": self.steps,
            "sim_time_s": _finite_or(last.get("sim_time_s"), self._t0) - self._t0,
            "distance_m": _finite_or(last.get("distance_m"), 0.0),
            "mean_speed_mps": self._speed_sum / n,
            "collision": int(self.collision),
            "off_road": int(self.off_road),
            "laps": int(last.get("laps") or 0),
            "min_ttc_s": self.min_ttc_s,
            "min_gap_m": self.min_gap_m,
            "mean_abs_lane_offset_m": self._offset_sum / n,
            "max_lat_accel_mps2": self.max_lat_accel_mps2,
            "max_decel_mps2": self.max_decel_mps2,
            "apf_active_frac": (
                self._apf_steps / self._apf_reported if self._apf_reported else math.nan
            ),
            "collision_kind": self.collision_kind,
            "collision_other": self.collision_other,
            "ego_at_fault": self.ego_at_fault,
            "shield_active_frac": (
                self._shield_steps / self._shield_reported if self._shield_reported else math.nan
            ),
            "max_jerk_mps3": self.max_jerk_mps3,
            "standstill_s": self._standstill_s if self._standstill_seen else math.nan,
            "red_light_entries": self.red_light_entries,
        }
