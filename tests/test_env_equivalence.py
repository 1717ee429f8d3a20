"""The env reproduces, exactly, trajectories recorded before its step was made lean.

``tests/data/env_trajectories.npz`` is written by ``tests/data/record_env_trajectories.py``:
six cases (highway and circuits with traffic, the empty training circuit, every reward, both
ego drivers, episode ends and resets) of 300 steps each. Observations (the flat DDPG keys and,
as ``shield_obs``, ``sumoSafeSpeed`` and the ``neighbours`` rows), rewards, flags, info numbers
and reward terms must match bit for bit (tolerance: exact; NaN marks a reward term a reward
does not have).

History of the recording (issue 12): the empty-road case and the SUMO-driven cases were
recorded on the env before issue 12's changes and still match exactly. The three cases with
our ego in traffic (``highway_paper``, ``circuit_progress``, ``circuit_gym_torcs_limit``) were
re-recorded once, deliberately, when the ego's placement in SUMO changed from ``moveToXY`` to
``moveTo`` on its projected lane with ``setSpeed`` (drl_safety.env.placement): SUMO's traffic
then reacts to the ego at a slightly different position and speed (its lane centre, the
speed set instead of derived from the distance), so opponent positions drift apart after 4 to
169 steps (first seen in the opponent sectors: by 0.2 and 2 mm in two cases, an opponent in
another sector in the third), and nothing in the ego's own state differs before. Every later
speed-up (one observation buffer, fewer numpy calls in the sensors and the neighbours) is
checked against that recording, exactly.

Re-recorded a second time, deliberately, on 2026-12-18, when the traffic generator stopped
leaving vehicles pending (:mod:`drl_safety.world.traffic`: every initial vehicle departs at
the first step at its safe speed, front to back, none inside the ego's stopping distance
ahead, and the inflow queues at most one vehicle per entry lane): the traffic differs from
the first step, so every case with traffic changed. The empty-road case still matches the
old recording exactly.

When the car's default gained a kickdown (2026-12-22) the cases were not re-recorded: they pin
the car they were recorded with (``kickdown_rpm = 0``) and still match exactly.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.sumo  # every test here runs a SUMO simulation

DATA = Path(__file__).with_name("data")
_spec = importlib.util.spec_from_file_location("record", DATA / "record_env_trajectories.py")
assert _spec is not None and _spec.loader is not None
record = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(record)


@pytest.fixture(scope="module")
def recorded() -> dict[str, np.ndarray]:
    with np.load(DATA / "env_trajectories.npz") as f:
        return {k: f[k] for k in f.files}


@pytest.mark.parametrize("case", sorted(record.cases()))
def test_env_reproduces_the_recorded_trajectory(case: str, recorded, env_factory) -> None:
    now = record.record(env_factory, record.cases()[case])
    for key, arr in now.items():
        want = recorded[f"{case}/{key}"]
        assert arr.shape == want.shape, key
        np.testing.assert_array_equal(arr, want, err_msg=f"{case}/{key}")


def test_env_from_a_config_reproduces_it_too(recorded, env_factory) -> None:
    from drl_safety.env.config import EnvConfig

    case = "circuit_progress"
    now = record.record(lambda **kw: env_factory(config=EnvConfig(**kw)), record.cases()[case])
    for key, arr in now.items():
        np.testing.assert_array_equal(arr, recorded[f"{case}/{key}"], err_msg=f"{case}/{key}")
