"""Named observation presets of the learner: which keys of the observation dict, flattened by
:func:`drl_safety.env.sensors.flatten` in this order, the DDPG actor and critic see.

- ``paper``: the paper's 29 + 4 inputs (section 4.1; :data:`~drl_safety.env.sensors.DDPG_KEYS`).
- ``lane`` (the training default, beyond the paper): the paper's inputs plus what a car's lane
  camera and map give: ``laneOffset``, ``laneHeadingError``, ``laneWidth``, ``speedLimit`` and
  ``curvatureAhead``. The TORCS inputs describe the carriageway (``trackPos`` is the offset
  from its centre, the rangefinders see its edges), so a policy on them can hold the
  carriageway centre but not a lane, nor know a limit that is not written into the road's
  shape.
- ``lane_ratios``: ``lane`` plus the two ratios a driver judges by, ``speedRatio`` (speed over
  the limit) and ``latAccelAhead`` (the lateral acceleration the curves ahead would need at
  the present speed, over the grip), so that the targets "at the limit" and "within the grip"
  are the same numbers on every road. Measured against ``lane`` over five seeds it was not
  better (README, Training), so it is not the default.
- ``lane_traffic``: ``lane`` plus what a learner in traffic needs to see of it: the paper's 36
  ``opponents`` sectors (the TORCS opponent sensors, nearest car per 10 degrees within 200 m)
  and ``sumoSafeSpeed`` (the speed SUMO's car-following model allows behind the leader: the
  gap and the closing speed in one number). For training in traffic (``[train] shield``).

A trained policy records its keys in ``policy.json`` (``obs_keys``); everything that runs a policy
(the ``ddpg`` controller, batch, evaluate, the shield) reads the keys from there, not from here.
"""

from __future__ import annotations

from drl_safety.env.sensors import DDPG_KEYS
from drl_safety.errors import ConfigError

OBS_PRESETS: dict[str, tuple[str, ...]] = {
    "paper": DDPG_KEYS,
    "lane": (
        *DDPG_KEYS,
        "laneOffset",
        "laneHeadingError",
        "laneWidth",
        "speedLimit",
        "curvatureAhead",
    ),
    "lane_ratios": (
        *DDPG_KEYS,
        "laneOffset",
        "laneHeadingError",
        "laneWidth",
        "speedLimit",
        "curvatureAhead",
        "speedRatio",
        "latAccelAhead",
    ),
    "lane_traffic": (
        *DDPG_KEYS,
        "laneOffset",
        "laneHeadingError",
        "laneWidth",
        "speedLimit",
        "curvatureAhead",
        "opponents",
        "sumoSafeSpeed",
    ),
}
DEFAULT_OBS_PRESET = "lane"


def preset_keys(name: str, source: str = "obs_preset") -> tuple[str, ...]:
    """The observation keys of preset ``name``; a ConfigError naming it if unknown."""
    try:
        return OBS_PRESETS[name]
    except (KeyError, TypeError):
        raise ConfigError(
            source, "obs_preset", name, f"unknown observation preset; known: {sorted(OBS_PRESETS)}"
        ) from None


__all__ = ["DEFAULT_OBS_PRESET", "OBS_PRESETS", "preset_keys"]
