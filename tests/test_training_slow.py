"""Slow: issue 9's default training command is deterministic given its seed, and learns to drive.

The shipped policy (drl_safety/policies/default) was trained by the hand-written update of
commit c80f80b; the autograd update that replaced it computes the same mathematics with other
float rounding, so the default command no longer reproduces those weights bit for bit (they are
data: the reference results use them). What this test pins instead holds for any correct
update: the same command twice gives the same numbers, and the policy it selects drives.

Run with ``python -m pytest -m slow`` (about 3-5 minutes on 2 cores).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from drl_safety.controllers.ddpg_policy import DDPGPolicy
from drl_safety.experiments.training import main

STEPS = 21_000  # four fixed-start evaluations (every 5 000 steps), 16 000 updates
# The default command of issue 9 (the shipped policy's): since issue 10 the default trains on
# generated roads with the lane preset and the lane_limit reward (tests/test_learner.py).
ISSUE9 = ("--net", "train_circuit", "--obs-preset", "paper", "--reward", "gym_torcs")
UNTRAINED_M = 100.0  # the first evaluation (step ~5 000, after the random warm-up) drives ~35 m


def _evaluations(out: Path) -> list[tuple[str, str, str]]:
    with (out / "eval.csv").open() as fh:
        return [(r["step"], r["return"], r["distance_m"]) for r in csv.DictReader(fh)]


@pytest.mark.slow
def test_default_training_is_deterministic_and_learns_to_drive(tmp_path: Path) -> None:
    runs = [tmp_path / "a", tmp_path / "b"]
    for out in runs:
        assert main(["--out", str(out), "--steps", str(STEPS), *ISSUE9, "--no-progress"]) == 0
    first, second = (_evaluations(out) for out in runs)
    assert first == second  # same seed, same numbers (wall time aside)
    a, b = (DDPGPolicy.load(out / "best_policy") for out in runs)
    for (w, bias, _), (w2, bias2, _) in zip(a._layers, b._layers, strict=True):
        np.testing.assert_array_equal(w, w2)
        np.testing.assert_array_equal(bias, bias2)

    by_step: dict[str, list[float]] = {}
    for step, _ret, distance in first:
        by_step.setdefault(step, []).append(float(distance))
    means = [float(np.mean(d)) for d in by_step.values()]
    assert len(means) >= 4 and all(len(d) == 3 for d in by_step.values())
    assert means[0] < UNTRAINED_M
    best = a.spec["training"]
    assert best["eval_distance_m"] == pytest.approx(max(means), rel=1e-12)
    assert best["eval_distance_m"] > 10 * UNTRAINED_M  # it learned to drive: > 1 km in 150 s
